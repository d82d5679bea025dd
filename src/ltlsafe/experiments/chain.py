"""Training chains: cells that differ only in ``total_timesteps`` share one training.

With a constant learning rate and clip range (the only kind a :class:`TrainConfig` holds),
the model after the update that follows the rollout first reaching ``B`` timesteps of a
longer run *is* the model of a run with ``total_timesteps=B``: PPO's loop only stops later,
SB3's ``progress_remaining`` feeds nothing but (constant) schedules, and λ and our callbacks
update per rollout. So the cells of a sweep that agree in everything else (the whole
training config, the evaluation and the verification settings) form a *chain*: one worker
trains once to the largest budget, writing each smaller budget's run files on the way
(:class:`ltlsafe.train.run.Checkpoint`), then evaluates and verifies each member like an
ordinary cell (:func:`ltlsafe.experiments.cell.finish_cell`). Nuclear's 5 budgets (20k…100k)
then cost 100k training steps instead of 300k.

The run-directory protocol is the ordinary one, per member: ``cell.json`` first (all
members when the chain starts), ``result.json`` and ``DONE`` as soon as *that* member is
done. Members are finished longest first: a chain stopped half-way has its longest members
complete, so a resume (which chains only the cells still to run) trains to a smaller
budget. A member's ``result.json`` also records its chain (``chain``: members, budget
trained to, the folder holding the training). Chains apply to the real cell function only
(:data:`CHAIN_CELL_FN`); ``--cell-timeout S`` gives a chain of k cells k × S seconds.
"""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ltlsafe.errors import LtlsafeError
from ltlsafe.experiments.grid import Cell
from ltlsafe.experiments.protocol import (
    CellOutcome,
    CellTimeout,
    alarm,
    begin_cell,
    execute_cell,
    finished_outcome,
    hold_cells,
    write_failed,
    write_ok,
)

#: The cell function chains stand in for (the fake cells of the tests never chain).
CHAIN_CELL_FN = "ltlsafe.experiments.cell:run_cell"


@dataclass(frozen=True)
class Task:
    """What one worker runs: one cell, or a chain of cells that share one training.

    Attributes:
        cells: The members, smallest budget first (ties in grid order); one cell is an
            ordinary cell.
    """

    cells: tuple[Cell, ...]

    @property
    def key(self) -> str:
        """A name unique among a sweep's tasks (its first member's run id)."""
        return self.cells[0].run_id

    @property
    def chained(self) -> bool:
        """Whether the members share one training (more than one member)."""
        return len(self.cells) > 1

    def timeout(self, per_cell: float | None) -> float | None:
        """The task's ``--cell-timeout``: ``per_cell`` seconds for each member."""
        return None if per_cell is None else per_cell * len(self.cells)


def budget(cell: Cell) -> int:
    """The cell's ``total_timesteps`` (the training default when it sets none)."""
    from ltlsafe.config import TrainConfig

    value = cell.config().get("total_timesteps", TrainConfig.total_timesteps)
    try:
        return int(value)
    except (TypeError, ValueError):
        return 0  # an invalid budget: the cell fails in its worker, as it would alone


def chain_key(cell: Cell) -> str | None:
    """What cells must share to chain (all but ``total_timesteps``); ``None``: never chains.

    A cell whose training config does not validate runs alone (it fails in its worker, as
    it would unchained); so does one whose learning rate or clip range is a schedule.
    """
    from ltlsafe.config import TrainConfig
    from ltlsafe.train.run import constant_schedules

    try:
        config = TrainConfig.from_dict(cell.config())
    except LtlsafeError:
        return None
    if not constant_schedules(config):
        return None
    training = config.to_dict()
    training.pop("total_timesteps")
    shared = {"train": training, "evaluate": cell.evaluate, "verify": cell.verify}
    return json.dumps(shared, sort_keys=True, default=str)


def plan_tasks(cells: Sequence[Cell], *, chain: bool) -> list[Task]:
    """Group ``cells`` (the ones still to run) into tasks, in grid order of their first cell.

    Args:
        cells: The cells to run.
        chain: Form chains; ``False``: one task per cell.
    """
    if not chain:
        return [Task((cell,)) for cell in cells]
    groups: dict[str, list[Cell]] = {}
    slots: list[list[Cell]] = []
    for cell in cells:
        key = chain_key(cell)
        if key is not None and key in groups:
            groups[key].append(cell)
            continue
        slot = [cell]
        slots.append(slot)
        if key is not None:
            groups[key] = slot
    return [Task(tuple(sorted(slot, key=budget))) for slot in slots]  # sorted() is stable


def execute_task(
    cell_fn: str,
    cells_data: Sequence[Mapping[str, Any]],
    run_dirs: Sequence[str],
    timeout: float | None = None,
) -> list[CellOutcome]:
    """Run one task inside a worker; one outcome per member, in the task's order.

    Args:
        cell_fn: The cell function (``"module:function"``); chains need :data:`CHAIN_CELL_FN`.
        cells_data: The members' ``Cell.to_dict()``.
        run_dirs: Their run directories.
        timeout: ``--cell-timeout`` per cell (a chain of k cells gets k times as long).
    """
    if len(cells_data) == 1:
        return [execute_cell(cell_fn, cells_data[0], run_dirs[0], timeout)]
    if cell_fn != CHAIN_CELL_FN:
        raise ValueError(f"only {CHAIN_CELL_FN} cells chain, not {cell_fn}")
    return execute_chain(cells_data, run_dirs, timeout)


def execute_chain(
    cells_data: Sequence[Mapping[str, Any]],
    run_dirs: Sequence[str],
    timeout: float | None = None,
) -> list[CellOutcome]:
    """Run a chain: every member's ``cell.json``, one training, then each member's rest.

    A member already complete in its folder (a retried task) is not run again, and the
    chain trains to the largest budget still needed. A chain that would write TensorBoard
    logs runs its members one by one (event files cannot be cut at a checkpoint).
    ``KeyboardInterrupt`` and ``SystemExit`` propagate and leave the unfinished members
    incomplete; a resume redoes them.

    Args:
        cells_data: The members' ``Cell.to_dict()``, smallest budget first.
        run_dirs: Their run directories.
        timeout: ``--cell-timeout`` per cell; the chain's members still to run get that
            many times as long, in total.
    """
    members = [(Cell.from_dict(data), Path(path)) for data, path in zip(cells_data, run_dirs)]
    outcomes: dict[str, CellOutcome] = {}
    todo = []
    for cell, path in members:
        done = finished_outcome(cell, path)
        if done is not None and done.status == "ok":
            outcomes[cell.run_id] = done
        else:
            todo.append((cell, path))
    if todo and (len(todo) == 1 or _logs_tensorboard(todo[-1][0])):
        for cell, path in todo:
            outcomes[cell.run_id] = execute_cell(CHAIN_CELL_FN, cell.to_dict(), str(path), timeout)
        todo = []
    if todo:
        _run_chain(todo, timeout, outcomes)
    return [outcomes[cell.run_id] for cell, _ in members]


def _logs_tensorboard(cell: Cell) -> bool:
    from ltlsafe.config import TrainConfig
    from ltlsafe.train.run import tensorboard_logging

    try:
        return tensorboard_logging(TrainConfig.from_dict(cell.config()))
    except LtlsafeError:
        return False  # the chain's training refuses the config and records why


def chain_timeout_message(timeout: float, cells: int) -> str:
    """The error recorded for the members of a chain that ran too long."""
    return (
        f"cell timed out: its training chain of {cells} cells ran past {cells} × {timeout:g} s "
        f"(--cell-timeout)"
    )


def _run_chain(
    todo: list[tuple[Cell, Path]], timeout: float | None, outcomes: dict[str, CellOutcome]
) -> None:
    """The chain's members ``todo`` (smallest budget first) into ``outcomes``, their run
    locks held throughout."""
    with contextlib.ExitStack() as hold:
        refused = hold_cells(hold, todo)
        if refused:
            outcomes.update((outcome.run_id, outcome) for outcome in refused)
            return
        _run_held_chain(todo, timeout, outcomes)


def _run_held_chain(
    todo: list[tuple[Cell, Path]], timeout: float | None, outcomes: dict[str, CellOutcome]
) -> None:
    for cell, path in todo:
        begin_cell(cell, path)
    extra = {
        "chain": {
            "members": [cell.run_id for cell, _ in todo],
            "trained_to": budget(todo[-1][0]),
            "training_run": todo[-1][0].run_id,
        }
    }
    limit = None if timeout is None else timeout * len(todo)
    message = None if timeout is None else chain_timeout_message(timeout, len(todo))
    start = time.perf_counter()
    try:
        with alarm(limit, message):
            _train_and_finish(todo, extra, outcomes)
    except CellTimeout as exc:
        for cell, path in todo:
            if cell.run_id in outcomes:
                continue
            done = finished_outcome(cell, path)  # the alarm may beat the bookkeeping
            if done is None or done.status != "ok":
                done = write_failed(cell, path, time.perf_counter() - start, exc, extra)
            outcomes[cell.run_id] = done


def _train_and_finish(
    todo: list[tuple[Cell, Path]], extra: Mapping[str, Any], outcomes: dict[str, CellOutcome]
) -> None:
    from ltlsafe.experiments.cell import finish_cell

    start = time.perf_counter()
    try:
        trained = train_chain(todo)
    except CellTimeout:
        raise
    except Exception as exc:  # the one training failed: so did every member
        for cell, path in todo:
            outcomes[cell.run_id] = write_failed(
                cell, path, time.perf_counter() - start, exc, extra
            )
        return
    # Longest first: a chain stopped now leaves the longest members complete, so the
    # resumed chain of the others trains to a smaller budget.
    for cell, path in reversed(todo):
        result, train_s = trained[cell.run_id]
        began = time.perf_counter()
        try:
            metrics = finish_cell(cell, path, result, train_s)
        except CellTimeout:
            raise
        except Exception as exc:  # this member's evaluation or verification: only it fails
            elapsed = train_s + time.perf_counter() - began
            outcomes[cell.run_id] = write_failed(cell, path, elapsed, exc, extra)
            continue
        elapsed = train_s + time.perf_counter() - began
        outcomes[cell.run_id] = write_ok(cell, path, elapsed, metrics, extra)


def train_chain(todo: Sequence[tuple[Cell, Path]]) -> dict[str, tuple[Any, float]]:
    """Train the members (smallest budget first) once: run id → (its ``RunResult``, its
    ``time_train_s``).

    ``time_train_s`` of a member is the chain's training wall time up to its checkpoint:
    the set-up outside PPO's loop (validation, building, saving) plus the loop up to its
    budget; the longest member's is the whole training's wall time.
    """
    import torch

    from ltlsafe.train import TrainConfig
    from ltlsafe.train.run import Checkpoint, train

    torch.set_num_threads(1)
    *shorter, (last, last_path) = todo
    points = [Checkpoint(TrainConfig.from_dict(c.config()), path) for c, path in shorter]
    start = time.perf_counter()
    import ltlsafe.mdp.shield_table  # noqa: F401  (registers the model shield's builder)

    result = train(TrainConfig.from_dict(last.config()), last_path, checkpoints=points)
    total = time.perf_counter() - start
    setup = total - result.seconds
    out: dict[str, tuple[Any, float]] = {last.run_id: (result, total)}
    for (cell, _), point in zip(shorter, result.checkpoints):
        out[cell.run_id] = (point, setup + point.seconds)
    return out


def unfinished(task: Task, runs: Path) -> tuple[list[CellOutcome], list[Cell]]:
    """After a task's worker died: the members that ended (their recorded outcomes) and
    the ones to run again."""
    ended, again = [], []
    for cell in task.cells:
        done = finished_outcome(cell, runs / cell.run_id)
        if done is not None and done.status == "ok":
            ended.append(done)
        else:
            again.append(cell)
    return ended, again


def member_dirs(task: Task, runs: Path) -> list[str]:
    """The members' run directories (as strings, to pickle to workers).

    Of a chain, a ``result.json`` left by an earlier attempt is removed first: the display
    reads the members' results while the chain runs, and must not take an old failure for
    the news (the worker clears the folders anyway when it starts them).
    """
    if task.chained:
        for cell in task.cells:
            (runs / cell.run_id / "result.json").unlink(missing_ok=True)
    return [str(runs / cell.run_id) for cell in task.cells]
