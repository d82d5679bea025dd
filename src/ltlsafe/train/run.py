"""Train one :class:`~ltlsafe.train.config.TrainConfig` into a run directory.

``train(config, run_dir)`` validates the config (environment options, spec atoms) before any
training, seeds torch / numpy / the environment copies, builds the batched core, the
constraint layer and SB3's PPO, trains, and writes (all atomically)::

    run_dir/config.json    the validated config (loads back with TrainConfig.from_dict)
    run_dir/run.json       package versions, final λ, wall time, throughput
    run_dir/progress.csv   one row per rollout (ltlsafe.rundir.PROGRESS_COLUMNS)
    run_dir/model.zip      the SB3 PPO model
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
from ltlsafe.errors import ConfigError
from ltlsafe.rundir import RunDir, progress_csv
from ltlsafe.train.config import TrainConfig, make_core

#: Packages whose versions are recorded in ``run.json``.
RECORDED_PACKAGES = (
    "numpy",
    "scipy",
    "torch",
    "stable-baselines3",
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


def seed_everything(seed: int) -> None:
    """Seed Python, numpy and torch, one torch thread, deterministic torch ops.

    numpy's global generator takes seeds below 2**32 only, so a larger seed (an evaluation
    seed offset from a training seed near the top) seeds it modulo 2**32; seeds below keep
    their value.

    Raises:
        ConfigError: A negative seed.
    """
    import torch
    from stable_baselines3.common.utils import set_random_seed

    if int(seed) < 0:
        raise ConfigError(f"seed: must be >= 0, got {seed!r}")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    torch.set_num_threads(1)  # 2 threads on a busy 2-core box is 10-50x slower (docs/design.md)
    torch.use_deterministic_algorithms(True, warn_only=True)
    set_random_seed(int(seed) % 2**32)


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


def build_layer(config: TrainConfig, core: Any) -> Any:
    """The :class:`~ltlsafe.safety.layer.ConstraintLayer` of ``config`` for ``core``'s copies."""
    from ltlsafe.safety.constraint import compile_spec
    from ltlsafe.safety.lagrangian import LagrangeMultiplier
    from ltlsafe.safety.layer import ConstraintLayer
    from ltlsafe.train.vec_env import sub_action_counts

    monitor = compile_spec(config.resolved_spec)
    source = None
    if config.mode == "shield" and config.shield_kind == "model":
        from ltlsafe.train.shield_source import model_shield_source

        source = model_shield_source(config, core, monitor)
    lagrangian = None
    if config.mode == "lagrangian":
        lagrangian = LagrangeMultiplier(
            config.lagrangian_init, config.lagrangian_lr, config.cost_limit
        )
    return ConstraintLayer(
        monitor,
        int(core.num_envs),
        mode=config.mode,
        penalty_coef=config.resolved_penalty_coef,
        lagrangian=lagrangian,
        nvec=sub_action_counts(core.single_action_space),
        predict_labels=getattr(core, "predict_labels", None),
        product_obs=config.product_obs,
        label_names=tuple(core.label_names),
        spec=config.resolved_spec,
        shield_source=source,
    )


def build_venv(config: TrainConfig, num_envs: int | None = None, seed: int | None = None) -> Any:
    """The batched core of ``config`` behind the constraint layer, as an SB3 ``VecEnv``."""
    from ltlsafe.train.shaping import PotentialShaping
    from ltlsafe.train.vec_env import ConstrainedVecEnv

    core = make_core(config, num_envs)
    weight = config.resolved_shaping
    shaping = PotentialShaping(core, weight, config.gamma) if weight > 0 else None
    return ConstrainedVecEnv(
        core,
        build_layer(config, core),
        seed=config.seed if seed is None else seed,
        shaping=shaping,
    )


def policy_spec(config: TrainConfig) -> tuple[Any, dict[str, Any]]:
    """The SB3 policy (``"MlpPolicy"`` or a class) and its ``policy_kwargs`` for ``config``."""
    name = config.resolved_policy
    if name == "MlpPolicy":
        return name, {"net_arch": list(config.net_arch), **config.policy_kwargs}
    module, _, attr = name.partition(":")
    try:
        cls = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"policy: cannot import {name!r}: {exc}") from None
    kwargs = dict(config.policy_kwargs)
    if name == config.profile.policy:  # the environment's own policy reads its options
        kwargs.setdefault("env_options", dict(config.env_options))
    return cls, kwargs


def make_ppo(config: TrainConfig, venv: Any, tensorboard_log: str | None = None) -> Any:
    """SB3 PPO with the config's settings on ``venv`` (CPU, seeded)."""
    from stable_baselines3 import PPO

    policy, policy_kwargs = policy_spec(config)
    return PPO(
        policy,
        venv,
        learning_rate=config.learning_rate,
        n_steps=config.n_steps,
        batch_size=config.batch_size,
        n_epochs=config.n_epochs,
        gamma=config.gamma,
        gae_lambda=config.gae_lambda,
        clip_range=config.clip_range,
        ent_coef=config.ent_coef,
        vf_coef=config.vf_coef,
        max_grad_norm=config.max_grad_norm,
        policy_kwargs=policy_kwargs,
        tensorboard_log=tensorboard_log,
        seed=config.seed,
        device="cpu",
        verbose=0,
    )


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


def train(
    config: TrainConfig,
    run_dir: str | os.PathLike[str],
    *,
    force: bool = False,
    callbacks: Sequence[Any] = (),
    checkpoints: Sequence[Checkpoint] = (),
) -> RunResult:
    """Train PPO under ``config`` and write the run directory.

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
            folder that holds a run (without ``force``) or a checkpoint refused by
            :func:`check_checkpoints`.
        OutputError: A file of the run cannot be written (full or read-only disk); what
            the run (and its checkpoints) wrote so far is removed.
    """
    config.validate()
    config.check_environment()
    check_checkpoints(config, run_dir, checkpoints)
    run = RunDir(run_dir)
    prepared = [(run, run.prepare(force=force))]
    try:
        for point in checkpoints:
            point.config.validate()
            other = RunDir(point.run_dir)
            prepared.append((other, other.prepare(force=force)))
        return _train_into(config, run, callbacks, checkpoints)
    except BaseException:
        # A run without its model (disk full, Ctrl-C, a crash) is not a run: leave nothing
        # that a later evaluate or sweep could mistake for one. A checkpoint already written
        # goes too: the caller asked for the whole run.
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
    model = make_ppo(config, venv, tensorboard_log=tb)
    if config.mode == "shield" and config.shield_tiebreak == "policy":
        venv.set_policy(model.policy)
    callback = ConstraintCallback(venv, run.progress)
    start = time.perf_counter()
    saver = _checkpoint_saver(checkpoints, venv, callback, start)
    with unchecked_distributions():
        model.learn(
            total_timesteps=config.total_timesteps,
            callback=[callback, *callbacks, *([saver] if saver is not None else [])],
            progress_bar=config.progress_bar,
            tb_log_name="ppo",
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
            "policy": config.resolved_policy,
            "policy_kwargs": model.policy_kwargs,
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
