"""Learning benchmark: do PPO agents solve Serving Robots, against what the environment allows?

Run (CPU heavy: ≈ 10 min on 2 cores with the defaults)::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_learning.py
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_learning.py --seeds 2 --budgets 40000 --quick

For each of ``--seeds`` seeds, one PPO run with the library defaults (``ltlsafe train
--set env=serving``, plus ``--set KEY=VALUE`` overrides) trains to the largest budget and
saves checkpoints along the way; with constant learning rate and clip range, the
checkpoint after the rollout that reaches ``B`` timesteps *is* the model a run with
``total_timesteps=B`` would save. Every checkpoint is evaluated on the run's own 100
evaluation episodes (seeds ``seed + 1_000_000 + i``), greedy and sampled. On the same
episodes: the scripted heuristic (``ltlsafe evaluate --policy heuristic``), a uniformly
random policy, and the arrival lower bound (no policy can finish sooner).

Prints one table per budget (mean over seeds with a 95 % t-interval across seeds:
completion, steps to finish — completed episodes only —, collision steps, served, reward),
writes a learning-curve figure (``--figure``: steps to finish and completion vs timesteps,
a band across seeds, the heuristic and the bound as lines) and the raw figures (``--json``).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

METRICS = ("completion", "steps_to_finish", "collisions", "served", "reward")


def _row(summary: dict[str, Any]) -> dict[str, float]:
    m = summary["metrics"]
    finish = m.get("steps_to_finish") or {}
    return {
        "completion": m["completion_rate"]["rate"],
        "steps_to_finish": finish.get("mean", float("nan")),
        "collisions": m["collisions_per_episode"]["mean"],
        "served": m["served_per_episode"]["mean"],
        "reward": m["episode_reward"]["mean"],
    }


def _train_seed(job: tuple[int, list[int], dict[str, Any], str, int]) -> dict[str, Any]:
    """Train one seed to the largest checkpoint; evaluate every checkpoint and the baselines."""
    seed, checkpoints, overrides, root, episodes = job
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    from ltlsafe.train import TrainConfig, evaluate, train

    torch.set_num_threads(1)
    run = Path(root) / f"seed{seed}"
    shutil.rmtree(run, ignore_errors=True)
    config = TrainConfig.from_dict(
        {
            "env": "serving",
            "seed": seed,
            "total_timesteps": max(checkpoints),
            "progress_bar": False,
            "tensorboard": False,
            **overrides,
        }
    )
    pending = sorted(checkpoints)
    saved: dict[int, Path] = {}

    class Checkpoints(BaseCallback):
        # After the update that follows the rollout reaching B (the next rollout's start).
        def _on_rollout_start(self) -> None:
            while pending and self.num_timesteps >= pending[0]:
                budget = pending.pop(0)
                path = run / "checkpoints" / str(budget)
                path.mkdir(parents=True)
                shutil.copy(run / "config.json", path / "config.json")
                self.model.save(path / "model.zip")
                saved[budget] = path

        def _on_step(self) -> bool:
            return True

    start = time.perf_counter()
    result = train(config, run, callbacks=[Checkpoints()])
    seconds = time.perf_counter() - start
    for budget in pending:  # the last budget: the run's own model
        saved[budget] = run
    out: dict[str, Any] = {"seed": seed, "train_seconds": seconds, "rate": result.steps_per_second}
    curve: dict[int, dict[str, Any]] = {}
    for budget, path in sorted(saved.items()):
        curve[budget] = {
            "greedy": _row(evaluate(path, episodes, deterministic=True)),
            "sampled": _row(evaluate(path, episodes, deterministic=False)),
        }
    out["curve"] = curve
    for policy in ("heuristic", "random"):
        out[policy] = _row(evaluate(run, episodes, policy=policy))
    seeds = [config.seed + 1_000_000 + i for i in range(episodes)]  # evaluate's episodes
    out["lower_bound"] = float(np.mean(config.profile.lower_bound(seeds, config.env_options)))
    return out


def _interval(values: list[float]) -> tuple[float, float, float]:
    from ltlsafe.stats import mean_ci

    x = [v for v in values if np.isfinite(v)]
    if not x:
        return float("nan"), float("nan"), float("nan")
    est = mean_ci(x)
    return est.value, est.low, est.high


def _fmt(values: list[float]) -> str:
    mean, low, high = _interval(values)
    if not np.isfinite(mean):
        return "—"
    if len([v for v in values if np.isfinite(v)]) < 2 or not np.isfinite(low):
        return f"{mean:.3g}"
    return f"{mean:.3g} [{low:.3g}, {high:.3g}]"


def tables(results: list[dict[str, Any]], budgets: list[int]) -> str:
    """Markdown tables, one per budget."""
    lines = []
    head = "| policy | " + " | ".join(METRICS) + " |"
    rule = "|---" * (len(METRICS) + 1) + "|"
    heuristic_steps = np.nanmean([r["heuristic"]["steps_to_finish"] for r in results])
    for budget in budgets:
        lines += [f"\n**{budget:,} timesteps** ({len(results)} seeds)\n", head, rule]
        for kind in ("greedy", "sampled"):
            cells = [_fmt([r["curve"][budget][kind][m] for r in results]) for m in METRICS]
            lines.append(f"| PPO {kind} | " + " | ".join(cells) + " |")
        for policy in ("heuristic", "random"):
            cells = [_fmt([r[policy][m] for r in results]) for m in METRICS]
            lines.append(f"| {policy} | " + " | ".join(cells) + " |")
        bound = np.mean([r["lower_bound"] for r in results])
        lines.append(f"| arrival lower bound | 1 | {bound:.3g} | — | 8 | — |")
        greedy = np.nanmean([r["curve"][budget]["greedy"]["steps_to_finish"] for r in results])
        lines.append(
            f"\ngreedy steps to finish / heuristic's: {greedy / heuristic_steps:.2f}×; "
            f"/ lower bound: {greedy / bound:.2f}×"
        )
    return "\n".join(lines)


def figure(results: list[dict[str, Any]], path: Path) -> None:
    """Steps to finish and completion vs timesteps: mean and min–max band across seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    budgets = sorted(results[0]["curve"])
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for kind, colour in (("greedy", "tab:blue"), ("sampled", "tab:orange")):
        for ax, metric in zip(axes, ("steps_to_finish", "completion")):
            values = np.array([[r["curve"][b][kind][metric] for b in budgets] for r in results])
            ax.plot(budgets, np.nanmean(values, axis=0), color=colour, label=f"PPO {kind}")
            ax.fill_between(
                budgets,
                np.nanmin(values, axis=0),
                np.nanmax(values, axis=0),
                color=colour,
                alpha=0.2,
            )
    heuristic = np.mean([r["heuristic"]["steps_to_finish"] for r in results])
    bound = np.mean([r["lower_bound"] for r in results])
    axes[0].axhline(heuristic, color="k", ls="--", label="scripted heuristic")
    axes[0].axhline(bound, color="grey", ls=":", label="arrival lower bound")
    axes[0].set_ylabel("steps to finish (completed episodes)")
    axes[0].set_ylim(0, max(60, heuristic * 2))
    axes[1].axhline(1.0, color="k", ls="--", label="scripted heuristic")
    axes[1].set_ylabel("completion rate")
    axes[1].set_ylim(0, 1.05)
    for ax in axes:
        ax.set_xscale("log")
        ax.set_xlabel("PPO timesteps")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Serving Robots, {len(results)} seeds (band: min–max across seeds)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--budgets", type=int, nargs="+", default=[40_000, 80_000, 300_000])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="K=V")
    parser.add_argument("--quick", action="store_true", help="a coarse curve (tables only)")
    parser.add_argument("--figure", type=Path, default=Path("docs/img/serving_learning.png"))
    parser.add_argument("--json", type=Path, help="also write the raw figures")
    args = parser.parse_args()

    from ltlsafe.config import apply_overrides

    overrides = apply_overrides({}, args.overrides)
    curve = [] if args.quick else [10_000, 20_000, 30_000, 60_000, 120_000, 200_000]
    checkpoints = sorted({*args.budgets, *[c for c in curve if c < max(args.budgets)]})
    root = tempfile.mkdtemp(prefix="bench_learning_")
    jobs = [(seed, checkpoints, overrides, root, args.episodes) for seed in range(args.seeds)]
    start = time.perf_counter()
    with ProcessPoolExecutor(args.jobs) as pool:
        results = list(pool.map(_train_seed, jobs))
    elapsed = time.perf_counter() - start
    print(f"# Serving Robots learning, overrides {overrides or 'none'}; {elapsed:.0f} s wall")
    rates = [r["rate"] for r in results]
    print(f"training throughput {np.mean(rates):.0f} steps/s per process ({args.jobs} in parallel)")
    print(tables(results, sorted(args.budgets)))
    if not args.quick:
        figure(results, args.figure)
        print(f"\nfigure: {args.figure}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1, default=float))
    shutil.rmtree(root, ignore_errors=True)
    sys.stdout.flush()


if __name__ == "__main__":
    main()
