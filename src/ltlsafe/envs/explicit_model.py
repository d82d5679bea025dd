"""An explicit finite MDP: the small interface any environment's exact model can be given in.

An :class:`ExplicitModel` lists, for each of ``S`` states and ``A`` actions, the ``K``
outcomes of taking the action there (zero-probability entries are padding): the successor,
its probability, the reward of the transition, whether the episode terminates on it, its
labels and any extra per-step quantities; besides, the initial distribution and the
observation the policy sees in each state (exactly what the environment's core feeds it).
The Gymnasium toy-text tables (``env.unwrapped.P``), transition-matrix environments and a
config's own ``model: module:function`` hook all produce one
(:mod:`ltlsafe.envs.generic.models`); a profile may name such a function as its ``model``
too.

:class:`ExplicitTransitionModel` presents one as the enumerable model that induced chains
(``verify --induced``) and the product with a spec's monitor (``ltlsafe optimal``) explore.
Its state is ``(s, t, end)``: the model state, the step count (0 when there is no step limit)
and how the episode ended there (0 running, 1 terminated, 2 cut by the step limit). With a
step limit the counter is part of the chain, so a chain's ``F "hole"`` is the probability
within the step limit, as the sampled episodes see it; ``untimed()`` drops it, for the
infinite-horizon objective of the optimal policies.

Labels go on the state a transition *enters* in an induced chain; that is exact when every
transition into a state carries the same Boolean labels (a labelling that reads only the
next observation). :attr:`ExplicitTransitionModel.labels_follow_state` says whether that
holds; the monitor product steps on each transition's own labels and needs no such condition.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from ltlsafe.errors import ConfigError

#: How an episode ended in a state of :class:`ExplicitTransitionModel`.
RUNNING, TERMINATED, CUT = 0, 1, 2
#: Tolerance on the sum of one (state, action) row's probabilities.
SUM_TOLERANCE = 1e-6


@dataclass(frozen=True)
class ExplicitModel:
    """A finite MDP over states ``0..S-1`` and actions ``0..A-1``, ``K`` outcomes per pair.

    Attributes:
        next_states: ``(S, A, K)`` ints, the successor of each outcome.
        probs: ``(S, A, K)`` probabilities; each ``(s, a)`` row sums to 1 (0 = padding).
        rewards: ``(S, A, K)`` the environment reward of each transition.
        terminated: ``(S, A, K)`` bool, the episode terminates on the transition.
        initial: ``(S,)`` the initial distribution.
        observations: ``(S, d)`` float32, what the policy sees in each state.
        labels: label name → ``(S, A, K)`` bool (an atom) or float (a signal) per transition.
        extras: name → ``(S, A, K)`` float per-step quantity (reward structures by name).
        step_limit: the episode step limit (``TimeLimit``), or ``None`` for none.
        source: what the model was made from, for messages (``FrozenLake-v1 P``).

    Raises:
        ConfigError: at construction, a probability that is NaN, negative or a row not
            summing to 1, a successor outside ``0..S-1``, a NaN reward, mismatched shapes or
            a bad initial distribution; the message names the state and the action.
    """

    next_states: np.ndarray
    probs: np.ndarray
    rewards: np.ndarray
    terminated: np.ndarray
    initial: np.ndarray
    observations: np.ndarray
    labels: Mapping[str, np.ndarray] = field(default_factory=dict)
    extras: Mapping[str, np.ndarray] = field(default_factory=dict)
    step_limit: int | None = None
    source: str = "model"

    def __post_init__(self) -> None:
        check_model(self)

    @property
    def n_states(self) -> int:
        """Number of states ``S``."""
        return int(self.probs.shape[0])

    @property
    def n_actions(self) -> int:
        """Number of actions ``A``."""
        return int(self.probs.shape[1])

    def with_step_limit(self, step_limit: int | None) -> ExplicitModel:
        """The same model with another step limit."""
        return dataclasses.replace(self, step_limit=step_limit)


def _first_bad(mask: np.ndarray) -> tuple[int, int]:
    s, a = np.argwhere(mask)[0][:2]
    return int(s), int(a)


def check_model(model: ExplicitModel) -> None:
    """Raise a one-line :class:`ConfigError` naming the first bad (state, action)."""
    where = f"model ({model.source})"
    probs = np.asarray(model.probs)
    if probs.ndim != 3 or probs.shape[0] == 0 or probs.shape[1] == 0 or probs.shape[2] == 0:
        raise ConfigError(
            f"{where}: probs must have shape (states, actions, outcomes), got {probs.shape}"
        )
    shape = probs.shape
    for name, array in (
        ("next_states", model.next_states),
        ("rewards", model.rewards),
        ("terminated", model.terminated),
        *((f"labels[{k!r}]", v) for k, v in model.labels.items()),
        *((f"extras[{k!r}]", v) for k, v in model.extras.items()),
    ):
        if np.shape(array) != shape:
            raise ConfigError(f"{where}: {name} has shape {np.shape(array)}, probs has {shape}")
    n = shape[0]
    if np.isnan(probs).any():
        s, a = _first_bad(np.isnan(probs))
        raise ConfigError(f"{where}: state {s}, action {a}: a probability is NaN")
    if (probs < 0).any():
        s, a = _first_bad(probs < 0)
        raise ConfigError(f"{where}: state {s}, action {a}: a probability is negative")
    sums = probs.sum(axis=2)
    off = np.abs(sums - 1.0) > SUM_TOLERANCE
    if off.any():
        s, a = _first_bad(off)
        raise ConfigError(
            f"{where}: state {s}, action {a}: probabilities sum to {sums[s, a]:.9g}, not 1"
        )
    nxt = np.asarray(model.next_states)
    if nxt.dtype.kind not in "iu":
        raise ConfigError(f"{where}: next_states must be integers, got dtype {nxt.dtype}")
    outside = ((nxt < 0) | (nxt >= n)) & (probs > 0)
    if outside.any():
        s, a = _first_bad(outside)
        bad = int(nxt[s, a][outside[s, a]][0])
        raise ConfigError(
            f"{where}: state {s}, action {a}: successor {bad} is outside the states 0..{n - 1}"
        )
    for name, values in (("reward", model.rewards), *model.extras.items()):
        nan = np.isnan(np.asarray(values, dtype=np.float64)) & (probs > 0)
        if nan.any():
            s, a = _first_bad(nan)
            raise ConfigError(f"{where}: state {s}, action {a}: {name} is NaN")
    init = np.asarray(model.initial, dtype=np.float64)
    if init.shape != (n,) or np.isnan(init).any() or (init < 0).any():
        raise ConfigError(f"{where}: initial must be {n} non-negative probabilities")
    if abs(init.sum() - 1.0) > SUM_TOLERANCE:
        raise ConfigError(f"{where}: initial probabilities sum to {init.sum():.9g}, not 1")
    obs = np.asarray(model.observations)
    if obs.ndim != 2 or obs.shape[0] != n:
        raise ConfigError(f"{where}: observations must have shape ({n}, d), got {obs.shape}")
    if model.step_limit is not None and int(model.step_limit) < 1:
        raise ConfigError(f"{where}: step_limit must be >= 1 or None, got {model.step_limit}")


def padded(
    rows: list[list[list[tuple[float, int, float, bool]]]],
    source: str,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``rows[s][a] = [(p, s', r, terminated), ...]`` as padded ``(S, A, K)`` arrays.

    Padding entries have probability 0 and the state itself as successor.

    Raises:
        ConfigError: an outcome that is not ``(number, int, number, bool)`` (named).
    """
    n, a_n = len(rows), len(rows[0]) if rows else 0
    k = max((len(outs) for row in rows for outs in row), default=1) or 1
    nxt = np.tile(np.arange(n, dtype=np.int64)[:, None, None], (1, a_n, k))
    prob = np.zeros((n, a_n, k))
    rew = np.zeros((n, a_n, k))
    term = np.zeros((n, a_n, k), dtype=bool)
    for s, row in enumerate(rows):
        for a, outs in enumerate(row):
            for j, out in enumerate(outs):
                try:
                    p, s2, r, t = out[:4]
                    prob[s, a, j], rew[s, a, j], term[s, a, j] = float(p), float(r), bool(t)
                    if isinstance(s2, bool) or int(s2) != s2:
                        raise TypeError(s2)
                    nxt[s, a, j] = int(s2)
                except (TypeError, ValueError, IndexError):
                    raise ConfigError(
                        f"model ({source}): state {s}, action {a}: outcome {out!r} is not "
                        "(probability, next state, reward, terminated)"
                    ) from None
    return nxt, prob, rew, term


class Outcomes(NamedTuple):
    """Every outcome of a batch of (state, action) rows (the ``successors_batch`` form)."""

    probs: np.ndarray  # (B, K)
    next_states: np.ndarray  # (B, K, 3) int64
    rewards: np.ndarray  # (B, K)
    labels: dict[str, np.ndarray]  # name -> (B, K)
    extras: dict[str, np.ndarray]  # name -> (B, K)


class ExplicitTransitionModel:
    """An :class:`ExplicitModel` as an enumerable transition model (see the module docstring).

    Args:
        model: the explicit model.
        timed: carry the step counter (when the model has a step limit); ``False`` = the
            time-unbounded chain.
    """

    def __init__(self, model: ExplicitModel, *, timed: bool = True) -> None:
        self.model = model
        self.horizon = int(model.step_limit) if timed and model.step_limit else None
        self.actions: list[tuple[int, ...]] = [(a,) for a in range(model.n_actions)]
        self._span = (self.horizon or 0) + 1
        #: Size of the index space of :meth:`encode`.
        self.n_index = model.n_states * self._span * 3
        self._probs = np.asarray(model.probs, dtype=np.float64)
        self._next = np.asarray(model.next_states, dtype=np.int64)
        self._obs = np.asarray(model.observations, dtype=np.float32)
        self.labels_follow_state = _labels_follow_state(model)

    def untimed(self) -> ExplicitTransitionModel:
        """The same model without the step counter."""
        return ExplicitTransitionModel(self.model, timed=False)

    def initial_batch(self) -> tuple[np.ndarray, np.ndarray]:
        """``(probs (M,), states (M, 3))``: the initial distribution."""
        init = np.asarray(self.model.initial, dtype=np.float64)
        start = np.flatnonzero(init > 0)
        states = np.zeros((len(start), 3), dtype=np.int64)
        states[:, 0] = start
        return init[start], states

    def is_terminal_batch(self, states: np.ndarray) -> np.ndarray:
        """``(B,)`` bool: the episode has ended (terminated or cut)."""
        return np.asarray(np.asarray(states)[:, 2] != RUNNING)

    def successors_batch(self, states: np.ndarray, actions: np.ndarray) -> Outcomes:
        """All outcomes of each (state, action) row; an ended state loops on itself."""
        states = np.asarray(states, dtype=np.int64)
        acts = np.asarray(actions, dtype=np.int64).reshape(len(states), -1)[:, 0]
        s, t, ended = states[:, 0], states[:, 1], states[:, 2] != RUNNING
        m = self.model
        probs = self._probs[s, acts].copy()
        nxt_s = self._next[s, acts]
        term = np.asarray(m.terminated)[s, acts]
        t1 = np.broadcast_to((t + 1)[:, None] if self.horizon else t[:, None], nxt_s.shape)
        end = np.where(term, TERMINATED, RUNNING)
        if self.horizon:
            end = np.where(~term & (t1 >= self.horizon), CUT, end)
        nxt = np.stack([nxt_s, t1, end], axis=-1)
        rewards = np.asarray(m.rewards, dtype=np.float64)[s, acts]
        labels = {k: np.asarray(v)[s, acts] for k, v in m.labels.items()}
        labels["cut"] = end == CUT
        extras = {k: np.asarray(v, dtype=np.float64)[s, acts] for k, v in m.extras.items()}
        if ended.any():  # absorbing: one self-loop, nothing earned, no label
            probs[ended] = 0.0
            probs[ended, 0] = 1.0
            nxt[ended] = states[ended][:, None, :]
            rewards[ended] = 0.0
            for values in (*labels.values(), *extras.values()):
                values[ended] = 0
        return Outcomes(probs, nxt, rewards, labels, extras)

    def observation_batch(self, states: np.ndarray) -> np.ndarray:
        """``(B, d)`` float32 observations the policy sees."""
        obs: np.ndarray = self._obs[np.asarray(states, dtype=np.int64)[:, 0]]
        return obs

    def encode_core_states(self, raw: np.ndarray) -> np.ndarray:
        """Indices of running states given as ``(B, 2)`` ``(state, steps taken)`` (a core's
        ``model_states``); the step count is dropped when the model carries none."""
        raw = np.asarray(raw, dtype=np.int64).reshape(-1, 2)
        t = raw[:, 1] if self.horizon else np.zeros(len(raw), dtype=np.int64)
        states = np.stack([raw[:, 0], t, np.full(len(raw), RUNNING)], axis=1)
        return self.encode(states)

    def encode(self, states: np.ndarray) -> np.ndarray:
        """``(B, 3)`` → ``(B,)`` int64 indices (injective)."""
        st = np.asarray(states, dtype=np.int64)
        key: np.ndarray = (st[..., 0] * self._span + st[..., 1]) * 3 + st[..., 2]
        return key


def _labels_follow_state(model: ExplicitModel) -> bool:
    """Whether every positive-probability transition into a state has the same Boolean labels."""
    live = np.asarray(model.probs) > 0
    dst = np.asarray(model.next_states)[live]
    for values in model.labels.values():
        arr = np.asarray(values)
        if arr.dtype.kind != "b":
            continue
        flags = arr[live]
        hit = np.zeros(model.n_states, dtype=bool)
        miss = np.zeros(model.n_states, dtype=bool)
        hit[dst[flags]] = True
        miss[dst[~flags]] = True
        if (hit & miss).any():
            return False
    return True


def as_transition_model(made: Any, *, timed: bool = True) -> Any:
    """``made`` as an enumerable model: an :class:`ExplicitModel` is wrapped, else unchanged."""
    if isinstance(made, ExplicitModel):
        return ExplicitTransitionModel(made, timed=timed)
    return made
