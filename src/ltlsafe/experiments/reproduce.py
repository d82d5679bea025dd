"""``ltlsafe reproduce serving|nuclear``: the paper's experiment end to end, sweep + report.

The sweep files ship in the repository's ``configs/`` folder (``serving.yaml``,
``nuclear.yaml``); ``--config`` points at another one. The output directory holds the runs
and the report: ``results.csv``, ``tables.md``, ``figures/``, ``report.html``, ``best.json``
and ``timing.json`` (wall time of the sweep and of the report).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from ltlsafe.atomic import write_json
from ltlsafe.errors import ConfigError
from ltlsafe.experiments.grid import load_sweep
from ltlsafe.experiments.sweep import DEFAULT_CELL_FN, run_sweep

EXPERIMENTS = ("serving", "nuclear")


@dataclass
class ReproduceResult:
    """What :func:`reproduce` did.

    Attributes:
        out_dir: The output directory.
        ok, failed, skipped: Cell counts.
        sweep_s, report_s: Wall times.
        files: Report outputs by name.
    """

    out_dir: Path
    ok: int = 0
    failed: int = 0
    skipped: int = 0
    sweep_s: float = 0.0
    report_s: float = 0.0
    files: dict[str, Path] = field(default_factory=dict)

    def describe(self) -> str:
        """A short human summary for the CLI."""
        lines = [
            f"{self.ok} cells ok, {self.failed} failed, {self.skipped} skipped; "
            f"sweep {self.sweep_s:.0f}s, report {self.report_s:.0f}s",
        ]
        lines += [f"  {name}: {path}" for name, path in self.files.items()]
        return "\n".join(lines)


def config_path(experiment: str) -> Path:
    """The shipped sweep file of an experiment: ``configs/<name>.yaml``.

    Looked up in ``LTLSAFE_CONFIGS`` first, then in the current directory, then in the
    copies shipped inside the package (``ltlsafe/configs``, which the repository's
    ``configs/`` links to), so a non-editable install finds them too.

    Raises:
        ConfigError: Unknown experiment or the file cannot be found.
    """
    if experiment not in EXPERIMENTS:
        raise ConfigError(
            f"experiment {experiment!r} is unknown; allowed: {', '.join(EXPERIMENTS)}"
        )
    candidates = []
    if os.environ.get("LTLSAFE_CONFIGS"):
        candidates.append(Path(os.environ["LTLSAFE_CONFIGS"]) / f"{experiment}.yaml")
    candidates.append(Path.cwd() / "configs" / f"{experiment}.yaml")
    candidates.append(Path(__file__).resolve().parents[1] / "configs" / f"{experiment}.yaml")
    for path in candidates:
        if path.is_file():
            return path
    raise ConfigError(
        f"cannot find configs/{experiment}.yaml (looked in {', '.join(map(str, candidates))}); "
        f"pass --config FILE or set LTLSAFE_CONFIGS"
    )


def reproduce(
    experiment: str,
    *,
    out: str | os.PathLike[str] | None = None,
    quick: bool = False,
    config: str | os.PathLike[str] | None = None,
    engine: str = "local",
    workers: int | None = None,
    address: str | None = None,
    resume: bool = False,
    cell_fn: str = DEFAULT_CELL_FN,
    display: bool | str = True,
    media: bool = True,
    cell_timeout: float | None = None,
    chain: bool = True,
) -> ReproduceResult:
    """Sweep the experiment's grid and build its report.

    Args:
        experiment: ``serving`` or ``nuclear``.
        out: Output directory; default ``runs/<experiment>`` (``-quick`` appended).
        quick: Use the sweep file's ``quick`` budget.
        config: Another sweep YAML instead of the shipped one.
        engine, workers, address, resume, cell_fn, display, cell_timeout, chain: As
            :func:`run_sweep`.
        media: Render the environment picture and the episode GIF.
    """
    from ltlsafe.report.html import build_report

    path = Path(config) if config else config_path(experiment)
    spec = load_sweep(path, quick=quick)
    out_dir = Path(out) if out else Path("runs") / (experiment + ("-quick" if quick else ""))
    started = time.perf_counter()
    summary = run_sweep(
        spec,
        out_dir,
        engine=engine,
        workers=workers,
        address=address,
        resume=resume,
        cell_fn=cell_fn,
        display=display,
        cell_timeout=cell_timeout,
        chain=chain,
    )
    sweep_s = time.perf_counter() - started
    timing = {
        "experiment": experiment,
        "quick": quick,
        "engine": engine,
        "workers": workers or os.cpu_count(),
        "cells": len(spec.cells),
        "cells_run": summary.count("ok") + summary.count("failed"),
        "chain": chain and spec.chain and cell_fn == DEFAULT_CELL_FN,
        "sweep_s": sweep_s,
    }
    write_json(out_dir / "timing.json", timing)  # the report quotes the sweep's wall time
    started = time.perf_counter()
    files = build_report(out_dir, media=media)
    report_s = time.perf_counter() - started
    write_json(
        out_dir / "timing.json", {**timing, "report_s": report_s, "total_s": sweep_s + report_s}
    )
    return ReproduceResult(
        out_dir=out_dir,
        ok=summary.count("ok"),
        failed=summary.count("failed"),
        skipped=summary.count("skipped"),
        sweep_s=sweep_s,
        report_s=report_s,
        files=files,
    )
