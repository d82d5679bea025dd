"""Potential-based reward shaping with the learner's own discount.

For an environment that reports a potential Φ of its state (a ``potential()`` method on the
batched core, e.g. Serving Robots' "how far the open requests are from their robots"), the
learner is trained on ``r + w·(γ·Φ(s′) − Φ(s))`` where γ is PPO's discount. By Ng, Harada &
Russell (1999) this leaves the optimal policy unchanged: along any episode the discounted
shaping terms telescope to ``w·(γ^T·Φ(s_T) − Φ(s₀))``, a constant for a complete episode
(terminal states have Φ = 0) that no policy can change. Only the learner sees the term;
environments and reports keep the task's reward.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ltlsafe.errors import ConfigError


class PotentialShaping:
    """The shaping term ``w·(γ·Φ(s′) − Φ(s))`` for ``N`` copies of a batched core.

    Args:
        core: A batched core with ``potential() -> (N,)``.
        weight: ``w`` (≥ 0).
        gamma: The learner's discount γ.

    Raises:
        ConfigError: A positive weight on a core without ``potential()``.
    """

    def __init__(self, core: Any, weight: float, gamma: float) -> None:
        if not callable(getattr(core, "potential", None)):
            raise ConfigError(
                f"shaping: weight {weight} needs an environment with a potential() method "
                "(its core has none); set shaping=0"
            )
        if not np.isfinite(weight) or weight < 0:
            raise ConfigError(f"shaping: must be a finite number >= 0, got {weight!r}")
        self.core = core
        self.weight = float(weight)
        self.gamma = float(gamma)
        self.phi = np.asarray(core.potential(), dtype=np.float64)

    def term(self) -> np.ndarray:
        """The term of the step just taken: call after ``core.step``, before any reset."""
        after = np.asarray(self.core.potential(), dtype=np.float64)
        out: np.ndarray = self.weight * (self.gamma * after - self.phi)
        self.phi = after
        return out

    def restart(self) -> None:
        """Read Φ again after the core reset copies (their new episodes' first states)."""
        self.phi = np.asarray(self.core.potential(), dtype=np.float64)
