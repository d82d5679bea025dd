"""The local engine: sweep tasks (cells, or training chains of cells) on a pool of reused
worker processes.

A worker that dies (killed, out of memory) breaks the pool: the driver starts a new pool,
retries the tasks that were in flight (free for the bystanders, once for the task whose
worker died) and records a cell that kills its worker twice as failed; of a chain, only the
members not yet complete are retried (as a smaller chain) or recorded. A task that runs
past ``--cell-timeout`` (k times that for a chain of k cells) is stopped by an alarm inside
its worker; one stuck in C code past the driver's deadline has its worker killed, and is
recorded as timed out, not retried.

Workers end with their driver: each watches the driver's pid (a pidfd on Linux, polling
elsewhere) and, on Linux, also asks the kernel for SIGKILL when its parent dies, so a
driver killed with SIGKILL leaves no worker running cells for nobody.
"""

from __future__ import annotations

import collections
import contextlib
import multiprocessing
import os
import select
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing.process import BaseProcess
from pathlib import Path

from ltlsafe.experiments.chain import (
    Task,
    chain_timeout_message,
    execute_task,
    member_dirs,
    unfinished,
)
from ltlsafe.experiments.grid import Cell
from ltlsafe.experiments.progress import SweepProgress
from ltlsafe.experiments.protocol import CellOutcome, record_failure, timeout_message

MAX_ATTEMPTS = 2  # a cell whose worker dies twice is recorded as failed
STOP_TIMEOUT_S = 10.0  # for a broken pool to stop its workers
#: Exit status of a worker that ends because its driver died.
ORPHAN_EXIT = 75


def deadline_grace(timeout: float) -> float:
    """How long after ``timeout`` the driver kills a worker whose alarm did not stop it."""
    return max(5.0, 0.1 * timeout)


def run_local(
    todo: Sequence[Task],
    runs: Path,
    cell_fn: str,
    workers: int,
    progress: SweepProgress,
    timeout: float | None = None,
    check: Callable[[], None] | None = None,
) -> dict[str, CellOutcome]:
    """Run the tasks ``todo`` (cells or chains) on local worker processes; the outcomes by
    run id. ``timeout`` is per cell (a chain of k cells gets k times as long); ``check``
    is called every half second and stops the sweep (its workers killed) by raising."""
    return _LocalRun(runs, cell_fn, workers, progress, timeout, check).run(todo)


class _LocalRun:
    """The state of one local sweep: the queue, the attempts, and the current pool."""

    def __init__(
        self,
        runs: Path,
        cell_fn: str,
        workers: int,
        progress: SweepProgress,
        timeout: float | None,
        check: Callable[[], None] | None = None,
    ) -> None:
        self.check = check
        self.runs = runs
        self.cell_fn = cell_fn
        self.workers = workers
        self.progress = progress
        self.timeout = timeout
        self.results: dict[str, CellOutcome] = {}
        self.attempts: collections.Counter[str] = collections.Counter()
        self.timed_out: set[str] = set()  # task keys
        self.pending: collections.deque[Task] = collections.deque()
        # forkserver: workers start from a clean interpreter (torch and fork do not mix) but
        # start faster than "spawn"; both exist on Linux. Elsewhere fall back to spawn.
        methods = multiprocessing.get_all_start_methods()
        self.context = multiprocessing.get_context(
            "forkserver" if "forkserver" in methods else "spawn"
        )

    def run(self, todo: Sequence[Task]) -> dict[str, CellOutcome]:
        self.pending.extend(todo)
        while self.pending:
            self._one_pool()
        return self.results

    def _submit(self, executor: ProcessPoolExecutor, task: Task) -> Future[list[CellOutcome]]:
        return executor.submit(
            execute_task,
            self.cell_fn,
            [cell.to_dict() for cell in task.cells],
            member_dirs(task, self.runs),
            self.timeout,
        )

    def _one_pool(self) -> None:
        """Run tasks on one pool until the queue is empty or the pool breaks."""
        size = min(self.workers, max(1, len(self.pending)))
        pool = _PoolWorkers(size)
        executor = ProcessPoolExecutor(
            size, mp_context=self.context, initializer=init_worker, initargs=(os.getpid(),)
        )
        in_flight: dict[Future[list[CellOutcome]], Task] = {}
        started: dict[str, float] = {}
        broken = False
        culprits: set[str] | None = None
        try:
            while self.pending or in_flight:
                # Submit no more than there are workers, so "running" in the display is true
                # and, when the pool breaks, the tasks in flight are exactly the ones to retry.
                while self.pending and not broken and len(in_flight) < self.workers:
                    task = self.pending.popleft()
                    try:
                        future = self._submit(executor, task)
                    except BrokenProcessPool:  # a worker died since the last wait
                        self.pending.appendleft(task)
                        broken = True
                        break
                    pool.track()
                    in_flight[future] = task
                    started[task.key] = time.monotonic()
                    self.progress.start_task(task, self.runs)
                if not in_flight:
                    break
                done, _ = wait(in_flight, timeout=0.5, return_when=FIRST_COMPLETED)
                if self.check is not None:
                    self.check()
                self.progress.poll()
                self.progress.refresh()
                self._enforce_deadlines(pool, in_flight.values(), started)
                for future in done:
                    task = in_flight.pop(future)
                    try:
                        outcomes = future.result()
                    except BrokenProcessPool:
                        broken = True
                        if culprits is None:  # judge every task of the broken pool at once
                            tasks = [task, *in_flight.values()]
                            culprits = pool.culprits(executor, tasks, self.runs)
                        outcomes = self._after_broken_pool(task, task.key in culprits)
                    for outcome in outcomes:
                        self.results[outcome.run_id] = outcome
                        self.progress.finish(outcome)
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

    def _after_broken_pool(self, task: Task, charged: bool) -> list[CellOutcome]:
        """The outcomes of a task of a broken pool: its members that ended, and the others
        recorded as failed, or requeued (as a task of those members)."""
        ended, again = unfinished(task, self.runs)
        if not again:
            return ended
        if task.key in self.timed_out:  # its worker was killed on purpose: no retry
            assert self.timeout is not None  # only set with a timeout
            return ended + self._record(again, self._timeout_message(task))
        # Bystanders retry free; a culprit is retried once, then recorded. A chain's members
        # share its worker: each is charged.
        for cell in again:
            self.attempts[cell.run_id] += int(charged)
        if not charged or max(self.attempts[c.run_id] for c in again) < MAX_ATTEMPTS:
            for cell in again:
                self.progress.retry(cell.run_id)
            self.pending.appendleft(Task(tuple(again)))
            return ended
        times = max(self.attempts[c.run_id] for c in again)
        why = f"worker process died {times} times while running"
        why += " this cell (killed or crashed)" if not task.chained else " its training chain"
        return ended + self._record(again, why)

    def _record(self, cells: Sequence[Cell], message: str) -> list[CellOutcome]:
        return [record_failure(cell, self.runs / cell.run_id, message) for cell in cells]

    def _timeout_message(self, task: Task) -> str:
        assert self.timeout is not None
        if task.chained:
            return chain_timeout_message(self.timeout, len(task.cells))
        return timeout_message(self.timeout)

    def _enforce_deadlines(
        self, pool: _PoolWorkers, tasks: Iterable[Task], started: dict[str, float]
    ) -> None:
        """Kill the worker of a task that outlived its timeout and its alarm."""
        now = time.monotonic()
        for task in list(tasks):
            limit = task.timeout(self.timeout)
            if limit is None or task.key in self.timed_out:
                continue
            if now - started[task.key] <= limit + deadline_grace(limit):
                continue
            pid = _worker_pid(self.runs / task.key)
            process = pool.processes.get(pid) if pid is not None else None
            if process is not None:
                self.timed_out.add(task.key)
                process.kill()


def _worker_pid(run_dir: Path) -> int | None:
    try:
        return int((run_dir / "worker.pid").read_text().strip())
    except (OSError, ValueError):
        return None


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

    def culprits(self, executor: ProcessPoolExecutor, tasks: list[Task], runs: Path) -> set[str]:
        """Task keys to charge with a broken pool: tasks whose worker (``worker.pid`` of the
        first member) died not by the pool's SIGTERM (bystanders' fate); else those not known
        to have started in it."""
        codes = self.stop(executor)
        started, unknown = set(), set()
        for task in tasks:
            pid = _worker_pid(runs / task.key)
            if pid is None or pid not in self.processes:
                unknown.add(task.key)
            elif codes.get(pid) != -signal.SIGTERM:
                started.add(task.key)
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


def init_worker(driver_pid: int | None = None, ignore_sigint: bool = True) -> None:
    """Set up a worker process: one BLAS/torch thread, Ctrl-C to the driver, and an exit
    when the driver ``driver_pid`` dies."""
    # One BLAS/torch thread per worker: the pool already uses every core, and oversubscribed
    # threads make 2-core machines several times slower.
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = "1"
    if ignore_sigint:  # pool workers: the driver owns Ctrl-C
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)
    if driver_pid is not None:
        exit_with_driver(driver_pid)


def exit_with_driver(driver_pid: int) -> None:
    """End this process as soon as process ``driver_pid`` has ended (also by SIGKILL).

    A daemon thread waits on a pidfd (Linux ≥ 5.3) or polls the pid (elsewhere); on Linux
    the kernel is also asked to SIGKILL this process when its parent dies (the parent is
    the forkserver, which a driver's death takes down in turn).
    """
    _parent_death_signal()
    watcher = threading.Thread(
        target=_wait_then_exit, args=(driver_pid,), name="ltlsafe-driver-watch", daemon=True
    )
    watcher.start()


def _parent_death_signal() -> None:
    if not sys.platform.startswith("linux"):
        return
    with contextlib.suppress(OSError, AttributeError):
        import ctypes

        pr_set_pdeathsig = 1  # <linux/prctl.h>
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(pr_set_pdeathsig, int(signal.SIGKILL), 0, 0, 0)


def _wait_then_exit(pid: int) -> None:
    try:
        fd = os.pidfd_open(pid)  # readable once the process has ended
    except (AttributeError, OSError):
        fd = None
    if fd is not None:
        select.select([fd], [], [])
    else:
        while _alive(pid):
            time.sleep(1.0)
    # The cell in flight stays incomplete (no DONE): a resume redoes it.
    os._exit(ORPHAN_EXIT)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # exists, owned by someone else (a reused pid): keep polling
    return True
