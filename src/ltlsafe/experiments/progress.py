"""The live display of a sweep: cells done / running / failed / skipped and an ETA.

On a terminal it is a ``rich`` live table; otherwise (CI logs, pipes) one line per finished
cell. Both engines report to it through ``start_task``, ``retry``, ``finish`` and ``poll``.
The members of a training chain are shown one by one: they all run while the chain trains,
and each is finished as soon as its ``result.json`` says so (``poll`` reads the folders;
the chain's worker reports only at its end).

The ETA is the work left over the speed seen so far. A cell's wall time is modelled as
``rate × total_timesteps + overhead`` (training, then evaluation and verification), fitted
to the finished cells; a chain costs one training to its largest budget plus one overhead
per member. The work left is spread over the workers, but never ends before the longest
task left does.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ltlsafe.experiments.chain import Task, budget
from ltlsafe.experiments.grid import Cell
from ltlsafe.experiments.protocol import CellOutcome, finished_outcome


class SweepProgress:
    """Live display of a sweep: cells done / running / failed / skipped and an ETA.

    On a terminal it is a ``rich`` live table; otherwise (CI logs, pipes) one line per
    finished cell. ``enabled=False`` shows nothing.

    Args:
        total: Cells of the sweep.
        skipped: Cells already complete (not run).
        enabled: Show anything at all.
        live: A live table on a terminal (else one line per finished cell).
        workers: Tasks run at the same time (for the ETA); default: as many as run now.
    """

    def __init__(
        self,
        total: int,
        *,
        skipped: int = 0,
        enabled: bool = True,
        live: bool = True,
        workers: int | None = None,
    ) -> None:
        self.total = total
        self.live = live
        self.skipped = skipped
        self.enabled = enabled
        self.workers = workers
        self.running: dict[str, float] = {}
        self.outcomes: dict[str, CellOutcome] = {}
        self.started = time.perf_counter()
        self._tasks: dict[str, Task] = {}  # by key: the tasks still (or once) to run
        self._task_of: dict[str, str] = {}  # run id → the key of the task it runs in
        self._task_started: dict[str, float] = {}
        self._budgets: dict[str, int] = {}
        self._watch: dict[str, tuple[Cell, Path]] = {}
        self._live: Any = None
        self._console: Any = None

    @property
    def done(self) -> int:
        """Cells finished ok in this sweep."""
        return sum(o.status == "ok" for o in self.outcomes.values())

    @property
    def failed(self) -> int:
        """Cells that failed in this sweep."""
        return len(self.outcomes) - self.done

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

    def plan(self, tasks: Sequence[Task]) -> None:
        """The tasks the sweep is about to run (queued; for the ETA)."""
        for task in tasks:
            self._register(task)

    def start_task(self, task: Task, runs: Path | None = None) -> None:
        """A task was handed to a worker: its members run (a chain's are polled in ``runs``)."""
        self._register(task)
        now = time.perf_counter()
        self._task_started[task.key] = now
        for cell in task.cells:
            self.running[cell.run_id] = now
            if task.chained and runs is not None:
                self._watch[cell.run_id] = (cell, runs / cell.run_id)
        self.refresh()

    def start(self, run_id: str) -> None:
        """A single cell was handed to a worker (:meth:`start_task` with its cell)."""
        self.running[run_id] = time.perf_counter()
        self.refresh()

    def retry(self, run_id: str) -> None:
        """A cell's worker died; it goes back into the queue (and is not finished)."""
        self.running.pop(run_id, None)
        self.outcomes.pop(run_id, None)
        self._watch.pop(run_id, None)
        self.refresh()

    def finish(self, outcome: CellOutcome) -> None:
        """A cell ended (ok or failed); the same outcome again is ignored."""
        self.running.pop(outcome.run_id, None)
        self._watch.pop(outcome.run_id, None)
        known = self.outcomes.get(outcome.run_id)
        self.outcomes[outcome.run_id] = outcome
        if known is not None and known.status == outcome.status:
            return
        if self._live is None and self.enabled:
            tail = f" — {outcome.error}" if outcome.error else ""
            print(
                f"[{len(self.outcomes) + self.skipped}/{self.total}] {outcome.run_id}: "
                f"{outcome.status} in {outcome.elapsed_s:.1f}s{tail}",
                flush=True,
            )
        self.refresh()

    def poll(self) -> None:
        """Finish the running chain members whose folders say they ended."""
        for cell, path in list(self._watch.values()):
            outcome = finished_outcome(cell, path)
            if outcome is not None:
                self.finish(outcome)

    def eta_s(self) -> float | None:
        """Estimated seconds left (module docstring); ``None`` before a cell has finished."""
        fit = fit_cost(
            [
                (self._budgets[r], o.elapsed_s)
                for r, o in self.outcomes.items()
                if r in self._budgets
            ]
        )
        if fit is None:
            return None
        rate, overhead = fit
        now = time.perf_counter()
        left: list[float] = []
        for key, task in self._tasks.items():
            members = [c.run_id for c in task.cells if self._task_of.get(c.run_id) == key]
            if not any(r not in self.outcomes for r in members):
                continue
            cost = rate * max(self._budgets[r] for r in members) + overhead * len(members)
            # A running task: what is left of its estimate, and at least its members' own rest
            # (a chain past its training still evaluates and verifies the unfinished ones).
            rest = overhead * sum(r not in self.outcomes for r in members)
            left.append(max(rest, cost - (now - self._task_started.get(key, now))))
        if not left:
            return 0.0
        running_tasks = len({self._task_of.get(r, r) for r in self.running})
        parallel = max(1, min(self.workers or running_tasks, len(left)))
        return max(sum(left) / parallel, max(left))

    def summary_line(self) -> str:
        """``done 3 · running 2 · failed 0 · skipped 1 of 8 · elapsed 12s · ETA 30s``."""
        eta = self.eta_s()
        eta_text = "?" if eta is None else fmt_seconds(eta)
        elapsed = fmt_seconds(time.perf_counter() - self.started)
        return (
            f"done {self.done} · running {len(self.running)} · failed {self.failed} · "
            f"skipped {self.skipped} of {self.total} · elapsed {elapsed} · ETA {eta_text}"
        )

    def refresh(self) -> None:
        """Redraw the live display (no-op without a terminal)."""
        if self._live is not None:
            self._live.update(self._render())

    def _register(self, task: Task) -> None:
        self._tasks[task.key] = task
        for cell in task.cells:
            self._task_of[cell.run_id] = task.key
            self._budgets[cell.run_id] = budget(cell)

    def _render(self) -> Any:
        from rich.console import Group
        from rich.table import Table
        from rich.text import Text

        table = Table(show_edge=False, expand=False)
        table.add_column("status")
        table.add_column("cells", justify="right")
        table.add_column("")
        now = time.perf_counter()
        running = ", ".join(
            f"{rid} ({now - t:.0f}s{', chain' if rid in self._watch else ''})"
            for rid, t in sorted(self.running.items())
        )
        chains = [t for t in self._tasks.values() if t.chained]
        table.add_row("done", str(self.done), "")
        table.add_row("running", str(len(self.running)), running)
        table.add_row("failed", str(self.failed), "", style="red" if self.failed else None)
        table.add_row("skipped", str(self.skipped), "")
        if chains:
            members = sum(len(t.cells) for t in chains)
            note = f"in {len(chains)} training chains (one training each)"
            table.add_row("chained", str(members), note)
        table.add_row("total", str(self.total), "")
        return Group(Text("ltlsafe sweep — " + self.summary_line(), style="bold"), table)


def fit_cost(samples: Sequence[tuple[int, float]]) -> tuple[float, float] | None:
    """``(rate, overhead)`` with wall time ≈ rate × budget + overhead over ``(budget,
    seconds)`` samples (least squares, both ≥ 0); ``None`` without samples. One distinct
    budget cannot separate the two: all of it is then rate."""
    if not samples:
        return None
    n = len(samples)
    sb = sum(b for b, _ in samples)
    se = sum(e for _, e in samples)
    if len({b for b, _ in samples}) < 2:
        return se / max(sb, 1), 0.0
    sbb = sum(b * b for b, _ in samples)
    sbe = sum(b * e for b, e in samples)
    rate = (n * sbe - sb * se) / (n * sbb - sb * sb)
    overhead = (se - rate * sb) / n
    if overhead < 0:
        return sbe / sbb, 0.0
    if rate < 0:
        return 0.0, se / n
    return rate, overhead


def fmt_seconds(seconds: float) -> str:
    seconds = max(0.0, seconds)
    if seconds < 90:
        return f"{seconds:.0f}s"
    if seconds < 5400:
        return f"{seconds / 60:.1f}min"
    return f"{seconds / 3600:.1f}h"
