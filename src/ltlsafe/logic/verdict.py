"""The monitor's three-valued verdict and the record of a trace run through it."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

__all__ = ["Run", "Verdict"]


class Verdict(IntEnum):
    """Three-valued verdict; arrays hold these integers (int8)."""

    PENDING = 0
    SATISFIED = 1
    VIOLATED = 2

    def __str__(self) -> str:
        # IntEnum prints as its number since Python 3.11; users read verdicts by name.
        return self.name


@dataclass(frozen=True)
class Run:
    """A recorded trace run through the monitor step by step (:meth:`Monitor.run`).

    Attributes:
        verdicts: ``(T,)`` int8 online verdict after each step.
        violations: ``(T,)`` int32 violations counted at each step.
        margins: ``(T,)`` float64 robustness margin at each step.
        final: the end-of-trace verdict.
    """

    verdicts: np.ndarray
    violations: np.ndarray
    margins: np.ndarray
    final: Verdict

    @property
    def first_violation(self) -> int | None:
        """The first step whose online verdict is VIOLATED, or None."""
        hits = np.flatnonzero(self.verdicts == Verdict.VIOLATED)
        return int(hits[0]) if hits.size else None
