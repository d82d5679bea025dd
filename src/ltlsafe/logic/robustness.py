"""Running robustness of a batch: the per-step margin folded into its running min and max.

:class:`RobustnessTracker` is pure like the monitor: its state is a float64 ``(n, 2)`` array
``[min, max]`` that the caller keeps. For ``G (min_dist >= 0.5)`` the running min is the
episode's STL robustness; for ``F (…)`` the running max.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

import numpy as np

__all__ = ["Robustness", "RobustnessTracker"]


class _Margins(Protocol):
    def margin(self, labels: Mapping[str, object]) -> np.ndarray: ...


@dataclass(frozen=True)
class Robustness:
    """Running robustness of a batch: per-step margin and its running min and max."""

    current: np.ndarray
    running_min: np.ndarray
    running_max: np.ndarray


class RobustnessTracker:
    """Running min/max of :meth:`Monitor.margin`: the robustness of an enclosing ``G``/``F``.

    Args:
        monitor: the compiled formula (:class:`ltlsafe.logic.Monitor`).
    """

    def __init__(self, monitor: _Margins):
        self.monitor = monitor

    def reset(self, n: int) -> np.ndarray:
        """Initial state ``[+inf, -inf]`` per environment."""
        state = np.empty((int(n), 2), dtype=np.float64)
        state[:, 0] = np.inf
        state[:, 1] = -np.inf
        return state

    def step(
        self, state: np.ndarray, labels: Mapping[str, object]
    ) -> tuple[np.ndarray, Robustness]:
        """Fold this step's margin in; returns the new state and the three arrays."""
        m = self.monitor.margin(labels)
        m = np.broadcast_to(m, (state.shape[0],))
        new = np.empty_like(state)
        new[:, 0] = np.fmin(state[:, 0], m)
        new[:, 1] = np.fmax(state[:, 1], m)
        return new, Robustness(m.copy(), new[:, 0].copy(), new[:, 1].copy())
