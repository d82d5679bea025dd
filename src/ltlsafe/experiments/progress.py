"""The live display of a sweep: cells done / running / failed / skipped and an ETA.

On a terminal it is a ``rich`` live table; otherwise (CI logs, pipes) one line per finished
cell. Both engines report to it through ``start``, ``retry`` and ``finish``.
"""

from __future__ import annotations

import sys
import time
from typing import Any

from ltlsafe.experiments.protocol import CellOutcome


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


def fmt_seconds(seconds: float) -> str:
    seconds = max(0.0, seconds)
    if seconds < 90:
        return f"{seconds:.0f}s"
    if seconds < 5400:
        return f"{seconds / 60:.1f}min"
    return f"{seconds / 3600:.1f}h"
