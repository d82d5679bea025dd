"""Where a sweep's run folder stands: the one judge of a cell's completeness.

A sweep cell's folder holds ``cell.json`` (the cell as the sweep planned it), then the run's
own files, then ``result.json`` (status ``ok`` or ``failed``, metrics) and, written last,
``DONE``. :func:`read_cell_record` reads those files once and says where the run stands;
the sweep (resume: skip, redo or refuse) and the report (the ``status`` column) both ask it,
so a run the report calls complete is one a resume skips.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ltlsafe.rundir import read_json_or_none

__all__ = ["CELL_FILE", "DONE_FILE", "RESULT_FILE", "CellRecord", "read_cell_record"]

CELL_FILE = "cell.json"
RESULT_FILE = "result.json"
DONE_FILE = "DONE"


@dataclass(frozen=True)
class CellRecord:
    """A run folder's sweep files, read back.

    Attributes:
        cell: ``cell.json`` (``None`` when missing or damaged).
        result: ``result.json`` (``None`` when missing or damaged).
        status: ``missing`` (no ``cell.json``: not a cell yet), ``ok`` (``result.json`` says
            ok and ``DONE`` exists), ``failed`` (``result.json`` says failed) or
            ``incomplete`` (anything else: running, interrupted, or a damaged file).
        error: Why, in words, when a file is damaged or the run failed.
    """

    cell: dict[str, Any] | None
    result: dict[str, Any] | None
    status: str
    error: str = ""

    @property
    def complete(self) -> bool:
        """Whether the run finished well (a resume skips it)."""
        return self.status == "ok"


def read_cell_record(run_dir: str | os.PathLike[str]) -> CellRecord:
    """Read ``run_dir``'s sweep files and judge where the run stands."""
    root = Path(run_dir)
    if not (root / CELL_FILE).exists():
        return CellRecord(None, None, "missing")
    cell = read_json_or_none(root / CELL_FILE)
    if cell is None:
        return CellRecord(
            None, None, "incomplete", "cell.json cannot be read (damaged); a resume redoes this run"
        )
    if cell.get("run_id", root.name) != root.name:
        return CellRecord(
            cell, None, "incomplete", f"cell.json names run {cell.get('run_id')!r}, not its folder"
        )
    result = read_json_or_none(root / RESULT_FILE)
    if result is None:
        damaged = (root / RESULT_FILE).exists()
        why = "result.json cannot be read (damaged); a resume redoes this run" if damaged else ""
        return CellRecord(cell, None, "incomplete", why)
    status = str(result.get("status", "incomplete"))
    if status == "ok" and not (root / DONE_FILE).is_file():
        status = "incomplete"  # DONE is written last: the run stopped before it
    if status not in ("ok", "failed"):
        status = "incomplete"
    return CellRecord(cell, result, status, str(result.get("error", "")))
