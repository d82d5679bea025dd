"""``ltlsafe reproduce EXPERIMENT``: a shipped study end to end, sweep + report.

The studies are the paper's two (``serving``, ``nuclear``) and the continuous-control case
study ``halfcheetah_velocity`` (MuJoCo's HalfCheetah under a speed limit, PPO and SAC). Their
sweep files ship in the repository's ``configs/`` folder (``<name>.yaml``); ``--config``
points at another one. The output directory holds the runs
and the report: ``results.csv``, ``tables.md``, ``figures/``, ``report.html``, ``best.json``
and ``timing.json`` (wall time of the sweep and of the report).
"""

from __future__ import annotations

import os
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from ltlsafe.atomic import write_json
from ltlsafe.errors import ConfigError
from ltlsafe.experiments.grid import SweepSpec, load_sweep
from ltlsafe.experiments.studies import STUDY_ENVS, config_path
from ltlsafe.experiments.sweep import DEFAULT_CELL_FN, run_sweep


@dataclass
class ReproduceResult:
    """What :func:`reproduce` did.

    Attributes:
        out_dir: The output directory.
        ok, failed, skipped: Cell counts.
        sweep_s, validate_s, report_s: Wall times (``validate_s``: the selected run's
            fresh-episode validation, :func:`validate_selected`).
        files: Report outputs by name.
    """

    out_dir: Path
    ok: int = 0
    failed: int = 0
    skipped: int = 0
    sweep_s: float = 0.0
    validate_s: float = 0.0
    report_s: float = 0.0
    files: dict[str, Path] = field(default_factory=dict)

    def describe(self) -> str:
        """A short human summary for the CLI."""
        lines = [
            f"{self.ok} cells ok, {self.failed} failed, {self.skipped} skipped; "
            f"sweep {self.sweep_s:.0f}s, "
            + (f"validation {self.validate_s:.0f}s, " if self.validate_s else "")
            + f"report {self.report_s:.0f}s",
        ]
        lines += [f"  {name}: {path}" for name, path in self.files.items()]
        return "\n".join(lines)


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
        experiment: A name of :data:`EXPERIMENTS`.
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
    _check_environment(experiment, path, spec)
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
    try:
        validated = validate_selected(out_dir)
    except Exception as exc:  # the sweep is done and kept: the report is still built
        warnings.warn(f"validating the selected run failed, report without it: {exc}", stacklevel=1)
        validated = None
    validate_s = time.perf_counter() - started
    if validated:
        timing.update(validated=validated, validate_s=validate_s)
    started = time.perf_counter()
    files = build_report(out_dir, media=media)
    report_s = time.perf_counter() - started
    write_json(
        out_dir / "timing.json",
        {**timing, "report_s": report_s, "total_s": sweep_s + validate_s + report_s},
    )
    return ReproduceResult(
        out_dir=out_dir,
        ok=summary.count("ok"),
        failed=summary.count("failed"),
        skipped=summary.count("skipped"),
        sweep_s=sweep_s,
        validate_s=validate_s if validated else 0.0,
        report_s=report_s,
        files=files,
    )


def _check_environment(experiment: str, path: Path, spec: SweepSpec) -> None:
    """Refuse a sweep file whose cells train another environment than ``experiment``'s
    (``reproduce serving --config configs/nuclear.yaml`` would run and report nuclear)."""
    from ltlsafe.config import TrainConfig
    from ltlsafe.envs.profile import get_profile

    wanted = get_profile(STUDY_ENVS[experiment]).name
    for cell in spec.cells:
        env = str(cell.config().get("env") or TrainConfig.env)
        if get_profile(env).name != wanted:
            raise ConfigError(
                f"--config: {str(path)!r} trains env {env!r} (cell {cell.run_id!r}), not "
                f"{experiment!r}: run `ltlsafe reproduce` with the experiment of that file, "
                f"or give a sweep file of {experiment!r}"
            )


def validate_selected(sweep_dir: str | os.PathLike[str]) -> str | None:
    """Validate the run the report will select on fresh episodes (``verify.validate_best``).

    The report shows one run's validation (the abstractions scored against fresh Monte
    Carlo, and on a known model exact vs the paper's method vs Monte Carlo). Validating that
    run alone, after the selection, spares every other cell its fresh episodes: on the
    Nuclear study 10,000 episodes cost ≈ 4 s per cell, 250 cells. A run already validated
    on as many episodes is left as it is (a resumed ``reproduce``).

    Returns:
        The run id validated (or found validated), else ``None`` (no run selected, or its
        cell sets no ``validate_best``).
    """
    from ltlsafe.experiments.cell import run_verify
    from ltlsafe.report.html import choose_best
    from ltlsafe.report.results import collect
    from ltlsafe.rundir import read_json_or_none

    root = Path(sweep_dir)
    df = collect(root)
    run_id = (choose_best(root, df)[1].get("best") or {}).get("run_id")
    if not run_id:
        return None
    run_dir = root / "runs" / str(run_id)
    cell = read_json_or_none(run_dir / "cell.json") or {}
    settings = dict(cell.get("verify") or {})
    episodes = int(settings.get("validate_best") or 0)
    if episodes <= 0 or not settings.get("enabled", True):
        return None
    done = (read_json_or_none(run_dir / "verify.json") or {}).get("validation") or {}
    if int(done.get("episodes") or 0) != episodes:
        run_verify(run_dir, {**settings, "validate": episodes})
    return str(run_id)
