"""The Ray engine: sweep cells (or training chains, one Ray task each) as Ray tasks, on a
cluster or a local Ray instance.

The address follows Ray's conventions (``--address``, else ``RAY_ADDRESS``), but no address
means a new local instance, never a cluster that ``ray start`` left running on this machine
(``--address auto`` joins that one). ``ray.init`` retries an unreachable address for
minutes, so the address is tried first with a plain TCP connection and refused at once with
a one-line error.
"""

from __future__ import annotations

import collections
import os
import socket
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from ltlsafe.errors import ConfigError
from ltlsafe.experiments.chain import (
    Task,
    chain_timeout_message,
    execute_task,
    member_dirs,
    unfinished,
)
from ltlsafe.experiments.pool import MAX_ATTEMPTS, deadline_grace, init_worker
from ltlsafe.experiments.progress import SweepProgress
from ltlsafe.experiments.protocol import CellOutcome, record_failure, timeout_message

#: Seconds to wait for a TCP connection to the cluster's address.
CONNECT_TIMEOUT_S = 5.0
#: Ports Ray listens on when an address names none: the GCS (``host``) and the Ray client
#: server (``ray://host``).
DEFAULT_PORTS = {"": 6379, "ray://": 10001}


def _ray_execute(
    cell_fn: str,
    cells_data: Sequence[Mapping[str, Any]],
    run_dirs: Sequence[str],
    timeout: float | None = None,
) -> list[CellOutcome]:
    init_worker(ignore_sigint=False)
    # A retry by Ray (its worker died) skips the chain members the first attempt completed.
    return execute_task(cell_fn, cells_data, run_dirs, timeout)


def check_reachable(address: str) -> None:
    """Refuse a cluster address nothing answers on (``auto``/``local`` are not checked).

    Raises:
        ConfigError: The address is malformed or no server accepts a connection there.
    """
    text = address.strip()
    if text in ("auto", "local", ""):
        return
    scheme = "ray://" if text.startswith("ray://") else ""
    rest = text[len(scheme) :]
    host, sep, port_text = rest.rpartition(":")
    if not sep:
        host, port_text = rest, str(DEFAULT_PORTS[scheme])
    try:
        port = int(port_text)
    except ValueError:
        raise ConfigError(f"--address {address!r}: expected HOST:PORT (e.g. head:6379)") from None
    try:
        with socket.create_connection((host.strip("[]"), port), timeout=CONNECT_TIMEOUT_S):
            pass
    except OSError as exc:
        reason = exc.strerror or str(exc) or type(exc).__name__
        raise ConfigError(
            f"--address {address!r}: cannot reach a Ray cluster there ({reason}); start one "
            f"with `ray start --head` or check the address"
        ) from None


def run_ray(
    todo: Sequence[Task],
    runs: Path,
    cell_fn: str,
    workers: int | None,
    address: str | None,
    progress: SweepProgress,
    timeout: float | None = None,
    check: Callable[[], None] | None = None,
) -> dict[str, CellOutcome]:
    """Run the tasks ``todo`` (cells or chains) as Ray tasks; the outcomes by run id.
    ``check`` is called every half second and stops the sweep (its tasks cancelled) by
    raising."""
    try:
        import ray
    except ImportError as exc:  # pragma: no cover - ray is in the default extras
        raise ConfigError("--engine ray needs Ray: pip install 'ltlsafe[ray]'") from exc
    results: dict[str, CellOutcome] = {}
    if not todo:
        return results
    started_here = not ray.is_initialized()
    if started_here:
        _connect(ray, address or os.environ.get("RAY_ADDRESS") or None, workers)
    try:
        _run_tasks(ray, todo, runs, cell_fn, workers, progress, timeout, results, check)
    finally:
        if started_here:
            ray.shutdown()
    return results


def _connect(ray: Any, target: str | None, workers: int | None) -> None:
    """``ray.init`` on the cluster at ``target``, or on a new local instance (``None``).

    Raises:
        ConfigError: Ray cannot connect, or the cluster refuses this machine's token.
    """
    kwargs: dict[str, Any] = {
        "include_dashboard": False,
        "log_to_driver": False,
        "runtime_env": {"env_vars": {"OMP_NUM_THREADS": "1"}},
    }
    if target is None:
        # "local", not None: given None, Ray would join a cluster that `ray start` left
        # running on this machine (and refuse num_cpus there).
        target = "local"
        kwargs["num_cpus"] = workers or os.cpu_count() or 1
    else:
        check_reachable(target)
    # Token authentication (and its error) came with Ray 2.5x; older Rays raise nothing new.
    refused = getattr(ray.exceptions, "AuthenticationError", ())
    try:
        ray.init(address=target, **kwargs)
    except refused:
        raise ConfigError(
            f"--address {target!r}: the cluster refused this machine's Ray token (missing or "
            f"different); copy the head node's `ray get-auth-token` output to "
            f"~/.ray/auth_token here, or to a file that RAY_AUTH_TOKEN_PATH names"
        ) from None
    except (ConnectionError, RuntimeError, ValueError) as exc:
        message = " ".join(str(exc).split())[:300]
        raise ConfigError(f"--address {target!r}: Ray cannot connect ({message})") from None


def _run_tasks(
    ray: Any,
    todo: Sequence[Task],
    runs: Path,
    cell_fn: str,
    workers: int | None,
    progress: SweepProgress,
    timeout: float | None,
    results: dict[str, CellOutcome],
    check: Callable[[], None] | None = None,
) -> None:
    remote = ray.remote(num_cpus=1, max_retries=MAX_ATTEMPTS - 1)(_ray_execute)
    refs: dict[Any, Task] = {}
    # The deadline runs from when a worker began the task, not from its submission: a task
    # may wait in Ray's queue for a CPU (more tasks than CPUs: --workers, or a node died),
    # and a retry starts afresh in another worker.
    started: dict[Any, float] = {}
    runners: dict[Any, set[str]] = {}
    timed_out: set[Any] = set()
    try:
        pending = collections.deque(todo)
        parallel = workers or int(ray.available_resources().get("CPU", 1)) or 1
        while pending or refs:
            while pending and len(refs) < parallel:
                task = pending.popleft()
                cells = [cell.to_dict() for cell in task.cells]
                ref = remote.remote(cell_fn, cells, member_dirs(task, runs), timeout)
                refs[ref] = task
                runners[ref] = set()
                progress.start_task(task, runs)
            ready, _ = ray.wait(list(refs), num_returns=1, timeout=0.5)
            if check is not None:
                check()
            progress.poll()
            progress.refresh()
            for ref, task in refs.items():  # the alarm inside the task did not stop it
                limit = task.timeout(timeout)
                if limit is None or ref in timed_out:
                    continue
                if _new_runner(task, runs, runners[ref]):
                    started[ref] = time.monotonic()
                if ref not in started:
                    continue
                if time.monotonic() - started[ref] > limit + deadline_grace(limit):
                    timed_out.add(ref)
                    ray.cancel(ref, force=True)
            for ref in ready:
                task = refs.pop(ref)
                try:
                    outcomes = ray.get(ref)
                except Exception as exc:  # the worker died or Ray failed the task
                    outcomes = _failed_task(task, runs, timeout, ref in timed_out, exc)
                for outcome in outcomes:
                    results[outcome.run_id] = outcome
                    progress.finish(outcome)
    except BaseException:
        for ref in refs:
            ray.cancel(ref, force=True)
        raise


def _new_runner(task: Task, runs: Path, seen: set[str]) -> bool:
    """Whether a process not in ``seen`` (added) began one of the task's cells: the
    ``worker.pid`` each cell's worker writes first."""
    fresh = False
    for cell in task.cells:
        try:
            pid = (runs / cell.run_id / "worker.pid").read_text(encoding="utf-8").strip()
        except (OSError, ValueError):
            continue
        if pid and pid not in seen:
            seen.add(pid)
            fresh = True
    return fresh


def _failed_task(
    task: Task, runs: Path, timeout: float | None, timed_out: bool, exc: Exception
) -> list[CellOutcome]:
    """The outcomes of a task Ray gave up on: its members that ended, the others failed."""
    ended, again = unfinished(task, runs)
    if timed_out and timeout is not None:
        why = (
            chain_timeout_message(timeout, len(task.cells))
            if task.chained
            else timeout_message(timeout)
        )
    else:
        why = f"Ray task failed: {exc}"
    return ended + [record_failure(cell, runs / cell.run_id, why) for cell in again]
