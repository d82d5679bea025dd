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
"""

from __future__ import annotations

import importlib
import importlib.metadata
import os
import platform
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ltlsafe import __version__, atomic
from ltlsafe.errors import ConfigError
from ltlsafe.rundir import RunDir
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
    """

    run_dir: Path
    model_path: Path
    timesteps: int
    seconds: float
    steps_per_second: float
    final_lambda: float | None
    interventions: int
    shield_failures: int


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
    torch.set_num_threads(1)  # 2 threads on a busy 2-core box is 10-50x slower (REFERENCE.md)
    torch.use_deterministic_algorithms(True, warn_only=True)
    set_random_seed(int(seed) % 2**32)


def build_layer(config: TrainConfig, core: Any) -> Any:
    """The :class:`~ltlsafe.safety.layer.ConstraintLayer` of ``config`` for ``core``'s copies."""
    from ltlsafe.safety.constraint import compile_spec
    from ltlsafe.safety.lagrangian import LagrangeMultiplier
    from ltlsafe.safety.layer import ConstraintLayer

    lagrangian = None
    if config.mode == "lagrangian":
        lagrangian = LagrangeMultiplier(
            config.lagrangian_init, config.lagrangian_lr, config.cost_limit
        )
    return ConstraintLayer(
        compile_spec(config.resolved_spec),
        int(core.num_envs),
        mode=config.mode,
        penalty_coef=config.resolved_penalty_coef,
        lagrangian=lagrangian,
        nvec=np.asarray(core.single_action_space.nvec).reshape(-1),
        predict_labels=getattr(core, "predict_labels", None),
        product_obs=config.product_obs,
        label_names=tuple(core.label_names),
        spec=config.resolved_spec,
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


def train(
    config: TrainConfig,
    run_dir: str | os.PathLike[str],
    *,
    force: bool = False,
    callbacks: Sequence[Any] = (),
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

    Returns:
        A :class:`RunResult`.

    Raises:
        ConfigError: Before any training, for a bad field, environment option or spec, or
            a folder that holds a run (without ``force``).
        OutputError: A file of the run cannot be written (full or read-only disk); what
            the run wrote so far is removed.
    """
    config.validate()
    config.check_environment()
    run = RunDir(run_dir)
    created = run.prepare(force=force)
    try:
        return _train_into(config, run, callbacks)
    except BaseException:
        # A run without its model (disk full, Ctrl-C, a crash) is not a run: leave nothing
        # that a later evaluate or sweep could mistake for one.
        run.discard(created=created)
        raise


def _train_into(config: TrainConfig, run: RunDir, callbacks: Sequence[Any] = ()) -> RunResult:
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
    model.learn(
        total_timesteps=config.total_timesteps,
        callback=[callback, *callbacks],
        progress_bar=config.progress_bar,
        tb_log_name="ppo",
    )
    seconds = time.perf_counter() - start
    model_path = run.model
    with atomic.atomic_path(model_path) as tmp, open(tmp, "wb") as fh:
        model.save(fh)
    final_lambda = venv.lagrangian.value if venv.lagrangian is not None else None
    timesteps = int(model.num_timesteps)
    result = RunResult(
        run_dir=out,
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
            "lambda_history": callback.lambda_history,
            "interventions": result.interventions,
            "shield_failures": result.shield_failures,
        },
    )
    return result
