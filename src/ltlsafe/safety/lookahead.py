"""The lookahead shield: allowed actions by a k-step depth-first search on simulated copies.

The one-step shield (:mod:`ltlsafe.safety.shield`) allows every action whose own step counts
no violation, so it can walk into a dead end: a state from which every continuation
violates a step later. Where no exact model exists but the environment is deterministic and
can be copied (``shield_simulate``), the lookahead shield (``shield_kind: lookahead``) looks
``k`` steps ahead (``shield_horizon``, the action's own step included): an action is allowed
when it and *some* continuation of ``k − 1`` further steps, over every action of the space,
count no violation — the monitor stepped on each simulated step's labels, as the cost
counts them. ``k = 1`` is the one-step shield. A continuation that ends the episode
(terminated or truncated) without a violation is safe.

Where no action has a safe ``k``-step continuation, the shield allows the *least bad*
actions — those whose best continuation violates latest (the most safe steps before the
first violation) — and records a shield failure, as the other kinds do.

The search (:class:`LookaheadSearch`) is depth-first and stops at a node as soon as one
continuation is safe to the horizon, so on an environment where a safe move nearly always
exists it simulates about ``k`` steps per root action. With a *state key* (an environment
state that determines every continuation's labels, e.g. MiniGrid's ``hash()``) it also
memoises, across decisions and copies: per ``(key, monitor state)`` the safe steps found and
the horizon they were found for, and per ``(key, action)`` the step's outcome, so a state
seen before costs no simulation at all. Results that a time-limit truncation decided are not
memoised: the same state earlier in an episode would not be cut (truncation only makes a
continuation safer, so a memoised result is never less cautious than a fresh one).

The search object lives where the copies are (the generic core installs it in each copy,
:meth:`~ltlsafe.envs.generic.core.GymCore.set_lookahead`): it only needs a *simulator*
(``root()``, ``step(state, candidate)``, ``key(state)``), and :class:`LookaheadShield` is the
allowed-set source the :class:`~ltlsafe.safety.shield.Shield` asks, lazily: a copy's
proposal safe to the horizon costs only its own search; the other actions are searched when
the proposal is not, or when a masking learner asks for the whole safe set.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Mapping, Sequence
from typing import Any, Protocol

import numpy as np

from ltlsafe.errors import LabelError
from ltlsafe.safety.constraint import CostMonitor, MonitorLike

#: ``shield_horizon`` when the config leaves it empty.
DEFAULT_HORIZON = 3
#: The most joint actions a search branches over (each node may simulate every one).
MAX_BRANCHING = 512
#: Memo entries kept per table before it is cleared (a bound on memory, not on speed).
MAX_MEMO = 500_000


class Simulator(Protocol):
    """What the search needs from one environment copy (deterministic, copyable)."""

    def root(self) -> Any:
        """The copy's current state (the search never steps it, only copies of it)."""

    def step(self, state: Any, candidate: np.ndarray) -> tuple[Any, Mapping[str, Any], bool, bool]:
        """``(next state, labels, terminated, truncated)`` of ``candidate`` from ``state``
        (``state`` unchanged)."""

    def key(self, state: Any) -> Hashable | None:
        """A hashable key that determines every continuation's labels, or ``None``."""


class _Lazy:
    """A search node's state, simulated only when the memo cannot answer for it."""

    __slots__ = ("make", "state")

    def __init__(self, make: Callable[[], Any] | None = None, state: Any = None) -> None:
        self.make = make
        self.state = state

    def get(self) -> Any:
        if self.state is None:
            assert self.make is not None
            self.state = self.make()
        return self.state


class LookaheadSearch:
    """The depth-first search for safe continuations of one environment (picklable).

    Args:
        monitor: The compiled spec (the layer's monitor: the same state encoding).
        horizon: ``k``, the steps checked for an action, its own included.
        candidates: ``(A, m)`` every joint action, the branching of each node.
    """

    def __init__(self, monitor: MonitorLike, horizon: int, candidates: np.ndarray) -> None:
        self.monitor = monitor
        self.horizon = int(horizon)
        self.candidates = np.asarray(candidates, dtype=np.int64)
        self.atoms = tuple(monitor.atoms)
        #: ``(key, q) -> (r, v)``: with ``r`` steps to go, ``v`` safe steps were possible.
        self.nodes: dict[tuple[Hashable, tuple[int, ...]], tuple[int, int]] = {}
        #: ``(key, action) -> (next key, the spec's labels, terminated)`` of a deterministic step.
        self.edges: dict[tuple[Hashable, int], tuple[Hashable, tuple[Any, ...], bool]] = {}
        #: Steps simulated and decisions searched (the benchmark's counters).
        self.simulated = 0
        self.searches = 0

    def values(self, sim: Simulator, q: tuple[int, ...], ids: Sequence[int]) -> list[int]:
        """Per root action ``ids[j]``: the safe steps its best continuation reaches, ``≤ k``.

        ``k`` means safe to the horizon; ``0`` means the action's own step violates.
        """
        self.searches += 1
        if len(self.nodes) > MAX_MEMO or len(self.edges) > MAX_MEMO:
            self.nodes.clear()
            self.edges.clear()
        root = _Lazy(state=sim.root())
        key = sim.key(root.state)
        return [self._edge(sim, root, key, tuple(q), int(a), self.horizon)[0] for a in ids]

    def _step_monitor(
        self, q: tuple[int, ...], atoms: tuple[Any, ...]
    ) -> tuple[tuple[int, ...], int]:
        labels = dict(zip(self.atoms, atoms))
        step_one = getattr(self.monitor, "step_one", None)
        if callable(step_one):
            q2, _, violations = step_one(q, labels)
            return tuple(q2), int(violations)
        state, _, counted = self.monitor.step(
            np.asarray([q], dtype=np.int32), {k: np.asarray([v]) for k, v in labels.items()}
        )
        return tuple(int(x) for x in state[0]), int(np.asarray(counted)[0])

    def _outcome(
        self, sim: Simulator, node: _Lazy, key: Hashable | None, a: int
    ) -> tuple[_Lazy, Hashable | None, tuple[Any, ...], bool, bool]:
        """``(child, its key, the spec's labels, terminated, truncated)`` of action ``a``."""
        candidate = self.candidates[a]
        cached = self.edges.get((key, a)) if key is not None else None
        if cached is not None:
            child_key, atoms, terminated = cached

            def make() -> Any:
                self.simulated += 1
                return sim.step(node.get(), candidate)[0]

            return _Lazy(make), child_key, atoms, terminated, False
        self.simulated += 1
        state, labels, terminated, truncated = sim.step(node.get(), candidate)
        missing = [name for name in self.atoms if name not in labels]
        if missing:
            raise LabelError(
                f"shield_kind 'lookahead': a simulated step has no label {missing[0]!r} "
                f"(labels: {', '.join(map(str, labels))})"
            )
        atoms = tuple(labels[name] for name in self.atoms)
        child_key = None if key is None or terminated or truncated else sim.key(state)
        if key is not None and not truncated:  # a cut depends on the step count, not the state
            self.edges[(key, a)] = (child_key, atoms, bool(terminated))
        return _Lazy(state=state), child_key, atoms, bool(terminated), bool(truncated)

    def _edge(
        self, sim: Simulator, node: _Lazy, key: Hashable | None, q: tuple[int, ...], a: int, r: int
    ) -> tuple[int, bool]:
        """``(safe steps of r, clean)`` of action ``a`` then the best continuation.

        ``clean``: no truncation decided it, so it holds at any step of an episode and may
        be memoised.
        """
        return self._resolve(sim, self._outcome(sim, node, key, a), q, r)

    def _resolve(
        self, sim: Simulator, outcome: tuple[Any, ...], q: tuple[int, ...], r: int
    ) -> tuple[int, bool]:
        child, child_key, atoms, terminated, truncated = outcome
        q2, violations = self._step_monitor(q, atoms)
        if violations > 0:
            return 0, not truncated
        if terminated or truncated or r == 1:
            return r, not truncated
        value, clean = self._node(sim, child, child_key, q2, r - 1)
        return 1 + value, clean

    def _node(
        self, sim: Simulator, node: _Lazy, key: Hashable | None, q: tuple[int, ...], r: int
    ) -> tuple[int, bool]:
        """``(safe steps of r, clean)`` of the best continuation from a node."""
        if key is not None:
            hit = self.nodes.get((key, q))
            if hit is not None:
                r0, v0 = hit
                if v0 < r0:  # the forced violation comes at step v0 + 1 whatever r is
                    return min(v0, r), True
                if r <= r0:
                    return r, True
        best, best_clean, all_clean = -1, True, True
        seen: set[tuple[Any, ...]] = set()
        for a in range(len(self.candidates)):
            outcome = self._outcome(sim, node, key, a)
            if key is not None:
                same = outcome[1:]  # (child key, labels, terminated, truncated)
                if same in seen:
                    continue  # the same child as an earlier sibling (a no-op action, say)
                seen.add(same)
            value, clean = self._resolve(sim, outcome, q, r)
            all_clean &= clean
            if value > best:
                best, best_clean = value, clean
            if best == r:
                break
        # Safe to the horizon: the witness decides it. Short of it: every sibling did.
        clean = best_clean if best == r else all_clean
        if clean and key is not None:
            self.nodes[(key, q)] = (r, best)
        return best, clean


class LookaheadShield:
    """The allowed-set source of a :class:`~ltlsafe.safety.shield.Shield` from a search.

    Args:
        monitor: The layer's cost monitor (its state is read, never changed).
        nvec: Sub-action counts of the action space.
        horizon: ``k`` (the search's horizon).
        values: ``values(copy, q, action ids) -> (len(ids),)`` safe steps per root action
            (the core's :meth:`~ltlsafe.envs.generic.core.GymCore.lookahead_values`).
    """

    def __init__(
        self,
        monitor: CostMonitor,
        nvec: Sequence[int] | np.ndarray,
        horizon: int,
        values: Callable[[int, tuple[int, ...], np.ndarray], np.ndarray],
    ) -> None:
        self.monitor = monitor
        self.nvec = np.asarray(nvec, dtype=np.int64).reshape(-1)
        self.horizon = int(horizon)
        self.values = values
        # Mixed-radix code of a joint action = its row in the lexicographic joint-action table.
        self.mult = np.cumprod(np.r_[1, self.nvec[::-1][:-1]])[::-1].astype(np.int64)
        self.n_actions = int(np.prod(self.nvec))
        #: ``(N, A)`` this step's safe steps per copy and action (-1: not searched yet).
        self.known = np.full((monitor.num_envs, self.n_actions), -1, dtype=np.int64)

    def _search(self, i: int, ids: np.ndarray) -> None:
        todo = np.unique(ids[self.known[i, ids] < 0])
        if todo.size:
            q = tuple(int(x) for x in self.monitor.state[i])
            self.known[i, todo] = np.asarray(self.values(i, q, todo), dtype=np.int64)

    def allowed(self, i: int) -> np.ndarray:
        """``(A,)`` bool: copy ``i``'s actions safe to the horizon, else the least bad ones."""
        self._search(i, np.arange(self.n_actions))
        row = self.known[i]
        return row == (self.horizon if (row == self.horizon).any() else row.max())

    def unsafe(self, candidates: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """``(N, K)`` 1 where candidate ``(N, K, m)`` is not allowed, else 0.

        Only the copies in ``rows`` are searched (the others count as unsafe, which the
        shield ignores); a copy's whole action set is searched only when a candidate asked
        for falls short of the horizon.
        """
        ids = np.asarray(candidates, dtype=np.int64) @ self.mult  # (N, K)
        out = np.ones(ids.shape, dtype=np.int64)
        for i in range(ids.shape[0]) if rows is None else np.asarray(rows).tolist():
            self._search(i, ids[i])
            if (self.known[i, ids[i]] == self.horizon).all():
                out[i] = 0
            else:
                out[i] = ~self.allowed(i)[ids[i]]  # the least bad, when nothing is safe
        return out

    def status(self) -> tuple[np.ndarray, None]:
        """``(failed (N,), None)``: the copies whose every action falls short of the horizon."""
        searched = (self.known >= 0).all(axis=1)
        return searched & (self.known.max(axis=1) < self.horizon), None

    def observe(self, cost: np.ndarray, verdict: np.ndarray) -> None:
        """The environment and the monitor moved on: this step's searches are stale."""
        self.known[:] = -1

    def reset_where(self, mask: np.ndarray) -> None:
        """New episodes in the masked copies."""
        self.known[np.asarray(mask, dtype=bool)] = -1
