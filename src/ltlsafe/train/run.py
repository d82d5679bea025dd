"""Train one :class:`~ltlsafe.config.TrainConfig` into a run directory.

``train(config, run_dir)`` validates the config (environment options, spec atoms) before any
training, seeds torch / numpy / the environment copies, builds the batched core, the
constraint layer and the learner (``algo``: SB3's PPO by default), trains, and writes (all atomically)::

    run_dir/config.json    the validated config (loads back with TrainConfig.from_dict)
    run_dir/run.json       package versions, final λ, wall time, throughput
    run_dir/progress.csv   one row per rollout (ltlsafe.rundir.PROGRESS_COLUMNS)
    run_dir/model.zip      the SB3 model (of the config's algo)
    run_dir/tb/            TensorBoard logs, when tensorboard is installed

The same config and seed give the same model (single torch thread, deterministic torch ops).

``train(config, run_dir, checkpoints=[Checkpoint(shorter_config, other_dir), ...])`` also
writes, on the way, the run of each shorter budget (training chains, used by sweeps): with a
constant learning rate and clip range, the model after the update that follows the rollout
first reaching ``B`` timesteps *is* the model of a run with ``total_timesteps=B`` (PPO's loop
only stops later; nothing else reads the total), so its four files are written then, as a
run of that budget would write them.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import importlib.metadata
import os
import platform
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ltlsafe import __version__, atomic
from ltlsafe.config import TrainConfig
from ltlsafe.errors import ConfigError
from ltlsafe.learners import get_algorithm
from ltlsafe.rollout.actors import attach_policy
from ltlsafe.rollout.venv import build_venv, seed_everything
from ltlsafe.rundir import RunDir, progress_csv
from ltlsafe.train.algorithms import effective_policy, make_model, policy_spec

__all__ = ["Checkpoint", "RunResult", "make_ppo", "policy_spec", "train"]

#: Packages whose versions are recorded in ``run.json``.
RECORDED_PACKAGES = (
    "numpy",
    "scipy",
    "torch",
    "stable-baselines3",
    "sb3-contrib",
    "gymnasium",
    "pandas",
    "pyarrow",
    "stormpy",
)


@dataclass(frozen=True)
class RunResult:
    """What :func:`train` produced.

    Attributes:
        run_dir: The run directory.
        model_path: ``run_dir/model.zip``.
        timesteps: Environment steps trained.
        seconds: Wall time of the training loop.
        steps_per_second: ``timesteps / seconds``.
        final_lambda: λ at the end (mode ``lagrangian``), else ``None``.
        interventions: Shield interventions during training.
        shield_failures: Steps on which the shield found no safe action.
        checkpoints: The runs of the shorter budgets saved on the way (one per
            :class:`Checkpoint`, in the order given); their ``seconds`` is the training
            loop's time up to the checkpoint.
    """

    run_dir: Path
    model_path: Path
    timesteps: int
    seconds: float
    steps_per_second: float
    final_lambda: float | None
    interventions: int
    shield_failures: int
    checkpoints: tuple[RunResult, ...] = field(default=())


@dataclass(frozen=True)
class Checkpoint:
    """A shorter budget of a run, written into its own run directory on the way.

    Attributes:
        config: The shorter run's config: the run's own but for ``total_timesteps``
            (at most the run's).
        run_dir: Where its ``config.json``, ``model.zip``, ``progress.csv`` and
            ``run.json`` go (prepared as :func:`train` prepares its own folder).
    """

    config: TrainConfig
    run_dir: Path


def package_versions() -> dict[str, str]:
    """Installed versions of the packages that shape a run's results."""
    out = {"ltlsafe": __version__, "python": platform.python_version()}
    for name in RECORDED_PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


@contextlib.contextmanager
def unchecked_distributions() -> Iterator[None]:
    """``torch.distributions`` without argument validation, restored on exit.

    SB3 builds one ``Categorical`` per sub-action on every forward pass, and validating its
    logits costs ≈ 6 % of a Serving training (measured, CPU time). Logits that are not
    finite still fail loudly: sampling from them raises in ``torch.multinomial``.
    """
    import torch

    before = torch.distributions.Distribution._validate_args
    torch.distributions.Distribution.set_default_validate_args(False)
    try:
        yield
    finally:
        torch.distributions.Distribution.set_default_validate_args(before)


def make_ppo(config: TrainConfig, venv: Any, tensorboard_log: str | None = None) -> Any:
    """The learner of ``config`` on ``venv`` (:func:`ltlsafe.train.algorithms.make_model`;
    the name is older than the ``algo`` key)."""
    return make_model(config, venv, tensorboard_log=tensorboard_log)


def _tensorboard_available() -> bool:
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        return False
    return True


def tensorboard_logging(config: TrainConfig) -> bool:
    """Whether :func:`train` writes TensorBoard logs for ``config`` here (asked and installed).

    Such a run takes no checkpoints: its event files cannot be cut at a checkpoint.
    """
    return bool(config.tensorboard) and _tensorboard_available()


def constant_schedules(config: TrainConfig) -> bool:
    """Whether PPO's learning rate and clip range are constants, not schedules.

    SB3 feeds ``progress_remaining = 1 - steps / total_timesteps`` to its schedules: only a
    constant is the same function of the steps whatever the total, which is what makes a
    checkpoint the run of its own budget. :class:`TrainConfig` holds plain numbers today;
    the check keeps a future schedule out of chains.
    """
    values = (config.learning_rate, config.clip_range)
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def check_checkpoints(
    config: TrainConfig, run_dir: str | os.PathLike[str], checkpoints: Sequence[Checkpoint]
) -> None:
    """Refuse checkpoints whose model would not be the model of their own budget.

    Raises:
        ConfigError: A checkpoint's config differs from ``config`` in more than
            ``total_timesteps`` or has a larger budget, two run folders (``run_dir``'s
            included) coincide, the learning rate or clip range is not a constant (a
            schedule reads the total), or the run writes TensorBoard logs.
    """
    if not checkpoints:
        return
    if not get_algorithm(config.algo).on_policy:
        # A replay buffer is not saved with the model: a longer run's model at B timesteps
        # saw a buffer that a run of budget B would also have, but its next update differs.
        raise ConfigError(
            f"checkpoints: only on-policy learners take checkpoints, not algo {config.algo!r}"
        )
    if not constant_schedules(config):
        raise ConfigError("checkpoints: the learning rate and clip range must be constants")
    if tensorboard_logging(config):
        raise ConfigError("checkpoints: not with TensorBoard logs (set tensorboard: false)")
    own = {k: v for k, v in config.to_dict().items() if k != "total_timesteps"}
    folders = {Path(run_dir).resolve()}
    for point in checkpoints:
        other = point.config.to_dict()
        budget = other.pop("total_timesteps")
        changed = sorted(k for k in own if own[k] != other.get(k))
        if changed:
            raise ConfigError(f"checkpoints: a checkpoint's config differs in {changed}")
        if budget > config.total_timesteps:
            raise ConfigError(
                f"checkpoints: budget {budget} exceeds the run's {config.total_timesteps}"
            )
        folders.add(Path(point.run_dir).resolve())
    if len(folders) != len(checkpoints) + 1:
        raise ConfigError("checkpoints: two checkpoints share a run directory")


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Inside, SIGTERM (``kill``, a scheduler's stop) raises ``KeyboardInterrupt`` as Ctrl-C
    does, so :func:`train` removes the unfinished run (its default would end the process on
    the spot and leave config.json and progress.csv without a model, which the next
    ``train`` into that folder refuses). Only in the main thread; elsewhere a no-op."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def train(
    config: TrainConfig,
    run_dir: str | os.PathLike[str],
    *,
    force: bool = False,
    callbacks: Sequence[Any] = (),
    checkpoints: Sequence[Checkpoint] = (),
) -> RunResult:
    """Train the config's learner under ``config`` and write the run directory.

    Args:
        config: A :class:`TrainConfig` (validated again here, with the environment and spec).
        run_dir: Folder to write (created). A folder that already holds a run (any of
            :data:`ltlsafe.rundir.MODEL_FILES`) is refused, so that no result of another
            model stays beside the new one.
        force: Remove an earlier run's files first instead of refusing.
        callbacks: More SB3 callbacks (``BaseCallback``), run after the constraint's own
            (e.g. checkpoints, evaluations).
        checkpoints: Shorter budgets of this run to write on the way, each into its own
            folder (:class:`Checkpoint`; :func:`check_checkpoints` says which are allowed).

    Returns:
        A :class:`RunResult`.

    Raises:
        ConfigError: Before any training, for a bad field, environment option or spec, a
            folder that holds a run (without ``force``), a folder another process is
            writing (its ``run.lock``, naming the holder's pid) or a checkpoint refused by
            :func:`check_checkpoints`.
        OutputError: A file of the run cannot be written (full or read-only disk); what
            the run (and its checkpoints) wrote so far is removed.
    """
    config.validate()
    config.check_environment()
    check_checkpoints(config, run_dir, checkpoints)
    for point in checkpoints:
        point.config.validate()
    folders = [RunDir(run_dir), *(RunDir(point.run_dir) for point in checkpoints)]
    for folder in folders:  # refuse an earlier run before a lock file is made anywhere
        folder.check_new_run(force=force)
    with contextlib.ExitStack() as locks:
        prepared: list[tuple[RunDir, bool]] = []
        try:
            for folder in folders:
                # Whether the folder is new decides what a failure removes: the lock
                # creates it, so look first. One writer per folder from here on.
                created = not os.path.lexists(folder.root)
                try:
                    locks.enter_context(folder.lock("train"))
                except BaseException:
                    if created:  # not ours to clear beyond the empty folder we made
                        with contextlib.suppress(OSError):
                            folder.root.rmdir()
                    raise
                prepared.append((folder, created))
                folder.prepare(force=force)
            return _train_into(config, folders[0], callbacks, checkpoints)
        except BaseException:
            # A run without its model (disk full, Ctrl-C, a crash) is not a run: leave
            # nothing that a later evaluate or sweep could mistake for one. A checkpoint
            # already written goes too: the caller asked for the whole run.
            for folder, created in prepared:
                folder.discard(created=created)
            raise


def _train_into(
    config: TrainConfig,
    run: RunDir,
    callbacks: Sequence[Any] = (),
    checkpoints: Sequence[Checkpoint] = (),
) -> RunResult:
    """The training itself, into a prepared run folder."""
    out = run.root
    atomic.write_json(run.config, config.to_dict())

    seed_everything(config.seed)
    from ltlsafe.train.hooks import ConstraintCallback

    venv = build_venv(config)
    tb = str(out / "tb") if config.tensorboard and _tensorboard_available() else None
    model = make_model(config, venv, tensorboard_log=tb)
    attach_policy(config, venv, model)
    # Off-policy learners end a "rollout" every train_freq steps: one row per 1,000 steps.
    every = 0 if get_algorithm(config.algo).on_policy else max(1000, config.n_envs)
    callback = ConstraintCallback(venv, run.progress, row_every=every)
    start = time.perf_counter()
    saver = _checkpoint_saver(checkpoints, venv, callback, start)
    with unchecked_distributions():
        model.learn(
            total_timesteps=config.total_timesteps,
            callback=[callback, *callbacks, *([saver] if saver is not None else [])],
            progress_bar=config.progress_bar,
            tb_log_name=config.algo,
        )
    paused = saver.paused if saver is not None else 0.0
    seconds = time.perf_counter() - start - paused  # a run of this budget saves no checkpoint
    result = _write_run(run, config, model, venv, callback, seconds)
    if saver is not None:
        result = dataclasses.replace(result, checkpoints=tuple(saver.results))
    return result


def _write_run(
    run: RunDir, config: TrainConfig, model: Any, venv: Any, callback: Any, seconds: float
) -> RunResult:
    """Write ``model.zip`` and ``run.json`` (and ``progress.csv``) of the model as it is now."""
    if callback.progress_path != run.progress:  # a checkpoint: the rows up to now
        atomic.write_text(run.progress, progress_csv(callback.rows))
    model_path = run.model
    with atomic.atomic_path(model_path) as tmp, open(tmp, "wb") as fh:
        model.save(fh)
    final_lambda = venv.lagrangian.value if venv.lagrangian is not None else None
    timesteps = int(model.num_timesteps)
    result = RunResult(
        run_dir=run.root,
        model_path=model_path,
        timesteps=timesteps,
        seconds=seconds,
        steps_per_second=timesteps / max(seconds, 1e-9),
        final_lambda=final_lambda,
        interventions=int(venv.layer.total_interventions),
        shield_failures=int(venv.layer.total_failures),
    )
    atomic.write_json(
        run.run_info,
        {
            "versions": package_versions(),
            "algo": config.algo,
            "policy": effective_policy(config),
            "policy_kwargs": _jsonable(model.policy_kwargs),
            "shaping": config.resolved_shaping,
            "timesteps": timesteps,
            "seconds": seconds,
            "steps_per_second": result.steps_per_second,
            "final_lambda": final_lambda,
            "lambda_history": list(callback.lambda_history),
            "interventions": result.interventions,
            "shield_failures": result.shield_failures,
        },
    )
    return result


def _jsonable(value: Any) -> Any:
    """``value`` for JSON: a class (A2C's optimizer_class) as ``module.Name``, else repr."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, type):
        return f"{value.__module__}.{value.__qualname__}"
    return repr(value)


def _checkpoint_saver(
    checkpoints: Sequence[Checkpoint], venv: Any, constraint: Any, start: float
) -> Any:
    """An SB3 callback writing each checkpoint's run when its budget is reached (or ``None``).

    It runs at the start of a rollout, i.e. after the update that followed the rollout
    reaching the budget: where a run of that budget's ``learn`` returns. Budgets the last
    rollout reaches are written when training ends. The time it takes is left out of the
    later runs' ``seconds`` (``paused``).
    """
    if not checkpoints:
        return None
    from stable_baselines3.common.callbacks import BaseCallback

    pending = sorted(checkpoints, key=lambda point: point.config.total_timesteps)
    order = {id(point): i for i, point in enumerate(checkpoints)}

    class Saver(BaseCallback):
        def __init__(self) -> None:
            super().__init__(verbose=0)
            self.paused = 0.0
            self.results: list[RunResult] = [None] * len(checkpoints)  # type: ignore[list-item]

        def _on_rollout_start(self) -> None:
            while pending and self.num_timesteps >= pending[0].config.total_timesteps:
                self._save(pending.pop(0))

        def _on_training_end(self) -> None:
            while pending:
                self._save(pending.pop(0))

        def _on_step(self) -> bool:
            return True

        def _save(self, point: Checkpoint) -> None:
            began = time.perf_counter()
            seconds = began - start - self.paused
            run = RunDir(point.run_dir)
            atomic.write_json(run.config, point.config.to_dict())
            with _as_budget(self.model, point.config.total_timesteps):
                result = _write_run(run, point.config, self.model, venv, constraint, seconds)
            self.results[order[id(point)]] = result
            self.paused += time.perf_counter() - began

    return Saver()


@contextlib.contextmanager
def _as_budget(model: Any, total: int) -> Iterator[None]:
    """The model as a run of ``total`` timesteps would save it.

    SB3 saves two values that depend on the total, read by nothing but schedules:
    ``_total_timesteps`` and ``_current_progress_remaining`` (``1 - steps / total``, as
    ``learn`` sets it after the last rollout). Both are restored afterwards, so the longer
    run goes on unchanged (``tests/train/test_checkpoints.py`` pins the saved values).
    """
    saved = model._total_timesteps, model._current_progress_remaining
    model._total_timesteps = int(total)
    model._current_progress_remaining = 1.0 - float(model.num_timesteps) / float(total)
    try:
        yield
    finally:
        model._total_timesteps, model._current_progress_remaining = saved
