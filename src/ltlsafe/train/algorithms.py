"""Building the learner a config names (``algo``), on the constrained VecEnv.

:func:`make_model` constructs the row of :data:`ltlsafe.learners.ALGORITHMS`: the config's
common settings (learning rate, γ, seed, policy and network) for every learner, the PPO
fields the learner takes (:attr:`~ltlsafe.learners.Algorithm.fields`, under the same
names), then ``algo_kwargs``. The constraint lives in the environment wrapper, so penalty,
shield and product observations work with every learner. The Lagrangian re-shapes an
on-policy learner's rollout; SAC and TD3 get their cost-critic class instead
(:func:`ltlsafe.rollout.model_io.learner_class`); the other off-policy learners are refused
earlier, by the config.
"""

from __future__ import annotations

import importlib
from typing import Any

from ltlsafe.config import TrainConfig
from ltlsafe.errors import ConfigError
from ltlsafe.learners import get_algorithm
from ltlsafe.rollout.model_io import learner_class

__all__ = ["DEFAULT_BUFFER", "effective_policy", "make_model", "policy_spec"]

#: SB3's replay buffer size; an off-policy run gets ``min(DEFAULT_BUFFER, total_timesteps)``
#: unless ``algo_kwargs`` sets ``buffer_size`` (a buffer larger than the run is never filled).
DEFAULT_BUFFER = 1_000_000

#: Learners whose policy is SB3's ``ActorCriticPolicy``, so an environment's own
#: actor-critic policy (its profile's) fits them; the others get ``MlpPolicy``.
_ACTOR_CRITIC = ("ppo", "a2c", "trpo")


def effective_policy(config: TrainConfig) -> str:
    """The policy the learner is built with: ``MlpPolicy`` or ``module:Class``.

    An empty ``policy`` is the environment's own for the actor-critic learners (PPO, A2C,
    TRPO), ``MlpPolicy`` for the others (an environment's policy is an ActorCriticPolicy).
    """
    if config.policy.strip() or config.algo in _ACTOR_CRITIC:
        return config.resolved_policy
    return "MlpPolicy"


def policy_spec(config: TrainConfig) -> tuple[Any, dict[str, Any]]:
    """The SB3 policy (``"MlpPolicy"`` or a class) and its ``policy_kwargs`` for ``config``."""
    name = effective_policy(config)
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


def learner_kwargs(config: TrainConfig) -> dict[str, Any]:
    """The keyword arguments of the learner's class beyond policy, env and logging."""
    algo = get_algorithm(config.algo)
    kwargs: dict[str, Any] = {"learning_rate": config.learning_rate, "gamma": config.gamma}
    kwargs.update({name: getattr(config, name) for name in algo.fields})
    if not algo.on_policy:
        kwargs["buffer_size"] = min(DEFAULT_BUFFER, int(config.total_timesteps))
    kwargs.update(config.algo_kwargs)
    return kwargs


def make_model(config: TrainConfig, venv: Any, tensorboard_log: str | None = None) -> Any:
    """The learner of ``config`` on ``venv`` (CPU, seeded).

    Raises:
        ConfigError: The learner's package is missing, or its class refuses an argument
            (an unknown or out-of-range ``algo_kwargs`` entry), named in one line.
    """
    cls = learner_class(config.algo, config.mode)
    policy, policy_kwargs = policy_spec(config)
    try:
        return cls(
            policy,
            venv,
            policy_kwargs=policy_kwargs,
            tensorboard_log=tensorboard_log,
            seed=config.seed,
            device="cpu",
            verbose=0,
            **learner_kwargs(config),
        )
    except (TypeError, ValueError, AssertionError) as exc:
        reason = " ".join(str(exc).split())[:200] or type(exc).__name__
        if not config.algo_kwargs:  # then it was the policy class that refused
            field = "policy_kwargs" if config.policy_kwargs else "policy"
            raise ConfigError(
                f"{field}: the policy {config.resolved_policy} refused "
                f"{dict(config.policy_kwargs) or 'its arguments'}: {reason}"
            ) from exc
        raise ConfigError(f"algo_kwargs: {config.algo} refused its arguments ({reason})") from None
