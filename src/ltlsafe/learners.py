"""The learners a run can train: the table of algorithms, and what each takes from the config.

``algo`` names one row of :data:`ALGORITHMS`: the Stable-Baselines3 (or sb3-contrib) class,
whether it learns on-policy (from a rollout buffer that the Lagrangian re-shapes) or
off-policy (from a replay buffer), whether mode ``lagrangian`` trains it with a cost critic
(SAC and TD3: :mod:`ltlsafe.rollout.cost_critic`), the action spaces it accepts, and which
of the config's PPO fields it takes (:data:`ROLLOUT_FIELDS`). A PPO field the algorithm
lacks is refused when set to a non-default value (never silently ignored); the algorithm's
other hyperparameters go through ``algo_kwargs``.

This module sits in the config layer (beside :mod:`ltlsafe.config`): validation, loading a
model (:mod:`ltlsafe.rollout.model_io`) and training (:mod:`ltlsafe.train.algorithms`) all
read the same table. Nothing here imports a learner until :func:`algorithm_class` is called.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ltlsafe.errors import ConfigError

#: The config's PPO fields (TrainConfig keys of the same names).
ROLLOUT_FIELDS = (
    "n_steps",
    "batch_size",
    "n_epochs",
    "gae_lambda",
    "clip_range",
    "ent_coef",
    "vf_coef",
    "max_grad_norm",
)

#: Keyword arguments ltlsafe sets itself: never through ``algo_kwargs``.
RESERVED_KWARGS = (
    "policy",
    "env",
    "seed",
    "device",
    "verbose",
    "tensorboard_log",
    "policy_kwargs",
    "learning_rate",
    "gamma",
)


@dataclass(frozen=True)
class Algorithm:
    """One learner ltlsafe can train.

    Attributes:
        name: The value of the config key ``algo``.
        target: ``module:Class`` of the learner.
        on_policy: Learns from rollouts (PPO's loop); else from a replay buffer.
        actions: The action space kinds it accepts (``Discrete``, ``MultiDiscrete``, ``Box``).
        fields: The PPO fields (:data:`ROLLOUT_FIELDS`) it takes, under the same names.
        package: The distribution that provides it (for the error when it is missing).
        cost_critic: Mode ``lagrangian`` trains it with a cost critic beside its reward
            critic (the off-policy Lagrangian); the class is then the one of
            :func:`ltlsafe.rollout.model_io.learner_class`, not :attr:`target`.
    """

    name: str
    target: str
    on_policy: bool
    actions: tuple[str, ...]
    fields: tuple[str, ...]
    package: str = "stable-baselines3"
    cost_critic: bool = False


_ALL = ROLLOUT_FIELDS
_DISCRETE = ("Discrete", "MultiDiscrete")
_ANY = ("Discrete", "MultiDiscrete", "Box")

#: Every learner, by ``algo`` value.
ALGORITHMS: dict[str, Algorithm] = {
    a.name: a
    for a in (
        Algorithm("ppo", "stable_baselines3:PPO", True, _ANY, _ALL),
        Algorithm(
            "a2c",
            "stable_baselines3:A2C",
            True,
            _ANY,
            ("n_steps", "gae_lambda", "ent_coef", "vf_coef", "max_grad_norm"),
        ),
        Algorithm(
            "trpo",
            "sb3_contrib:TRPO",
            True,
            _ANY,
            ("n_steps", "batch_size", "gae_lambda"),
            "sb3-contrib",
        ),
        Algorithm("maskable_ppo", "sb3_contrib:MaskablePPO", True, _DISCRETE, _ALL, "sb3-contrib"),
        Algorithm(
            "sac", "stable_baselines3:SAC", False, ("Box",), ("batch_size",), cost_critic=True
        ),
        Algorithm(
            "td3", "stable_baselines3:TD3", False, ("Box",), ("batch_size",), cost_critic=True
        ),
        Algorithm("tqc", "sb3_contrib:TQC", False, ("Box",), ("batch_size",), "sb3-contrib"),
        Algorithm(
            "dqn", "stable_baselines3:DQN", False, ("Discrete",), ("batch_size", "max_grad_norm")
        ),
        Algorithm(
            "qrdqn",
            "sb3_contrib:QRDQN",
            False,
            ("Discrete",),
            ("batch_size", "max_grad_norm"),
            "sb3-contrib",
        ),
    )
}

#: The ``algo`` values, in table order.
ALGO_NAMES = tuple(ALGORITHMS)
#: The learners whose rollout buffer the Lagrangian re-shapes.
ON_POLICY = tuple(a.name for a in ALGORITHMS.values() if a.on_policy)
#: The learners mode ``lagrangian`` trains: on-policy ones, and those with a cost critic.
LAGRANGIAN = tuple(a.name for a in ALGORITHMS.values() if a.on_policy or a.cost_critic)


def get_algorithm(name: str) -> Algorithm:
    """The row of ``name``; a :class:`ConfigError` naming the allowed values otherwise."""
    try:
        return ALGORITHMS[name]
    except KeyError:
        raise ConfigError(
            f"algo: unknown learner {name!r}; allowed: {', '.join(ALGO_NAMES)}"
        ) from None


def algorithm_class(name: str) -> Any:
    """The learner class of ``name`` (imported now).

    Raises:
        ConfigError: An unknown name, or its package is not installed.
    """
    algo = get_algorithm(name)
    module, _, attr = algo.target.partition(":")
    try:
        return getattr(importlib.import_module(module), attr)
    except ImportError:
        raise ConfigError(
            f"algo: {name!r} needs the package {algo.package} (pip install {algo.package})"
        ) from None


def check_fields(
    name: str,
    values: Mapping[str, Any],
    defaults: Mapping[str, Any],
    algo_kwargs: Mapping[str, Any],
) -> None:
    """Refuse PPO fields ``name`` lacks when set, and ``algo_kwargs`` that shadow the config.

    Args:
        name: The ``algo`` value.
        values: The config's values of :data:`ROLLOUT_FIELDS` (others are ignored).
        defaults: Their defaults (a field at its default is not "set").
        algo_kwargs: The learner's own keyword arguments.

    Raises:
        ConfigError: Naming the first offending field and what to do instead.
    """
    algo = get_algorithm(name)
    for field_name in ROLLOUT_FIELDS:
        default = defaults[field_name]
        if field_name in algo.fields or values.get(field_name, default) == default:
            continue
        takes = ", ".join(algo.fields) or "none of them"
        raise ConfigError(
            f"{field_name}: algo {name!r} has no {field_name} (of the PPO fields it takes "
            f"{takes}); leave it at {default!r} and give {name}'s own settings in algo_kwargs"
        )
    for key in algo_kwargs:
        if key in RESERVED_KWARGS:
            raise ConfigError(
                f"algo_kwargs.{key}: set by ltlsafe (use the config key of that name, or "
                "policy/policy_kwargs/net_arch for the network)"
            )
        if key in algo.fields:
            raise ConfigError(f"algo_kwargs.{key}: use the config key {key} instead")


def check_support(name: str, *, action_space: str, mode: str) -> None:
    """Refuse a learner on an action space it cannot act in, or in a mode it cannot train in.

    Args:
        name: The ``algo`` value.
        action_space: The kind of the environment's action space (``Box``, ``Discrete``…).
        mode: The constraint mode.

    Raises:
        ConfigError: Naming what is supported.
    """
    algo = get_algorithm(name)
    if action_space not in algo.actions:
        fitting = [a.name for a in ALGORITHMS.values() if action_space in a.actions]
        raise ConfigError(
            f"algo: {name!r} acts in {'/'.join(algo.actions)} action spaces, and this "
            f"environment's actions are {action_space}; learners for {action_space}: "
            f"{', '.join(fitting)}"
        )
    if mode == "lagrangian" and name not in LAGRANGIAN:
        raise ConfigError(
            f"mode: 'lagrangian' has no form for algo {name!r} (it needs an on-policy "
            f"learner or one with a cost critic); use algo {', '.join(LAGRANGIAN)}, or mode "
            "penalty/shield with this learner"
        )


def space_kind(space: Any) -> str:
    """``Box``, ``Discrete``, ``MultiDiscrete`` (the class name of a Gymnasium space)."""
    return type(space).__name__
