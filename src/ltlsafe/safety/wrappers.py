"""The constraint layer as a ``gymnasium.Wrapper`` for any single Gymnasium environment.

:class:`LTLConstraint` takes an environment, an LTL spec and a *labelling function*
``(observation, action, info) → {atom: bool | number}`` (by default ``info["labels"]``, the
convention of ltlsafe's own environments), runs the compiled monitor on every step and writes

* ``info["cost"]`` — the newly counted violations of this step (Safety-Gymnasium's key),
* ``info["ltl"]`` — the monitor verdict after the step (0 pending, 1 satisfied, 2 violated),
* ``info["ltl_final"]`` — the end-of-episode verdict, on the last step of an episode,
* ``info["shield_intervened"]`` / ``info["shield_failed"]`` in mode ``shield``.

Modes are those of the batched layer: ``none``, ``penalty`` (reward − coef × cost),
``lagrangian`` (reward − λ × cost; call ``wrapper.lagrangian.update(mean_cost)`` between
policy updates) and ``shield``. The shield needs to know the labels a candidate action would
produce, from ``predict_labels`` (an argument, or the environment's own method as
ltlsafe's environments have); an environment without it is refused with a message that says so.

Example — FrozenLake with the atom ``hole`` (the agent stands on a hole)::

    import gymnasium as gym
    from ltlsafe.safety.wrappers import LTLConstraint

    env = gym.make("FrozenLake-v1")
    desc = env.unwrapped.desc.reshape(-1)
    env = LTLConstraint(env, "G !hole", labelling=lambda obs, a, info: {"hole": desc[obs] == b"H"},
                        mode="penalty", penalty_coef=1.0)
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, SupportsFloat

import gymnasium
import numpy as np
from gymnasium import spaces

from ltlsafe.errors import ConfigError, LabelError
from ltlsafe.safety.constraint import CostMonitor, MonitorLike, check_mode, compile_spec
from ltlsafe.safety.lagrangian import LagrangeMultiplier
from ltlsafe.safety.layer import ConstraintLayer

#: ``(observation, action, info) → labels`` of the step just taken.
Labelling = Callable[[Any, Any, Mapping[str, Any]], Mapping[str, Any]]


def info_labels(obs: Any, action: Any, info: Mapping[str, Any]) -> Mapping[str, Any]:
    """The default labelling: ``info["labels"]`` (ltlsafe's environments fill it)."""
    labels = info.get("labels")
    if labels is None:
        raise LabelError(
            "the environment's info has no 'labels' entry; give LTLConstraint a labelling "
            "function (observation, action, info) -> {atom: value}"
        )
    return labels


class LTLConstraint(gymnasium.Wrapper):  # type: ignore[type-arg]
    """Monitor an LTL spec on any Gymnasium env and enforce it by penalty, λ or shield.

    The wrapper is the :class:`~ltlsafe.safety.layer.ConstraintLayer` with one copy: the
    same monitor, shaping and shield as batched training.

    Args:
        env: The environment (``Discrete`` or ``MultiDiscrete`` actions for ``shield``).
        spec: LTL formula text, or an already compiled monitor.
        labelling: ``(obs, action, info) → labels`` of the step; default ``info["labels"]``.
        mode: ``none``, ``penalty``, ``lagrangian`` or ``shield``.
        penalty_coef: Penalty per violation in mode ``penalty``.
        lagrangian: The multiplier in mode ``lagrangian`` (default: OmniSafe's λ₀ 0.001,
            lr 0.035, cost limit 0).
        predict_labels: For ``shield``: ``candidates → {atom: (K,) array}`` where
            ``candidates`` is ``(K,)`` (Discrete) or ``(K, m)`` (MultiDiscrete); default the
            environment's ``predict_labels`` method.
        product_obs: Append the automaton state (one-hot) to the observation (Box spaces
            only).
    """

    def __init__(
        self,
        env: gymnasium.Env[Any, Any],
        spec: str | MonitorLike,
        *,
        labelling: Labelling | None = None,
        mode: str = "none",
        penalty_coef: float = 1.0,
        lagrangian: LagrangeMultiplier | None = None,
        predict_labels: Callable[[np.ndarray], Mapping[str, Any]] | None = None,
        product_obs: bool = False,
    ) -> None:
        super().__init__(env)
        self.mode = check_mode(mode)
        self.ltl_spec = spec if isinstance(spec, str) else ""
        monitor = compile_spec(spec) if isinstance(spec, str) else spec
        self.labelling: Labelling = labelling or info_labels
        self._discrete = isinstance(env.action_space, spaces.Discrete)
        nvec, batched = None, None
        if mode == "shield":
            nvec = _sub_action_counts(env.action_space)
            predictor = predict_labels or _find_predictor(env)
            batched = _batched_predictor(predictor, self._discrete) if predictor else None
        base = env.observation_space
        if product_obs and not isinstance(base, spaces.Box):
            raise ConfigError(f"product_obs needs a Box observation space, got {base}")
        self.layer = ConstraintLayer(
            monitor,
            1,
            mode=mode,
            penalty_coef=penalty_coef,
            lagrangian=lagrangian,
            nvec=nvec,
            predict_labels=batched,
            product_obs=product_obs,
        )
        if product_obs and isinstance(base, spaces.Box):
            self.observation_space = self.layer.observation_space(base)
        self.episode_cost = 0.0

    @property
    def cost_monitor(self) -> CostMonitor:
        """The monitor state of the one copy."""
        return self.layer.cost_monitor

    @property
    def lagrangian(self) -> LagrangeMultiplier | None:
        """The multiplier in mode ``lagrangian``: call ``.update(mean_cost)`` between updates."""
        return self.layer.lagrangian

    @property
    def interventions(self) -> int:
        """Shield interventions since the wrapper was made."""
        return self.layer.total_interventions

    @property
    def shield_failures(self) -> int:
        """Steps on which the shield found no safe action."""
        return self.layer.total_failures

    def _observe(self, obs: Any) -> Any:
        if self.layer.product is None:
            return obs
        return self.layer.observe(np.asarray(obs, np.float32)[None])[0]

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset the environment and the monitor."""
        obs, info = self.env.reset(**kwargs)
        self.layer.reset()
        self.episode_cost = 0.0
        return self._observe(obs), info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step with the constraint; see the module docstring for the info keys.

        The constraint's work is plain Python on the step's scalars (the layer's
        :meth:`~ltlsafe.safety.layer.ConstraintLayer.after_step_one`); only the shield's
        check of candidate actions uses arrays.
        """
        intervened = failed = False
        layer = self.layer
        if layer.shield is not None:
            executed = self.layer.filter_actions(np.asarray(action, dtype=np.int64).reshape(1, -1))
            intervened, failed = bool(executed.intervened[0]), bool(executed.failed[0])
            if intervened:
                chosen = executed.actions[0]
                action = (
                    int(chosen[0]) if self._discrete else chosen.astype(np.asarray(action).dtype)
                )
        obs, reward, terminated, truncated, info = self.env.step(action)
        terminated, truncated = bool(terminated), bool(truncated)
        one = layer.after_step_one(
            float(reward),
            terminated,
            truncated,
            self.labelling(obs, action, info),
            intervened,
            failed,
        )
        cost = one.cost
        self.episode_cost += cost
        info = dict(info)
        info["cost"] = cost
        info["ltl"] = one.verdict
        if layer.shield is not None:
            info["shield_intervened"] = intervened
            info["shield_failed"] = failed
        if one.final_verdict is not None:
            info["ltl_final"] = one.final_verdict
            info["episode_cost"] = self.episode_cost
        if layer.product is not None:
            obs = self._observe(obs)
        return obs, one.reward, terminated, truncated, info


def _sub_action_counts(space: spaces.Space[Any]) -> list[int]:
    """``[n]`` for ``Discrete(n)``, ``nvec`` for ``MultiDiscrete``; other spaces cannot be shielded."""
    if isinstance(space, spaces.Discrete):
        return [int(space.n)]
    if isinstance(space, spaces.MultiDiscrete):
        return [int(v) for v in np.asarray(space.nvec).reshape(-1)]
    raise ConfigError(
        f"mode 'shield' needs Discrete or MultiDiscrete actions; this environment has {space}"
    )


def _find_predictor(
    env: gymnasium.Env[Any, Any],
) -> Callable[[np.ndarray], Mapping[str, Any]] | None:
    """The environment's own ``predict_labels`` (looked up through the wrapper chain)."""
    for candidate in (env, env.unwrapped):
        method = getattr(candidate, "predict_labels", None)
        if callable(method):
            return method  # type: ignore[no-any-return]
    return None


def _batched_predictor(
    predictor: Callable[[np.ndarray], Mapping[str, Any]], discrete: bool
) -> Callable[[np.ndarray], dict[str, np.ndarray]]:
    """Adapt a single-env predictor (``(K,)``/``(K, m)`` → ``(K,)``) to the shield's ``(1, K, m)``."""

    def batched(candidates: np.ndarray) -> dict[str, np.ndarray]:
        cand = candidates[0]
        out = predictor(cand[:, 0] if discrete else cand)
        return {k: np.asarray(v).reshape(1, -1) for k, v in out.items()}

    return batched
