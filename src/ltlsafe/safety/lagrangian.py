"""Lagrangian mode: a learned penalty λ ≥ 0 (PPO-Lagrangian; SAC-Lag and TD3-Lag).

The constrained problem ``max J_r  s.t.  J_c ≤ d`` (``J_c`` the mean episode cost, ``d`` the
cost limit) is solved by alternating a policy step on ``r − λ·c`` with a dual step on λ. The
dual step is plain projected gradient ascent,

    λ ← max(0, λ + lr · (J_c − d)),

taken from the mean cost of the episodes finished in the last rollout, *before* the policy
update that uses it (docs/design.md, "The Lagrangian": an unclamped λ goes negative and rewards
violations; Adam on a scalar makes constant-size steps whatever the constraint gap).

The policy side shapes the reward as ``r − λ·c``. With SB3's PPO this is the simplest correct
discrete-action PPO-Lagrangian: the advantage of ``r − λ·c`` equals ``A_r − λ·A_c`` when one
critic learns the shaped return. OmniSafe's ``(A_r − λA_c)/(1 + λ)`` only rescales the
objective by ``1/(1 + λ)`` (a step-size change) and would need a custom PPO with two critics.

The off-policy learners (SAC, TD3) take the same dual step, on the episodes finished since
the last one, but do not learn from ``r − λ·c``: a replay buffer would keep old λs in its
rewards. Their actor weighs a cost critic by λ instead (:mod:`ltlsafe.rollout.cost_critic`).
"""

from __future__ import annotations

import numpy as np

from ltlsafe.errors import ConfigError

#: The usual constrained-RL defaults (as in OmniSafe): initial λ, its learning rate; and a hard constraint.
DEFAULT_INITIAL = 0.001
DEFAULT_LR = 0.035
DEFAULT_COST_LIMIT = 0.0


class LagrangeMultiplier:
    """The multiplier λ, its dual update and the reward shaping it implies.

    Args:
        initial: Starting λ (≥ 0).
        lr: Dual learning rate (≥ 0).
        cost_limit: The budget ``d`` on the mean episode cost (≥ 0; 0 = a hard constraint).
    """

    def __init__(
        self,
        initial: float = DEFAULT_INITIAL,
        lr: float = DEFAULT_LR,
        cost_limit: float = DEFAULT_COST_LIMIT,
    ) -> None:
        for name, value in (
            ("lagrangian_init", initial),
            ("lagrangian_lr", lr),
            ("cost_limit", cost_limit),
        ):
            if not np.isfinite(value) or value < 0:
                raise ConfigError(f"{name}: must be a finite number >= 0, got {value!r}")
        self.value = float(initial)
        self.lr = float(lr)
        self.cost_limit = float(cost_limit)

    def update(self, mean_episode_cost: float) -> float:
        """One projected gradient-ascent step on λ; returns the new λ.

        Args:
            mean_episode_cost: ``J_c``, the mean cost per episode of the last rollout.
        """
        self.value = max(0.0, self.value + self.lr * (float(mean_episode_cost) - self.cost_limit))
        return self.value

    def shape(self, reward: np.ndarray, cost: np.ndarray) -> np.ndarray:
        """Return ``reward − λ × cost`` (float64)."""
        return np.asarray(reward, dtype=np.float64) - self.value * np.asarray(
            cost, dtype=np.float64
        )
