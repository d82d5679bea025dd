"""Training chains: the Nuclear study's wall time with and without shared training.

Run (a slice: ≈ 1 h on 2 shared cores; ``--full`` is the whole 250-cell study)::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_chains.py
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_chains.py --learning-rates 0.0006 \\
        --seeds 0 1 --workers 2
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_chains.py --full

The slice is the shipped ``configs/nuclear.yaml`` (every setting: 100 evaluation episodes,
exact and induced DTMCs, 10,000 validation episodes) with its grid cut to the given
learning rates and seeds, all 5 timesteps (20k…100k) and both modes. It is swept twice
into fresh folders, ``--no-chain`` first, then with chains (one training to 100k per
learning rate × mode × seed instead of five), and the two ``results.csv`` are compared
column by column without the timing columns: they must be identical. Prints the wall
times, the training steps each way, the training wall time (a shared training counted
once) and the cells' summed evaluation and verification times.
"""

from __future__ import annotations

import argparse
import copy
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

CONFIG = Path(__file__).resolve().parents[1] / "src" / "ltlsafe" / "configs" / "nuclear.yaml"


def slice_spec(learning_rates: list[float] | None, seeds: list[int] | None) -> dict[str, Any]:
    """The shipped Nuclear sweep, its grid cut to ``learning_rates`` × ``seeds``."""
    import yaml

    data = yaml.safe_load(CONFIG.read_text(encoding="utf-8"))
    data = copy.deepcopy(data)
    if seeds is not None:
        data["seeds"] = seeds
    if learning_rates is not None:
        for block in data["grid"]:
            for section in ("paired", "product"):
                if "learning_rate" in (block.get(section) or {}):
                    block[section]["learning_rate"] = learning_rates
    return data


def _timing_free(path: Path) -> Any:
    import pandas as pd

    df = pd.read_csv(path)
    drop = [
        c
        for c in df.columns
        if c == "elapsed_s" or c.startswith("time_") or c.endswith("_s") or c.endswith("_per_s")
    ]
    return df.drop(columns=drop).sort_values("run_id").reset_index(drop=True)


def _training_s(out: Path) -> float:
    """The sweep's training wall time, each shared training counted once: the unchained
    cells' ``time_train_s`` plus each chain's longest member's (the whole training)."""
    import json

    total = 0.0
    for result in (out / "runs").glob("*/result.json"):
        record = json.loads(result.read_text())
        chain = record.get("chain")
        if chain is None or chain["training_run"] == record["run_id"]:
            total += float(record["metrics"].get("time_train_s", 0.0))
    return total


def sweep_once(
    data: dict[str, Any], out: Path, workers: int, chain: bool, quick: bool = False
) -> dict[str, Any]:
    """One sweep of ``data`` into ``out``; wall time and summed phase times."""
    import pandas as pd

    from ltlsafe.experiments.chain import plan_tasks
    from ltlsafe.experiments.grid import expand
    from ltlsafe.experiments.sweep import run_sweep

    spec = expand(data, quick=quick)
    tasks = plan_tasks(spec.cells, chain=chain)
    steps = sum(max(int(c.config()["total_timesteps"]) for c in t.cells) for t in tasks)
    load = os.getloadavg()[0]
    started = time.perf_counter()
    summary = run_sweep(spec, out, workers=workers, display="lines", chain=chain)
    wall = time.perf_counter() - started
    df = pd.read_csv(out / "results.csv")
    return {
        "chain": chain,
        "cells": len(spec.cells),
        "tasks": len(tasks),
        "train_steps": steps,
        "ok": summary.count("ok"),
        "wall_s": wall,
        "load_before": load,
        "load_after": os.getloadavg()[0],
        "training_s": _training_s(out),
        "sum_evaluate_s": float(df["time_evaluate_s"].sum()),
        "sum_verify_s": float(df["time_verify_s"].sum()),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--learning-rates", type=float, nargs="+", default=[0.0006])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--full", action="store_true", help="the whole study (250 cells)")
    parser.add_argument("--keep", type=Path, help="keep both sweeps in this folder")
    parser.add_argument("--quick", action="store_true", help="the file's quick budget (a check)")
    args = parser.parse_args()

    import pandas as pd

    data = slice_spec(None, None) if args.full else slice_spec(args.learning_rates, args.seeds)
    root = Path(tempfile.mkdtemp(prefix="bench_chains_")) if args.keep is None else args.keep
    rows = []
    for chain in (False, True):
        out = root / ("chained" if chain else "unchained")
        shutil.rmtree(out, ignore_errors=True)
        rows.append(sweep_once(data, out, args.workers, chain, args.quick))
    same = True
    try:
        pd.testing.assert_frame_equal(
            _timing_free(root / "unchained" / "results.csv"),
            _timing_free(root / "chained" / "results.csv"),
        )
    except AssertionError as exc:
        same = False
        print(f"results differ: {exc}", file=sys.stderr)
    what = "full study" if args.full else f"lr {args.learning_rates} × seeds {args.seeds}"
    what = "quick budget" if args.quick else what
    print(f"\n# Nuclear {what}, {args.workers} workers")
    print(
        "| sweep | cells | trainings | training steps | wall | training | Σ evaluate | Σ verify |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {'chains' if r['chain'] else '--no-chain'} | {r['cells']} | {r['tasks']} | "
            f"{r['train_steps']:,} | {r['wall_s']:.0f} s | {r['training_s']:.0f} s | "
            f"{r['sum_evaluate_s']:.0f} s | {r['sum_verify_s']:.0f} s |"
        )
    print(
        f"\nspeed-up (wall): {rows[0]['wall_s'] / rows[1]['wall_s']:.2f}×; results.csv without "
        f"timings identical: {same}; 1-min load before/after: "
        + ", ".join(f"{r['load_before']:.1f}/{r['load_after']:.1f}" for r in rows)
    )
    if args.keep is None:
        shutil.rmtree(root, ignore_errors=True)
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
