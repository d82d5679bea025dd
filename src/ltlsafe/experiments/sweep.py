"""Run every cell of a sweep: a local pool of reused worker processes, or Ray tasks.

Layout of a sweep directory::

    OUT/sweep.json            the expanded grid (experiment, run ids, selection settings)
    OUT/runs/<run-id>/        one per cell: cell.json first, then whatever the cell function
                              writes (config.json, model.zip, eval/, verify.json …),
                              result.json (status + metrics), DONE last
    OUT/runs/<run-id>/error.txt   traceback of a failed cell (no DONE: a resume retries it)
    OUT/results.csv           one row per run (written when the sweep ends)

The cell function is pluggable: a ``"module:function"`` string (so it pickles to spawned
workers and Ray tasks) taking ``(cell: Cell, run_dir: Path)`` and returning a JSON-ready
mapping of metrics. :func:`execute_cell` wraps it with the directory protocol, identical for
both engines, so they give the same files and the same ``results.csv``.

Crash safety: every file goes through :mod:`ltlsafe.atomic`, ``DONE`` is written last, and a
cell is complete iff ``DONE`` exists. A resume deletes an incomplete run directory and runs
the cell again. A worker that dies (killed, out of memory) breaks the pool: the sweep starts
a new pool, retries the cells that were in flight once, and records a cell that kills its
worker twice as failed. Ctrl-C stops the workers and leaves only complete or incomplete
(never corrupt) run directories.
"""

from __future__ import annotations

import collections
import datetime as _dt
import importlib
import json
import multiprocessing
import os
import shutil
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from multiprocessing.process import BaseProcess
from pathlib import Path
from typing import Any

from ltlsafe.atomic import write_json, write_text
from ltlsafe.errors import ConfigError
from ltlsafe.experiments.grid import Cell, SweepSpec

DEFAULT_CELL_FN = "ltlsafe.experiments.cell:run_cell"
ENGINES = ("local", "ray")
MAX_ATTEMPTS = 2  # a cell whose worker dies twice is recorded as failed
STOP_TIMEOUT_S = 10.0  # for a broken pool to stop its workers

CellFn = Callable[[Cell, Path], Mapping[str, Any]]


@dataclass
class CellOutcome:
    """What one cell produced, as the driver sees it.

    Attributes:
        run_id: The cell's run id.
        status: ``"ok"``, ``"failed"`` or ``"skipped"`` (already complete on resume).
        elapsed_s: Wall time of the cell function (0 for skipped cells).
        error: One-line error for failed cells.
    """

    run_id: str
    status: str
    elapsed_s: float = 0.0
    error: str = ""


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


def resolve_cell_fn(path: str) -> CellFn:
    """Import ``"package.module:function"``.

    Raises:
        ConfigError: The string is malformed or names nothing importable.
    """
    module_name, sep, attr = path.partition(":")
    if not sep or not module_name or not attr:
        raise ConfigError(f"cell function {path!r} must look like 'package.module:function'")
    try:
        module = importlib.import_module(module_name)
        fn = getattr(module, attr)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"cell function {path!r} cannot be imported: {exc}") from exc
    if not callable(fn):
        raise ConfigError(f"cell function {path!r} is not callable")
    return fn  # type: ignore[no-any-return]


def is_complete(run_dir: Path) -> bool:
    """A run directory is complete iff its ``DONE`` marker exists (written last)."""
    return (run_dir / "DONE").is_file()


def execute_cell(cell_fn: str, cell_data: Mapping[str, Any], run_dir: str) -> CellOutcome:
    """Run one cell inside a worker (local pool or Ray) with the run-directory protocol.

    Deletes a partial directory left by an earlier attempt, writes ``cell.json``, calls the
    cell function, then writes ``result.json`` and ``DONE`` (or ``error.txt`` and a failed
    ``result.json`` when the function raises an ``Exception``). ``KeyboardInterrupt`` and
    ``SystemExit`` propagate, leaving the directory incomplete, so a resume redoes the cell.
    """
    cell = Cell.from_dict(cell_data)
    path = Path(run_dir)
    if path.exists():
        shutil.rmtree(path)  # a partial run from an interrupted attempt: never trust it
    path.mkdir(parents=True)
    write_json(path / "cell.json", cell.to_dict())
    # Which process runs the cell: when a worker dies, the driver charges the retry to the
    # cell whose worker died, not to the innocent cells the broken pool took down with it.
    write_text(path / "worker.pid", f"{os.getpid()}\n")
    start = time.perf_counter()
    try:
        fn = resolve_cell_fn(cell_fn)
        metrics = dict(fn(cell, path))
    except Exception as exc:
        elapsed = time.perf_counter() - start
        message = f"{type(exc).__name__}: {exc}"
        write_text(path / "error.txt", traceback.format_exc())
        write_json(path / "result.json", _result(cell, "failed", elapsed, {}, message))
        return CellOutcome(cell.run_id, "failed", elapsed, message)
    elapsed = time.perf_counter() - start
    write_json(path / "result.json", _result(cell, "ok", elapsed, metrics, ""))
    write_text(path / "DONE", _now() + "\n")
    return CellOutcome(cell.run_id, "ok", elapsed, "")


def record_failure(cell: Cell, run_dir: Path, message: str) -> CellOutcome:
    """Record a failure the worker could not write itself (it died)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    write_text(run_dir / "error.txt", message + "\n")
    write_json(run_dir / "result.json", _result(cell, "failed", 0.0, {}, message))
    return CellOutcome(cell.run_id, "failed", 0.0, message)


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

    Returns:
        The outcomes, in grid order.

    Raises:
        ConfigError: Unknown engine, bad ``workers``, existing runs without ``resume``, or a
            complete run made from a different cell config.
    """
    if engine not in ENGINES:
        raise ConfigError(f"--engine {engine!r} is unknown; allowed: {', '.join(ENGINES)}")
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers must be ≥ 1, got {workers}")
    resolve_cell_fn(cell_fn)  # fail before starting workers
    out = Path(out_dir)
    runs = out / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()

    todo: list[Cell] = []
    outcomes: dict[str, CellOutcome] = {}
    for cell in spec.cells:
        run_dir = runs / cell.run_id
        if not run_dir.exists():
            todo.append(cell)
            continue
        if not resume:
            raise ConfigError(
                f"run directory {str(run_dir)!r} already exists; pass --resume to continue "
                f"this sweep or choose another --out"
            )
        if is_complete(run_dir):
            _check_same_cell(cell, run_dir)
            outcomes[cell.run_id] = CellOutcome(cell.run_id, "skipped")
        else:
            todo.append(cell)
    write_json(out / "sweep.json", spec.to_dict())

    progress = SweepProgress(
        len(spec.cells), skipped=len(outcomes), enabled=bool(display), live=display is True
    )
    n_workers = workers or os.cpu_count() or 1
    try:
        with progress:
            if engine == "local":
                results = _run_local(todo, runs, cell_fn, n_workers, progress)
            else:
                results = _run_ray(todo, runs, cell_fn, workers, address, progress)
    finally:
        if write_results and (out / "runs").exists():
            from ltlsafe.report.results import write_results_csv  # pandas: only when needed

            write_results_csv(out)
    outcomes.update(results)
    summary = SweepSummary(out, [outcomes[c.run_id] for c in spec.cells if c.run_id in outcomes])
    summary.wall_s = time.perf_counter() - started
    return summary


def _run_local(
    todo: Sequence[Cell], runs: Path, cell_fn: str, workers: int, progress: SweepProgress
) -> dict[str, CellOutcome]:
    results: dict[str, CellOutcome] = {}
    attempts: collections.Counter[str] = collections.Counter()
    pending = collections.deque(todo)
    # forkserver: workers start from a clean interpreter (torch and fork do not mix) but
    # start faster than "spawn"; both exist on Linux. Elsewhere fall back to spawn.
    method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    context = multiprocessing.get_context(method)
    while pending:
        size = min(workers, max(1, len(pending)))
        pool = _PoolWorkers(size)
        executor = ProcessPoolExecutor(size, mp_context=context, initializer=_init_worker)
        in_flight: dict[Future[CellOutcome], Cell] = {}
        broken = False
        culprits: set[str] | None = None
        try:
            while pending or in_flight:
                # Submit no more than there are workers, so "running" in the display is true
                # and, when the pool breaks, the cells in flight are exactly the ones to retry.
                while pending and not broken and len(in_flight) < workers:
                    cell = pending.popleft()
                    try:
                        future = executor.submit(
                            execute_cell, cell_fn, cell.to_dict(), str(runs / cell.run_id)
                        )
                    except BrokenProcessPool:  # a worker died since the last wait
                        pending.appendleft(cell)
                        broken = True
                        break
                    pool.track()
                    in_flight[future] = cell
                    progress.start(cell.run_id)
                if not in_flight:
                    break
                done, _ = wait(in_flight, timeout=0.5, return_when=FIRST_COMPLETED)
                progress.refresh()
                for future in done:
                    cell = in_flight.pop(future)
                    try:
                        outcome = future.result()
                    except BrokenProcessPool:
                        broken = True
                        if culprits is None:  # judge every cell of the broken pool at once
                            culprits = pool.culprits(executor, [cell, *in_flight.values()], runs)
                        # Bystanders retry free; a culprit is retried once, then recorded.
                        charged = cell.run_id in culprits
                        attempts[cell.run_id] += int(charged)
                        if not charged or attempts[cell.run_id] < MAX_ATTEMPTS:
                            progress.retry(cell.run_id)
                            pending.appendleft(cell)
                            continue
                        why = f"worker process died {attempts[cell.run_id]} times while running"
                        why += " this cell (killed or crashed)"
                        outcome = record_failure(cell, runs / cell.run_id, why)
                    results[cell.run_id] = outcome
                    progress.finish(outcome)
                if broken and not in_flight:
                    break
        except BaseException:
            pool.kill()
            executor.shutdown(wait=False, cancel_futures=True)
            raise
        if broken:
            pool.stop(executor)
        else:
            executor.shutdown(wait=True, cancel_futures=True)
    return results


class _PoolWorkers:
    """One local pool's workers as ``Process`` objects (:func:`multiprocessing.active_children`;
    ``os.waitpid`` cannot see forkserver workers): exit codes by pid, and kill on abort."""

    def __init__(self, size: int) -> None:
        self.size = size
        self.processes: dict[int, BaseProcess] = {}
        self._others = set(multiprocessing.active_children())  # children not of this pool
        self._exit_codes: dict[int, int | None] | None = None

    def track(self, *, force: bool = False) -> None:
        """Record the workers started so far (the pool starts them in ``submit``)."""
        if force or len(self.processes) < self.size:
            for process in multiprocessing.active_children():
                if process not in self._others and process.pid is not None:
                    self.processes.setdefault(process.pid, process)

    def culprits(self, executor: ProcessPoolExecutor, cells: list[Cell], runs: Path) -> set[str]:
        """Run ids to charge with a broken pool: cells whose worker (``worker.pid``) died not by
        the pool's SIGTERM (bystanders' fate); else those not known to have started in it."""
        codes = self.stop(executor)
        started, unknown = set(), set()
        for cell in cells:
            try:
                pid = int((runs / cell.run_id / "worker.pid").read_text().strip())
            except (OSError, ValueError):
                pid = -1
            if pid not in self.processes:
                unknown.add(cell.run_id)
            elif codes.get(pid) != -signal.SIGTERM:
                started.add(cell.run_id)
        return started or unknown

    def stop(self, executor: ProcessPoolExecutor) -> dict[int, int | None]:
        """Let a broken pool SIGTERM and reap its workers, then (not racing the pool's thread)
        return their exit codes by pid; ``{}`` when that takes too long. Idempotent."""
        if self._exit_codes is None:
            kwargs = {"wait": True, "cancel_futures": True}
            stopper = threading.Thread(target=executor.shutdown, kwargs=kwargs, daemon=True)
            stopper.start()
            stopper.join(timeout=STOP_TIMEOUT_S)
            if stopper.is_alive():  # a worker outlived SIGTERM: kill it, codes unknown
                self.kill(join=False)
                stopper.join(timeout=STOP_TIMEOUT_S)
            done = not stopper.is_alive()
            self._exit_codes = {p: w.exitcode for p, w in self.processes.items()} if done else {}
        return self._exit_codes

    def kill(self, *, join: bool = True) -> None:
        """SIGKILL the workers, which ignore SIGINT (``Process.kill`` skips exited ones)."""
        self.track(force=True)
        for process in self.processes.values():
            process.kill()
        for process in self.processes.values() if join else ():
            process.join(timeout=5)


def _init_worker(ignore_sigint: bool = True) -> None:
    # One BLAS/torch thread per worker: the pool already uses every core, and oversubscribed
    # threads make 2-core machines several times slower.
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = "1"
    if ignore_sigint:  # pool workers: the driver owns Ctrl-C
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def _ray_execute(cell_fn: str, cell_data: Mapping[str, Any], run_dir: str) -> CellOutcome:
    _init_worker(ignore_sigint=False)
    return execute_cell(cell_fn, cell_data, run_dir)


def _run_ray(
    todo: Sequence[Cell],
    runs: Path,
    cell_fn: str,
    workers: int | None,
    address: str | None,
    progress: SweepProgress,
) -> dict[str, CellOutcome]:
    try:
        import ray
    except ImportError as exc:  # pragma: no cover - ray is in the default extras
        raise ConfigError("--engine ray needs Ray: pip install 'ltlsafe[ray]'") from exc
    results: dict[str, CellOutcome] = {}
    if not todo:
        return results
    started_here = not ray.is_initialized()
    if started_here:
        target = address or os.environ.get("RAY_ADDRESS") or None
        kwargs: dict[str, Any] = {
            "include_dashboard": False,
            "log_to_driver": False,
            "runtime_env": {"env_vars": {"OMP_NUM_THREADS": "1"}},
        }
        if target is None:
            kwargs["num_cpus"] = workers or os.cpu_count() or 1
        ray.init(address=target, **kwargs)
    remote = ray.remote(num_cpus=1, max_retries=MAX_ATTEMPTS - 1)(_ray_execute)
    refs: dict[Any, Cell] = {}
    try:
        pending = collections.deque(todo)
        limit = workers or int(ray.available_resources().get("CPU", 1)) or 1
        while pending or refs:
            while pending and len(refs) < limit:
                cell = pending.popleft()
                ref = remote.remote(cell_fn, cell.to_dict(), str(runs / cell.run_id))
                refs[ref] = cell
                progress.start(cell.run_id)
            ready, _ = ray.wait(list(refs), num_returns=1, timeout=0.5)
            progress.refresh()
            for ref in ready:
                cell = refs.pop(ref)
                try:
                    outcome = ray.get(ref)
                except Exception as exc:  # the worker died or Ray failed the task
                    outcome = record_failure(cell, runs / cell.run_id, f"Ray task failed: {exc}")
                results[cell.run_id] = outcome
                progress.finish(outcome)
    except BaseException:
        for ref in refs:
            ray.cancel(ref, force=True)
        raise
    finally:
        if started_here:
            ray.shutdown()
    return results


class SweepProgress:
    """Live display of a sweep: cells done / running / failed / skipped and an ETA.

    On a terminal it is a ``rich`` live table; otherwise (CI logs, pipes) one line per
    finished cell. ``enabled=False`` shows nothing.
    """

    def __init__(
        self, total: int, *, skipped: int = 0, enabled: bool = True, live: bool = True
    ) -> None:
        self.total = total
        self.live = live
        self.skipped = skipped
        self.enabled = enabled
        self.running: dict[str, float] = {}
        self.done = 0
        self.failed = 0
        self.durations: list[float] = []
        self.started = time.perf_counter()
        self._live: Any = None
        self._console: Any = None

    def __enter__(self) -> SweepProgress:
        if self.enabled and self.live and sys.stdout.isatty():
            from rich.console import Console
            from rich.live import Live

            self._console = Console()
            self._live = Live(self._render(), console=self._console, refresh_per_second=4)
            self._live.__enter__()
        elif self.enabled and self.skipped:
            print(f"sweep: {self.skipped} of {self.total} cells already complete", flush=True)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._live is not None:
            self._live.update(self._render())
            self._live.__exit__(None, None, None)
            self._live = None
        elif self.enabled:
            print(f"sweep: {self.summary_line()}", flush=True)

    def start(self, run_id: str) -> None:
        """A cell was handed to a worker."""
        self.running[run_id] = time.perf_counter()
        self.refresh()

    def retry(self, run_id: str) -> None:
        """A cell's worker died; it goes back into the queue."""
        self.running.pop(run_id, None)
        self.refresh()

    def finish(self, outcome: CellOutcome) -> None:
        """A cell ended (ok or failed)."""
        self.running.pop(outcome.run_id, None)
        self.durations.append(outcome.elapsed_s)
        if outcome.status == "ok":
            self.done += 1
        else:
            self.failed += 1
        if self._live is None and self.enabled:
            tail = f" — {outcome.error}" if outcome.error else ""
            print(
                f"[{self.done + self.failed + self.skipped}/{self.total}] {outcome.run_id}: "
                f"{outcome.status} in {outcome.elapsed_s:.1f}s{tail}",
                flush=True,
            )
        self.refresh()

    def eta_s(self) -> float | None:
        """Estimated seconds left: mean cell time × cells left ÷ cells in parallel."""
        if not self.durations:
            return None
        remaining = self.total - self.skipped - self.done - self.failed
        parallel = max(1, len(self.running))
        mean = sum(self.durations) / len(self.durations)
        now = time.perf_counter()
        running_left = sum(max(0.0, mean - (now - t)) for t in self.running.values())
        queued = max(0, remaining - len(self.running))
        return (running_left + queued * mean) / parallel

    def summary_line(self) -> str:
        """``done 3 · running 2 · failed 0 · skipped 1 of 8 · elapsed 12s · ETA 30s``."""
        eta = self.eta_s()
        eta_text = "?" if eta is None else _fmt_seconds(eta)
        elapsed = _fmt_seconds(time.perf_counter() - self.started)
        return (
            f"done {self.done} · running {len(self.running)} · failed {self.failed} · "
            f"skipped {self.skipped} of {self.total} · elapsed {elapsed} · ETA {eta_text}"
        )

    def refresh(self) -> None:
        """Redraw the live display (no-op without a terminal)."""
        if self._live is not None:
            self._live.update(self._render())

    def _render(self) -> Any:
        from rich.console import Group
        from rich.table import Table
        from rich.text import Text

        table = Table(show_edge=False, expand=False)
        table.add_column("status")
        table.add_column("cells", justify="right")
        table.add_column("")
        now = time.perf_counter()
        running = ", ".join(f"{rid} ({now - t:.0f}s)" for rid, t in sorted(self.running.items()))
        table.add_row("done", str(self.done), "")
        table.add_row("running", str(len(self.running)), running)
        table.add_row("failed", str(self.failed), "", style="red" if self.failed else None)
        table.add_row("skipped", str(self.skipped), "")
        table.add_row("total", str(self.total), "")
        return Group(Text("ltlsafe sweep — " + self.summary_line(), style="bold"), table)


def _fmt_seconds(seconds: float) -> str:
    seconds = max(0.0, seconds)
    if seconds < 90:
        return f"{seconds:.0f}s"
    if seconds < 5400:
        return f"{seconds / 60:.1f}min"
    return f"{seconds / 3600:.1f}h"


def _check_same_cell(cell: Cell, run_dir: Path) -> None:
    try:
        recorded = json.loads((run_dir / "cell.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return
    if _canonical(recorded) != _canonical(cell.to_dict()):
        raise ConfigError(
            f"run {cell.run_id!r} in {str(run_dir.parent.parent)!r} was made with a different "
            f"config (see its cell.json); resume it with the same sweep file or use another --out"
        )


def _canonical(data: Any) -> str:
    return json.dumps(json.loads(json.dumps(data, default=str)), sort_keys=True)


def _result(
    cell: Cell, status: str, elapsed: float, metrics: Mapping[str, Any], error: str
) -> dict[str, Any]:
    return {
        "run_id": cell.run_id,
        "status": status,
        "error": error,
        "elapsed_s": elapsed,
        "finished": _now(),
        "metrics": dict(metrics),
    }


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
