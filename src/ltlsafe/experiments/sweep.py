"""Run every cell of a sweep: a local pool of reused worker processes, or Ray tasks.

Layout of a sweep directory::

    OUT/sweep.json            the expanded grid (experiment, run ids, selection settings)
    OUT/sweep.lock            held by the running sweep (a second one is refused)
    OUT/runs/<run-id>/        one per cell: cell.json first, then whatever the cell
                              function writes (config.json, model.zip, eval/, verify.json …),
                              result.json (status + metrics), DONE last
    OUT/runs/<run-id>/error.txt   traceback of a failed cell (no DONE: a resume retries it)
    OUT/results.csv           one row per run (written when the sweep ends)

Cells that differ only in ``total_timesteps`` run as one *training chain* (one task, one
worker, one training to the largest budget; :mod:`~ltlsafe.experiments.chain`), unless
the sweep file says ``chain: false`` or ``--no-chain`` is given.

The cell function is pluggable: a ``"module:function"`` string (so it pickles to spawned
workers and Ray tasks) taking ``(cell: Cell, run_dir: Path)`` and returning a JSON-ready
mapping of metrics. :func:`~ltlsafe.experiments.protocol.execute_cell` wraps it with the
directory protocol, identical for both engines (:mod:`~ltlsafe.experiments.pool`,
:mod:`~ltlsafe.experiments.ray_engine`), so they give the same files and the same
``results.csv``.

Crash safety: every file goes through :mod:`ltlsafe.atomic`, ``DONE`` is written last, and a
cell is complete only when ``DONE``, ``cell.json`` and ``result.json`` can all be read back
(:func:`~ltlsafe.experiments.protocol.cell_state`). A resume deletes an incomplete run
directory and runs the cell again. Ctrl-C stops the workers and leaves only complete or
incomplete (never corrupt) run directories; a driver killed outright takes its workers
with it. A full disk stops the sweep with a one-line error; the finished cells stay. A sweep
folder deleted (or replaced) while the sweep runs stops it with a one-line error: its
workers do not create it again, and no success is reported over the lost cells.

Each cell's worker holds the cell folder's ``run.lock`` while it runs the cell, as
``train``, ``evaluate`` and ``verify`` do (:mod:`ltlsafe.rundir.lock`); the driver holds
``sweep.lock``. Symbolic links to folders inside the sweep (``runs/<id>``, ``figures/``)
are refused before anything is written.
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from ltlsafe.atomic import write_json
from ltlsafe.errors import ConfigError, OutputError, output_error
from ltlsafe.experiments.cell import check_cells
from ltlsafe.experiments.chain import CHAIN_CELL_FN, Task, plan_tasks
from ltlsafe.experiments.grid import Cell, SweepSpec
from ltlsafe.experiments.lock import LOCK_NAME, SweepLock
from ltlsafe.experiments.pool import MAX_ATTEMPTS, run_local
from ltlsafe.experiments.progress import SweepProgress
from ltlsafe.experiments.protocol import (
    CellFn,
    CellOutcome,
    cell_state,
    execute_cell,
    is_complete,
    record_failure,
    resolve_cell_fn,
)
from ltlsafe.experiments.ray_engine import run_ray
from ltlsafe.rundir.lock import FolderGone

DEFAULT_CELL_FN = CHAIN_CELL_FN  # the real cell: train → evaluate → verify


@dataclass(frozen=True)
class SweepOptions:
    """How a sweep runs (the arguments of :func:`run_sweep` after the spec and folder)."""

    engine: str = "local"
    workers: int | None = None
    address: str | None = None
    resume: bool = False
    cell_fn: str = DEFAULT_CELL_FN
    display: bool | str = True
    write_results: bool = True
    cell_timeout: float | None = None
    chain: bool = True

    def validate(self) -> None:
        """Refuse an unknown engine, bad ``workers`` or ``cell_timeout``, or a cell function
        that does not load — before any worker starts."""
        if self.engine not in ENGINES:
            raise ConfigError(f"--engine {self.engine!r} is unknown; allowed: {', '.join(ENGINES)}")
        if self.workers is not None and self.workers < 1:
            raise ConfigError(f"--workers must be ≥ 1, got {self.workers}")
        timeout = self.cell_timeout
        if timeout is not None and not (math.isfinite(timeout) and timeout > 0):
            raise ConfigError(f"--cell-timeout must be a number of seconds > 0, got {timeout}")
        resolve_cell_fn(self.cell_fn)


class Engine(Protocol):
    """What runs a sweep's tasks: the local process pool or Ray.

    ``run`` executes every task (a cell, or a training chain of cells) into ``runs`` and
    returns the outcomes by run id; ``check`` is called at least every half second and stops
    the sweep (its workers killed, its tasks cancelled) by raising.
    """

    def __call__(
        self,
        tasks: Sequence[Task],
        runs: Path,
        options: SweepOptions,
        progress: SweepProgress,
        check: Callable[[], None],
    ) -> dict[str, CellOutcome]: ...


def _local_engine(
    tasks: Sequence[Task],
    runs: Path,
    options: SweepOptions,
    progress: SweepProgress,
    check: Callable[[], None],
) -> dict[str, CellOutcome]:
    workers = options.workers or os.cpu_count() or 1
    return run_local(tasks, runs, options.cell_fn, workers, progress, options.cell_timeout, check)


def _ray_engine(
    tasks: Sequence[Task],
    runs: Path,
    options: SweepOptions,
    progress: SweepProgress,
    check: Callable[[], None],
) -> dict[str, CellOutcome]:
    return run_ray(
        tasks,
        runs,
        options.cell_fn,
        options.workers,
        options.address,
        progress,
        options.cell_timeout,
        check,
    )


#: Engine name → the engine (``--engine``).
ENGINES: dict[str, Engine] = {"local": _local_engine, "ray": _ray_engine}


@dataclass
class SweepSummary:
    """The result of :func:`run_sweep`.

    Attributes:
        out_dir: The sweep directory.
        outcomes: One per cell, in grid order.
        wall_s: Wall time of the whole sweep.
    """

    out_dir: Path
    outcomes: list[CellOutcome] = field(default_factory=list)
    wall_s: float = 0.0

    def count(self, status: str) -> int:
        """Number of cells with this status."""
        return sum(1 for o in self.outcomes if o.status == status)


def run_sweep(
    spec: SweepSpec,
    out_dir: str | os.PathLike[str],
    *,
    engine: str = "local",
    workers: int | None = None,
    address: str | None = None,
    resume: bool = False,
    cell_fn: str = DEFAULT_CELL_FN,
    display: bool | str = True,
    write_results: bool = True,
    cell_timeout: float | None = None,
    chain: bool = True,
) -> SweepSummary:
    """Run every cell of ``spec`` into ``out_dir``.

    Args:
        spec: The expanded sweep (:func:`ltlsafe.experiments.grid.load_sweep`).
        out_dir: The sweep directory (created).
        engine: ``"local"`` (process pool) or ``"ray"``.
        workers: Parallel cells; default one per CPU core (local) or Ray's CPUs (ray).
        address: Ray cluster address; default ``RAY_ADDRESS`` or a new local instance.
        resume: Skip complete cells and redo incomplete ones; without it an existing run
            directory is an error (so nothing is overwritten by accident).
        cell_fn: ``"module:function"`` of the cell function.
        display: ``True``: a live ``rich`` display on a terminal, one line per cell
            otherwise; ``"lines"``: always one line per cell; ``False``: silent.
        write_results: Write ``results.csv`` at the end.
        cell_timeout: Seconds a cell may run; a cell that runs longer is stopped and
            recorded as failed (a resume retries it). ``None``: no limit. A training chain
            of k cells may run k times as long.
        chain: Let the cells still to run that differ only in ``total_timesteps`` share one
            training (:mod:`ltlsafe.experiments.chain`), unless the sweep file says
            ``chain: false``; only with the real cell function (:data:`DEFAULT_CELL_FN`).

    Returns:
        The outcomes, in grid order.

    Raises:
        ConfigError: Unknown engine, bad ``workers`` or ``cell_timeout``, existing runs
            without ``resume``, a complete run made from a different cell config, another
            sweep running in ``out_dir``, or an unreachable Ray address.
        OutputError: The sweep directory cannot be written (a file in the way, a full or
            read-only disk, a linked folder such as ``runs/<id>``); finished cells are kept
            for a resume. :class:`~ltlsafe.rundir.lock.FolderGone` when the folder was
            deleted while the sweep ran.
    """
    options = SweepOptions(
        engine, workers, address, resume, cell_fn, display, write_results, cell_timeout, chain
    )
    options.validate()
    check_cells(spec.cells)  # what a cell reads after training, checked before any trains
    out = Path(out_dir)
    runs = out / "runs"
    try:
        runs.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise output_error(runs, exc) from None
    started = time.perf_counter()
    with SweepLock(out) as lock:
        try:
            outcomes = _run_locked(lock, spec, out, options)
        except FolderGone:
            raise  # no finished cells to keep: the folder is gone
        except OutputError as exc:
            raise OutputError(
                f"{exc}; the finished cells are kept: free space (or fix the folder), then "
                f"run the sweep again with --resume"
            ) from None
    summary = SweepSummary(out, [outcomes[c.run_id] for c in spec.cells if c.run_id in outcomes])
    summary.wall_s = time.perf_counter() - started
    return summary


def _run_locked(
    lock: SweepLock, spec: SweepSpec, out: Path, options: SweepOptions
) -> dict[str, CellOutcome]:
    """The sweep itself, with the directory's lock held."""
    runs = out / "runs"
    check = functools.partial(check_intact, lock, out)
    todo: list[Cell] = []
    outcomes: dict[str, CellOutcome] = {}
    for cell in spec.cells:
        run_dir = runs / cell.run_id
        state = cell_state(cell, run_dir)
        if state == "missing":
            todo.append(cell)
            continue
        if not options.resume:
            raise ConfigError(
                f"run directory {str(run_dir)!r} already exists; pass --resume to continue "
                f"this sweep or choose another --out"
            )
        if state == "different":
            raise ConfigError(
                f"run {cell.run_id!r} in {str(out)!r} was made with a different config (see "
                f"its cell.json); resume it with the same sweep file or use another --out"
            )
        if state == "complete":
            outcomes[cell.run_id] = CellOutcome(cell.run_id, "skipped")
        else:  # interrupted, failed, or a damaged file: redo it
            todo.append(cell)
    write_json(out / "sweep.json", spec.to_dict())

    # Chains are formed among the cells still to run: a resume trains to the largest budget
    # still needed.
    chain = options.chain and spec.chain and options.cell_fn == DEFAULT_CELL_FN
    tasks = plan_tasks(todo, chain=chain)
    local = options.engine == "local"
    progress = SweepProgress(
        len(spec.cells),
        skipped=len(outcomes),
        enabled=bool(options.display),
        live=options.display is True,
        workers=(options.workers or os.cpu_count() or 1) if local else options.workers,
    )
    progress.plan(tasks)
    try:
        with progress:
            results = ENGINES[options.engine](tasks, runs, options, progress, check)
        check()  # a folder deleted after the last cell: no success to report either
    except FolderGone:
        raise  # nothing to write the table into
    except BaseException:
        check()  # a worker's error may be the folder's loss (a write refused): say that
        if options.write_results:
            # The table of what finished, if the disk lets us; the first error is the news.
            with contextlib.suppress(Exception):
                _write_results(out)
        raise
    if options.write_results:
        _write_results(out)
        if (
            options.cell_fn == DEFAULT_CELL_FN
        ):  # real cells: the reference rows on the same episodes
            from ltlsafe.experiments.references import write_references

            write_references(spec.cells, out)
    outcomes.update(results)
    return outcomes


def check_intact(lock: SweepLock, out: Path) -> None:
    """Stop a sweep whose folder was deleted (or replaced) under it.

    Its workers would otherwise write into a folder without the sweep's lock or
    ``sweep.json`` and the sweep would report success over the cells that were lost.

    Raises:
        FolderGone: ``sweep.lock`` is no longer the file this sweep locked, or
            ``sweep.json`` is gone.
    """
    missing = LOCK_NAME if not lock.intact() else None
    if missing is None and not (out / "sweep.json").is_file():
        missing = "sweep.json"
    if missing is not None:
        raise FolderGone(
            f"sweep directory {str(out)!r} was removed or replaced while the sweep ran "
            f"({missing} is gone); the sweep stopped and wrote no results: run it again"
        )


def _write_results(out: Path) -> None:
    if (out / "runs").exists():
        from ltlsafe.report.results import write_results_csv  # pandas: only when needed

        write_results_csv(out)


__all__ = [
    "DEFAULT_CELL_FN",
    "ENGINES",
    "Engine",
    "SweepOptions",
    "MAX_ATTEMPTS",
    "CellFn",
    "CellOutcome",
    "SweepProgress",
    "SweepSummary",
    "execute_cell",
    "is_complete",
    "record_failure",
    "resolve_cell_fn",
    "run_sweep",
]
