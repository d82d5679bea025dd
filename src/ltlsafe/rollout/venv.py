"""The environment a policy acts in, as training and evaluation build it, and its seeding.

:func:`build_venv` is a config's batched core behind its constraint layer
(:func:`build_layer`: the monitor, the mode, the shield, the Lagrangian's λ) as an SB3
``VecEnv`` (:class:`~ltlsafe.rollout.vec_env.ConstrainedVecEnv`, with potential-based
shaping when the config asks for it). :func:`seed_everything` seeds Python, numpy and torch.
Training, evaluation and the verifier's fresh episodes all build their environment here, so
a shield run evaluates and validates with its shield on.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from gymnasium import spaces

from ltlsafe.config import TrainConfig, make_core
from ltlsafe.errors import ConfigError
from ltlsafe.learners import get_algorithm

__all__ = ["build_layer", "build_venv", "seed_everything"]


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


def build_layer(config: TrainConfig, core: Any) -> Any:
    """The :class:`~ltlsafe.safety.layer.ConstraintLayer` of ``config`` for ``core``'s copies."""
    from ltlsafe.rollout.vec_env import sub_action_counts
    from ltlsafe.safety.constraint import compile_spec
    from ltlsafe.safety.lagrangian import LagrangeMultiplier
    from ltlsafe.safety.layer import ConstraintLayer

    monitor = compile_spec(config.resolved_spec)
    nvec = sub_action_counts(core.single_action_space)
    source: Any = None
    if config.mode == "shield" and config.shield_kind == "model":
        from ltlsafe.rollout.shield_source import model_shield_source

        source = model_shield_source(config, core, monitor)
    elif config.mode == "shield" and config.shield_kind == "lookahead":
        from ltlsafe.rollout.shield_source import lookahead_shield_source

        source = lookahead_shield_source(config, core, monitor, nvec)
    lagrangian = None
    if config.mode == "lagrangian":
        lagrangian = LagrangeMultiplier(
            config.lagrangian_init, config.lagrangian_lr, config.cost_limit
        )
    layer = ConstraintLayer(
        monitor,
        int(core.num_envs),
        mode=config.mode,
        penalty_coef=config.resolved_penalty_coef,
        lagrangian=lagrangian,
        nvec=nvec,
        predict_labels=getattr(core, "predict_labels", None),
        product_obs=config.product_obs,
        label_names=tuple(core.label_names),
        spec=config.resolved_spec,
        shield_source=source,
    )
    if layer.shield is not None and isinstance(core.single_action_space, spaces.Box):
        # The layer calls shield.filter(actions, probs): the Box shield speaks the same.
        layer.shield = box_shield(config, core, layer)  # type: ignore[assignment]
    return layer


def box_shield(config: TrainConfig, core: Any, layer: Any) -> Any:
    """The :class:`~ltlsafe.safety.box_shield.BoxShield` of a ``Box``-action core."""
    from ltlsafe.envs.generic.hooks import load_target
    from ltlsafe.safety.box_shield import BoxShield

    hooks = {
        name: load_target(name, getattr(config, name).strip())
        if getattr(config, name).strip()
        else None
        for name in ("shield_projection", "safe_action")
    }
    space = core.single_action_space
    return BoxShield(
        np.asarray(space.low).reshape(-1),
        np.asarray(space.high).reshape(-1),
        layer.shield.predict_labels,
        layer.cost_monitor,
        observe=getattr(core, "observe", None),
        projection=hooks["shield_projection"],
        safe_action=hooks["safe_action"],
        candidates=config.shield_candidates,
        seed=config.seed,
        steps=layer.episode_steps,
    )


def build_venv(config: TrainConfig, num_envs: int | None = None, seed: int | None = None) -> Any:
    """The batched core of ``config`` behind the constraint layer, as an SB3 ``VecEnv``.

    A Lagrangian run of a learner with a cost critic gets the reward and the cost apart
    (``separate_cost``); every other run, the layer's shaped reward.
    """
    from ltlsafe.rollout.shaping import PotentialShaping
    from ltlsafe.rollout.vec_env import ConstrainedVecEnv

    core = make_core(config, num_envs)
    weight = config.resolved_shaping
    shaping = PotentialShaping(core, weight, config.gamma) if weight > 0 else None
    return ConstrainedVecEnv(
        core,
        build_layer(config, core),
        seed=config.seed if seed is None else seed,
        shaping=shaping,
        separate_cost=config.mode == "lagrangian" and get_algorithm(config.algo).cost_critic,
    )
