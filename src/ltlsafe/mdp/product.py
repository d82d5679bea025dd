"""Explicit MDPs from an environment's transition model: the model alone and its product with a spec.

:func:`build_product` explores, breadth first and vectorised per frontier chunk, every
state of the product of the model (:class:`~ltlsafe.verify.build.induced.TransitionModel`) with
the spec's monitor (:class:`~ltlsafe.logic.Monitor`) reachable from the initial states under
*any* joint actions. A product state is ``(model state, monitor state, violated)``: the
monitor steps on the labels of each outcome (exactly as the constraint layer does during
training), and ``violated`` records that a violation happened on the way — the monitor
counted one, its verdict became VIOLATED, or the episode ended (a model-terminal state) in a
state whose end-of-episode verdict on the complete trace is VIOLATED. Model-terminal states
are absorbing (the episode is over; the monitor is not stepped again).

Each (state, action) row keeps the model's ``K`` outcomes (zero-probability entries are
padding), the expected environment reward of the step (the model's per-outcome
``rewards``, which :mod:`ltlsafe.verify.optimal` needs), the expected violations the
monitor counts (the constraint layer's ``cost``), and the expected per-step quantities named by the profile's ``rewards`` (an extra by name, or ``label:<name>`` for a
Boolean label counted 0/1).

The model alone is the product's projection (:meth:`ProductMDP.model_mdp`): the model's
dynamics do not depend on the monitor, so any product state with a given model state
carries that model state's rows.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from ltlsafe.errors import ConfigError
from ltlsafe.logic import Monitor, Verdict
from ltlsafe.mdp.model import TransitionModel, mixed_radix

__all__ = ["ExplicitMDP", "ProductMDP", "build_product"]

#: Product states at which exploration stops with an error (memory: ~A·K·12 bytes each).
DEFAULT_MAX_STATES = 2_000_000


@dataclass
class ExplicitMDP:
    """A finite MDP as dense arrays over ``n`` states, ``A`` actions and ``K`` outcomes.

    Attributes:
        nxt: ``(n, A, K)`` int32 successor ids (padding entries have probability 0).
        prob: ``(n, A, K)`` float64 outcome probabilities; each ``(s, a)`` row sums to 1.
        reward: ``(n, A)`` expected environment reward of one step.
        cost: ``(n, A)`` expected violations the monitor counts in one step (the constraint
            layer's ``cost``; zeros for a model without a monitor).
        quantities: name → ``(n, A)`` expected per-step quantity (the profile's rewards).
        terminal: ``(n,)`` absorbing states (every action: a self-loop, reward 0).
        initial: ``(n,)`` initial distribution.
    """

    nxt: np.ndarray
    prob: np.ndarray
    reward: np.ndarray
    cost: np.ndarray
    quantities: dict[str, np.ndarray]
    terminal: np.ndarray
    initial: np.ndarray

    @property
    def n_states(self) -> int:
        """Number of states ``n``."""
        return int(self.nxt.shape[0])

    @property
    def n_actions(self) -> int:
        """Number of actions ``A``."""
        return int(self.nxt.shape[1])

    def matrix(self) -> sp.csr_array:
        """``(n·A, n)`` sparse transition matrix; row ``s·A + a`` is ``P(· | s, a)`` (cached)."""
        cached: sp.csr_array | None = self.__dict__.get("_matrix")
        if cached is None:
            n, a, k = self.nxt.shape
            prob = self.prob.reshape(n * a, k)
            keep = prob > 0
            # Row-major order keeps each row's entries together: CSR directly, no COO sort.
            indptr = np.concatenate([[0], np.cumsum(keep.sum(axis=1))])
            cols = self.nxt.reshape(n * a, k)[keep]
            cached = sp.csr_array((prob[keep], cols, indptr), shape=(n * a, n))
            self.__dict__["_matrix"] = cached
        return cached


@dataclass
class ProductMDP:
    """The product of a model with a monitor, and facts about it.

    Attributes:
        mdp: the product as an :class:`ExplicitMDP` (states sorted by product key).
        states: ``(n, D)`` the model state of each product state.
        model_keys: ``(n,)`` ``model.encode`` of each product state's model state.
        monitor: ``(n, n_automata)`` monitor state.
        violated: ``(n,)`` a violation happened on the way to this state.
        actions: the model's joint actions (column order of the action axis).
        seconds: exploration wall time.
    """

    mdp: ExplicitMDP
    states: np.ndarray
    model_keys: np.ndarray
    monitor: np.ndarray
    violated: np.ndarray
    actions: list[tuple[int, ...]]
    seconds: float

    def model_mdp(self) -> tuple[ExplicitMDP, np.ndarray]:
        """The model alone, and ``(n,)`` the model-state id of each product state."""
        uniq, rep, ids = np.unique(self.model_keys, return_index=True, return_inverse=True)
        m = self.mdp
        nxt = ids[m.nxt[rep]].astype(np.int32)
        initial = np.bincount(ids, weights=m.initial, minlength=len(uniq))
        quantities = {k: v[rep] for k, v in m.quantities.items()}
        zero = np.zeros_like(m.reward[rep])
        model = ExplicitMDP(
            nxt, m.prob[rep], m.reward[rep], zero, quantities, m.terminal[rep], initial
        )
        return model, ids.astype(np.int64)


class ProductKeys:
    """Packs ``(model key, monitor state, violated)`` into one int64 product key (the
    product MDP's, the shield table's and the product chain's states are keyed alike)."""

    def __init__(self, monitor: Any) -> None:
        radix = np.asarray(monitor.n_states, dtype=np.int64)
        self.mult = mixed_radix(radix)
        self.span = int(np.prod(radix)) * 2

    def pack(self, model_keys: np.ndarray, q: np.ndarray, flag: np.ndarray) -> np.ndarray:
        key: np.ndarray = model_keys.astype(np.int64) * self.span + (q @ self.mult) * 2 + flag
        return key


def _column(out: object, column: str, shape: tuple[int, ...]) -> np.ndarray:
    """The recorded column ``column`` of a successor batch as floats ``(B, K)``."""
    labels: Mapping[str, np.ndarray] = getattr(out, "labels", {})
    extras: Mapping[str, np.ndarray] = getattr(out, "extras", {})
    if column.startswith("label:"):
        source, name = labels, column[len("label:") :]
    else:
        source, name = extras, column
    if name not in source:
        known = [*extras, *(f"label:{k}" for k in labels)]
        raise ConfigError(
            f"profile rewards: column {column!r} is not reported by the model's "
            f"successors_batch; it reports: {', '.join(known) or 'nothing'}"
        )
    return np.asarray(source[name], dtype=np.float64).reshape(shape)


class _Explorer:
    """Expands chunks of product states under every joint action."""

    def __init__(
        self, model: TransitionModel, monitor: Monitor, columns: Mapping[str, str]
    ) -> None:
        self.model = model
        self.monitor = monitor
        self.columns = dict(columns)
        self.joint = np.asarray(model.actions, dtype=np.int64)
        self.keys = ProductKeys(monitor)

    def expand(
        self, keys: np.ndarray, states: np.ndarray, q: np.ndarray, flag: np.ndarray
    ) -> tuple[dict[str, np.ndarray], tuple[np.ndarray, ...]]:
        """Rows of a chunk, and the ``(keys, states, q, flag)`` of every positive outcome."""
        b, a = len(keys), len(self.joint)
        term = np.asarray(self.model.is_terminal_batch(states), dtype=bool)
        rep_s = np.repeat(states, a, axis=0)
        rep_a = np.tile(self.joint, (b, 1))
        out = self.model.successors_batch(rep_s, rep_a)
        probs = np.asarray(out.probs, dtype=np.float64)
        k = probs.shape[1]
        if not hasattr(out, "rewards"):
            raise ConfigError(
                "the model's successors_batch reports no 'rewards' (the environment reward of "
                "each outcome), which optimal policies need"
            )
        nxt_states = np.asarray(out.next_states).reshape(b * a * k, -1)
        flat_labels = {name: np.asarray(v).reshape(-1) for name, v in out.labels.items()}
        rep_q = np.repeat(q, a * k, axis=0)
        new_q, verdict, violations = self.monitor.step(rep_q, flat_labels)
        new_flag = np.repeat(flag, a * k) | (violations > 0) | (verdict == Verdict.VIOLATED)
        ends = np.asarray(self.model.is_terminal_batch(nxt_states), dtype=bool)
        if ends.any():
            final = self.monitor.final(new_q[ends], truncated=False)
            new_flag[ends] |= final == Verdict.VIOLATED
        nxt_keys = self.keys.pack(self.model.encode(nxt_states), new_q, new_flag)
        rows = {
            "nxt": nxt_keys.reshape(b, a, k),
            "prob": probs.reshape(b, a, k),
            "reward": (probs * np.asarray(out.rewards, dtype=np.float64)).sum(1).reshape(b, a),
            "cost": (probs * violations.reshape(probs.shape)).sum(1).reshape(b, a),
        }
        for name, column in self.columns.items():
            values = _column(out, column, probs.shape)
            rows[f"q:{name}"] = (probs * values).sum(1).reshape(b, a)
        # Terminal states are absorbing: a self-loop under every action, nothing earned.
        rows["nxt"][term] = keys[term][:, None, None]
        rows["prob"][term] = 0.0
        rows["prob"][term, :, 0] = 1.0
        for name in rows:
            if name not in ("nxt", "prob"):
                rows[name][term] = 0.0
        live = (rows["prob"] > 0).reshape(-1) & np.repeat(~term, a * k)
        found = (nxt_keys[live], nxt_states[live], new_q[live], new_flag[live])
        return rows, found


def build_product(
    model: TransitionModel,
    monitor: Monitor,
    columns: Mapping[str, str] | None = None,
    *,
    chunk: int = 2048,
    max_states: int = DEFAULT_MAX_STATES,
) -> ProductMDP:
    """Explore the product of ``model`` and ``monitor`` under every joint action.

    Args:
        model: the environment's transition model; its ``successors_batch`` must report
            per-outcome ``rewards`` besides the members of ``TransitionModel``.
        monitor: the compiled spec (``ltlsafe.logic.compile``); it reads the model's labels.
        columns: quantity name → recorded column (the profile's ``rewards``).
        chunk: product states expanded per model call (bounds memory).
        max_states: stop with an error beyond this many product states.

    Raises:
        ConfigError: the model lacks ``rewards`` or a column, or ``max_states`` is exceeded.
        LabelError: the spec reads a label the model does not report.
    """
    t0 = time.perf_counter()
    explorer = _Explorer(model, monitor, columns or {})
    init_probs, init_states = model.initial_batch()
    init_states = np.asarray(init_states)
    q0 = monitor.reset(len(init_states))
    f0 = np.zeros(len(init_states), dtype=bool)
    init_keys = explorer.keys.pack(model.encode(init_states), q0, f0)
    known, first = np.unique(init_keys, return_index=True)
    frontier: tuple[np.ndarray, ...] = (known, init_states[first], q0[first], f0[first])
    parts: list[dict[str, np.ndarray]] = []
    meta: list[tuple[np.ndarray, ...]] = []
    while len(frontier[0]):
        meta.append(frontier)
        found: list[tuple[np.ndarray, ...]] = []
        for start in range(0, len(frontier[0]), chunk):
            piece = tuple(x[start : start + chunk] for x in frontier)
            rows, nxt = explorer.expand(*piece)
            parts.append(rows)
            found.append(nxt)
        cand = tuple(np.concatenate([f[i] for f in found]) for i in range(4))
        uniq, pos = np.unique(cand[0], return_index=True)
        new = ~np.isin(uniq, known, assume_unique=True)
        frontier = tuple(x[pos[new]] for x in cand)
        known = np.union1d(known, frontier[0])
        if len(known) > max_states:
            raise ConfigError(
                f"the product of the model and the spec exceeds max_states={max_states} states"
            )
    return _assemble(parts, meta, init_keys, init_probs, model, explorer, t0)


def _assemble(
    parts: list[dict[str, np.ndarray]],
    meta: list[tuple[np.ndarray, ...]],
    init_keys: np.ndarray,
    init_probs: np.ndarray,
    model: TransitionModel,
    explorer: _Explorer,
    t0: float,
) -> ProductMDP:
    """Sort the explored states by key and turn successor keys into ids."""
    keys = np.concatenate([m[0] for m in meta])
    order = np.argsort(keys, kind="stable")
    sorted_keys = keys[order]

    def cat(name: str) -> np.ndarray:
        return np.concatenate([p[name] for p in parts])[order]

    prob = cat("prob")
    nxt = np.searchsorted(sorted_keys, cat("nxt")).astype(np.int32)
    # An outcome of probability 0 (a move that always fails) leads to a state exploration
    # never reached: its key is in no row, and searchsorted may point past the end.
    nxt[prob <= 0] = 0
    initial = np.zeros(len(keys))
    np.add.at(initial, np.searchsorted(sorted_keys, init_keys), np.asarray(init_probs, float))
    states = np.concatenate([m[1] for m in meta])[order]
    mdp = ExplicitMDP(
        nxt=nxt,
        prob=prob,
        reward=cat("reward"),
        cost=cat("cost"),
        quantities={name: cat(f"q:{name}") for name in explorer.columns},
        terminal=np.asarray(model.is_terminal_batch(states), dtype=bool),
        initial=initial,
    )
    return ProductMDP(
        mdp=mdp,
        states=states,
        model_keys=sorted_keys // explorer.keys.span,
        monitor=np.concatenate([m[2] for m in meta])[order],
        violated=np.concatenate([m[3] for m in meta])[order],
        actions=[tuple(int(v) for v in a) for a in model.actions],
        seconds=time.perf_counter() - t0,
    )
