"""The run-directory protocol of one sweep cell, the same for every engine.

A cell's folder (``OUT/runs/<run-id>/``) gets ``cell.json`` first, then whatever the cell
function writes, then ``result.json`` (status and metrics) and ``DONE`` last; a failed cell
gets ``error.txt`` and a failed ``result.json``, and no ``DONE``. :func:`cell_state` is the
one judge of whether a cell is finished: only a folder whose ``DONE``, ``cell.json`` and
``result.json`` are all present and readable counts, so a damaged file makes the cell
unfinished and a resume redoes it, never skips it.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import importlib
import json
import os
import shutil
import signal
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ltlsafe.atomic import write_json, write_text
from ltlsafe.errors import ConfigError, LtlsafeError, output_error
from ltlsafe.experiments.grid import Cell
from ltlsafe.rundir.cells import read_cell_record
from ltlsafe.rundir.lock import RUN_LOCK, FolderLock, run_lock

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


class CellTimeout(Exception):
    """The cell ran longer than ``--cell-timeout`` (raised inside the cell by an alarm)."""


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


def read_object(path: Path) -> dict[str, Any] | None:
    """The JSON object in ``path``, or ``None`` when it is missing, unreadable or not an object."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        return None
    return data if isinstance(data, dict) else None


def cell_state(cell: Cell, run_dir: Path) -> str:
    """Where ``cell`` stands in ``run_dir``.

    Returns:
        ``"missing"`` (no folder), ``"complete"`` (``DONE``, a readable ``cell.json`` equal
        to ``cell`` and a readable ``result.json`` with status ``ok``), ``"different"``
        (complete, but made from another cell config) or ``"incomplete"`` (anything
        else: interrupted, failed, or a file that cannot be read back).
    """
    if not run_dir.exists():
        return "missing"
    record = read_cell_record(run_dir)  # the one judge (ltlsafe.rundir.cells)
    if not record.complete or record.cell is None:
        return "incomplete"
    return "complete" if _canonical(record.cell) == _canonical(cell.to_dict()) else "different"


def is_complete(run_dir: Path) -> bool:
    """Whether the run in ``run_dir`` finished well (:func:`ltlsafe.rundir.cells.read_cell_record`)."""
    return read_cell_record(run_dir).complete


def execute_cell(
    cell_fn: str, cell_data: Mapping[str, Any], run_dir: str, timeout: float | None = None
) -> CellOutcome:
    """Run one cell inside a worker (local pool or Ray) with the run-directory protocol.

    Holds the folder's run lock throughout (a folder another process holds is not touched:
    the cell fails, naming the holder), deletes a partial run left by an earlier attempt,
    writes ``cell.json``, calls the cell function, then writes ``result.json`` and ``DONE``
    (or ``error.txt`` and a failed ``result.json`` when the function raises an
    ``Exception`` or runs past ``timeout`` seconds). ``KeyboardInterrupt`` and ``SystemExit`` propagate, leaving the directory
    incomplete, so a resume redoes the cell.
    """
    cell = Cell.from_dict(cell_data)
    path = Path(run_dir)
    with contextlib.ExitStack() as hold:
        refused = hold_cells(hold, [(cell, path)])
        if refused:
            return refused[0]
        begin_cell(cell, path)
        start = time.perf_counter()
        try:
            with alarm(timeout):
                fn = resolve_cell_fn(cell_fn)
                metrics = dict(fn(cell, path))
        except Exception as exc:
            return write_failed(cell, path, time.perf_counter() - start, exc)
        return write_ok(cell, path, time.perf_counter() - start, metrics)


def cell_lock(path: Path) -> FolderLock:
    """The run lock a cell's worker holds while it runs the cell.

    Its folder lies inside the sweep: it may not be a link, and a sweep folder deleted
    under the worker is not created again: the cell's folder and its ``runs/`` are made
    when missing, never the sweep folder above them.
    """
    if not path.parent.is_dir():
        try:
            path.parent.mkdir()
        except OSError as exc:
            raise output_error(path.parent, exc) from None
    return run_lock(path, role="sweep cell", parents=False, allow_link=False)


def hold_cells(stack: contextlib.ExitStack, cells: list[tuple[Cell, Path]]) -> list[CellOutcome]:
    """Take the run locks of ``cells`` into ``stack``; on a refusal (another writer holds a
    folder, a linked folder, the sweep folder gone) the failed outcomes of all of them,
    whose folders are left untouched (they are not ours to write), else ``[]``."""
    try:
        for _, path in cells:
            stack.enter_context(cell_lock(path))
    except LtlsafeError as exc:
        stack.close()
        message = f"{type(exc).__name__}: {exc}"
        return [CellOutcome(cell.run_id, "failed", 0.0, message) for cell, _ in cells]
    return []


def begin_cell(cell: Cell, path: Path) -> None:
    """Start a cell's folder afresh (its lock held): ``cell.json`` first, then ``worker.pid``."""
    # A partial run from an interrupted attempt: never trust it. The lock file stays: it is
    # what keeps a second writer out while the folder is cleared.
    for entry in list(path.iterdir()) if path.is_dir() else []:
        if entry.name == RUN_LOCK:
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        else:
            entry.unlink()
    path.mkdir(exist_ok=True)
    write_json(path / "cell.json", cell.to_dict())
    # Which process runs the cell: when a worker dies, the driver charges the retry to the
    # cell whose worker died, not to the innocent cells the broken pool took down with it.
    write_text(path / "worker.pid", f"{os.getpid()}\n")


def write_ok(
    cell: Cell,
    path: Path,
    elapsed: float,
    metrics: Mapping[str, Any],
    extra: Mapping[str, Any] | None = None,
) -> CellOutcome:
    """A finished cell: ``result.json`` (``extra`` keys beside the record's), then ``DONE``."""
    record = {**result_record(cell, "ok", elapsed, metrics, ""), **(extra or {})}
    write_json(path / "result.json", record)
    write_text(path / "DONE", _now() + "\n")
    return CellOutcome(cell.run_id, "ok", elapsed, "")


def write_failed(
    cell: Cell,
    path: Path,
    elapsed: float,
    exc: BaseException,
    extra: Mapping[str, Any] | None = None,
) -> CellOutcome:
    """A failed cell: the traceback of ``exc`` in ``error.txt``, a failed ``result.json``."""
    message = str(exc) if isinstance(exc, CellTimeout) else f"{type(exc).__name__}: {exc}"
    write_text(path / "error.txt", "".join(traceback.format_exception(exc)))
    record = {**result_record(cell, "failed", elapsed, {}, message), **(extra or {})}
    write_json(path / "result.json", record)
    return CellOutcome(cell.run_id, "failed", elapsed, message)


def finished_outcome(cell: Cell, path: Path) -> CellOutcome | None:
    """The outcome of a cell that already ended in ``path`` (ok with ``DONE``, or failed), as
    its ``result.json`` records it; ``None`` while it runs or when a file cannot be read."""
    result = read_object(path / "result.json")
    if result is None or read_object(path / "cell.json") is None:
        return None
    elapsed = float(result.get("elapsed_s") or 0.0)
    if result.get("status") == "ok" and cell_state(cell, path) == "complete":
        return CellOutcome(cell.run_id, "ok", elapsed, "")
    if result.get("status") == "failed":
        return CellOutcome(cell.run_id, "failed", elapsed, str(result.get("error", "")))
    return None


def timeout_message(timeout: float) -> str:
    """The error recorded for a cell that ran too long."""
    return f"cell timed out after {timeout:g} s (--cell-timeout)"


@contextlib.contextmanager
def alarm(timeout: float | None, message: str | None = None) -> Iterator[None]:
    """Raise :class:`CellTimeout` (``message``, default :func:`timeout_message`) in the cell
    after ``timeout`` seconds (where signals allow).

    An alarm stops a cell that runs Python code; one stuck inside a C call returns to
    Python too late, and the driver's own deadline (a little later) kills its worker.
    """
    usable = (
        timeout is not None
        and hasattr(signal, "setitimer")
        and threading.current_thread() is threading.main_thread()
    )
    if not usable:
        yield
        return
    assert timeout is not None  # narrowed above

    text = message or timeout_message(timeout)

    def fire(signum: int, frame: object) -> None:
        raise CellTimeout(text)

    previous = signal.signal(signal.SIGALRM, fire)
    signal.setitimer(signal.ITIMER_REAL, timeout)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def record_failure(cell: Cell, run_dir: Path, message: str) -> CellOutcome:
    """Record a failure the worker could not write itself (it died or timed out).

    Nothing is written when the sweep's ``runs/`` folder is gone: it is not made again (the
    sweep notices the loss and stops).
    """
    outcome = CellOutcome(cell.run_id, "failed", 0.0, message)
    if not run_dir.parent.is_dir():
        return outcome
    try:
        run_dir.mkdir(exist_ok=True)
    except OSError as exc:
        raise output_error(run_dir, exc) from None
    write_text(run_dir / "error.txt", message + "\n")
    write_json(run_dir / "result.json", result_record(cell, "failed", 0.0, {}, message))
    return outcome


def result_record(
    cell: Cell, status: str, elapsed: float, metrics: Mapping[str, Any], error: str
) -> dict[str, Any]:
    """The content of ``result.json``."""
    return {
        "run_id": cell.run_id,
        "status": status,
        "error": error,
        "elapsed_s": elapsed,
        "finished": _now(),
        "metrics": dict(metrics),
    }


def _canonical(data: Any) -> str:
    return json.dumps(json.loads(json.dumps(data, default=str)), sort_keys=True)


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
