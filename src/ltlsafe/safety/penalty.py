"""Penalty mode (the paper's method): the agent is trained on ``reward − coefficient × cost``.

The cost is the monitor's newly counted violations (:class:`~ltlsafe.safety.constraint.CostMonitor`),
so for ``G !collision`` the penalty is paid once per collision step. Each environment's
default coefficient is in its profile (``EnvProfile.penalty_coef``).
"""

from __future__ import annotations

import numpy as np

from ltlsafe.errors import ConfigError


class Penalty:
    """A fixed penalty per violation.

    Args:
        coefficient: Reward subtracted per unit of cost; must be ≥ 0.
    """

    def __init__(self, coefficient: float) -> None:
        if not np.isfinite(coefficient) or coefficient < 0:
            raise ConfigError(f"penalty_coef: must be a finite number >= 0, got {coefficient!r}")
        self.coefficient = float(coefficient)

    def shape(self, reward: np.ndarray, cost: np.ndarray) -> np.ndarray:
        """Return ``reward − coefficient × cost`` (float64, same shape)."""
        return np.asarray(reward, dtype=np.float64) - self.coefficient * np.asarray(
            cost, dtype=np.float64
        )
