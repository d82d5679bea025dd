"""The interface of an environment's exact transition model, as exploration uses it.

Any object with the members of :class:`TransitionModel` can be explored: the induced chain
of a policy (:mod:`ltlsafe.verify.build.induced`) and the product with a monitor
(:mod:`ltlsafe.mdp.product`) read it. :class:`ltlsafe.envs.nuclear.model.NuclearPlantModel`
is the reference implementation.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["SuccessorBatch", "TransitionModel", "joint_action_index", "mixed_radix"]


def mixed_radix(radix: np.ndarray) -> np.ndarray:
    """The place values of a mixed-radix number with digits ``< radix`` (last digit
    fastest): ``digits @ mixed_radix(radix)`` packs a row of digits into one int64."""
    radix = np.asarray(radix, dtype=np.int64)
    mult = np.ones(len(radix), dtype=np.int64)
    for i in range(len(radix) - 2, -1, -1):
        mult[i] = mult[i + 1] * radix[i + 1]
    return mult


def joint_action_index(actions: Sequence[tuple[int, ...]]) -> tuple[np.ndarray, np.ndarray]:
    """``(place values, lookup)`` mapping per-robot actions to the joint index in ``actions``.

    ``lookup[a @ place values]`` is the position of joint action ``a`` in ``actions``.
    """
    arr = np.asarray(actions, dtype=np.int64)
    radix = arr.max(axis=0) + 1
    mult = mixed_radix(radix)
    lookup = np.full(int(np.prod(radix)), -1, dtype=np.int64)
    lookup[arr @ mult] = np.arange(len(arr))
    return mult, lookup


class SuccessorBatch(Protocol):
    """What ``successors_batch`` returns (``ltlsafe.envs.nuclear.model.Successors``)."""

    probs: np.ndarray  # (B, K) outcome probabilities, rows sum to 1 (zeros are padding)
    next_states: np.ndarray  # (B, K, D) ints
    labels: dict[str, np.ndarray]  # name -> (B, K) bool (or numeric)
    extras: dict[str, np.ndarray]  # name -> (B, K) float


@runtime_checkable
class TransitionModel(Protocol):
    """An enumerable environment model (``NuclearPlantModel`` has these members).

    States are integer vectors of length ``D``; ``encode`` maps them to int64 indices
    (injective); ``actions`` lists the joint actions in the order a stochastic policy's
    probability columns follow.
    """

    @property
    def actions(self) -> Sequence[tuple[int, ...]]:
        """The joint actions, in the order of a stochastic policy's probability columns."""
        ...

    def initial_batch(self) -> tuple[np.ndarray, np.ndarray]:
        """``(probs (M,), states (M, D))``: the initial distribution."""
        ...

    def is_terminal_batch(self, states: np.ndarray) -> np.ndarray:
        """``(B,)`` bool: absorbing states."""
        ...

    def successors_batch(self, states: np.ndarray, actions: np.ndarray) -> Any:
        """Every outcome of each (state, joint action) row (see :class:`SuccessorBatch`)."""
        ...

    def observation_batch(self, states: np.ndarray) -> np.ndarray:
        """``(B, obs_dim)`` float32 observations the policy sees."""
        ...

    def encode(self, states: np.ndarray) -> np.ndarray:
        """``(B, D)`` → ``(B,)`` int64 indices."""
        ...
