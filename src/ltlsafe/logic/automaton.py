"""Compile LTLf formulas into minimal DFAs with three-valued verdict tables.

Pipeline (one automaton per top-level conjunct, see :func:`compile_automata`):

1. **Letters.** Every Boolean atom and every distinct numeric predicate of the conjunct is one
   bit; a *letter* is the integer packing those bits (bit ``j`` = ``letters[j]``), so a DFA
   over ``k`` letters has ``2**k`` columns.
2. **Normal form** (:mod:`ltlsafe.logic.progression`): negation normal form over a
   hash-consed core of literals, n-ary ``And``/``Or``, weak/strong next and bounded until /
   release, with simplification; same-operand bounded obligations merge.
3. **Progression.** A state is either the initial state or a pair ``(obligation, ends_ok)``:
   the obligation the rest of the trace must satisfy, and whether the trace read so far,
   were it to end now, satisfies the formula. For an obligation ``φ`` and letter ``σ``,
   ``prog(φ, σ)`` is the obligation on the suffix after ``σ`` and ``end(φ, σ)`` the truth of
   ``φ`` on the one-letter trace ``σ`` (weak ``X`` true, strong ``X[!]`` false, ``U`` needs
   its right side now, ``R`` its right side now). So ``accepting_end[q]`` is exactly
   :func:`~ltlsafe.logic.semantics.evaluate` on the trace read so far. Progression is memoised
   on ``(node, letter restricted to the bits the node reads now)`` and enumerated per state
   only over the bits its obligation reads, then broadcast to all letters with numpy.
4. **Minimisation** by Moore partition refinement over rows ``(class, class[delta], out)``,
   vectorised (each row folded into a class id by 1-D ``np.unique`` column by column); the initial state keeps a class of its own (it has no
   end-of-trace verdict: there is none on an empty trace).
5. **Verdict tables.** ``doomed[q]``: no accepting state is reachable from ``q`` in zero or
   more letters — VIOLATED whatever follows, including stopping now. ``certain[q]``: every
   state reachable in zero or more letters accepts — SATISFIED whatever follows. For the
   initial state "zero letters" is excluded (no verdict on an empty trace).

Violation counting (``out[q, letter]``, the cost of the transition; ``counting`` mode):

* ``"instances"`` (default) for a conjunct ``G ψ`` (unbounded, after negation normal form,
  so ``!F ψ`` qualifies). Every step ``i`` starts an instance of ψ on the suffix from ``i``;
  each instance is tracked by the state of ψ's own minimal DFA and dropped once decided (its
  ψ-state is doomed or certain). A transition costs the number of tracked instances that
  become doomed on it. The automaton state is the *set* of ψ-states of the open instances
  plus a "violated before" flag, so instances that have reached the same ψ-state (identical
  futures) are merged and later count once together. Instances started at different steps of
  a bounded response ``G (r -> F<=k s)`` never merge (their deadlines differ): there the cost
  is exactly the number of requests whose window closed unserved, counted at the step it
  closed — at the price of one state per set of pending deadlines (``2**k``). For ``G ψ``
  with ψ a state formula the cost is 1 at every step where ψ is false (``G !collision``:
  the number of collision steps). When this automaton would exceed ``max_states`` the
  conjunct falls back to ``"restart"``.
* ``"restart"`` for ``G ψ``: cost 1 when the ``G ψ`` obligation becomes doomed; monitoring
  then restarts from the next step (pending instances dropped). At most twice the states of
  the verdict DFA.
* ``"first"`` (every other conjunct, and ``G ψ`` on request): cost 1 on the transition where
  the conjunct first becomes doomed.

In every mode :attr:`Automaton.open_violations` gives what a *complete* trace ending in a
state adds (instances, or the conjunct, that fail only because the trace ends there: e.g. a
request whose deadline lies past the end), so "online cost + open violations at the end
>= 1" holds exactly when the complete trace violates the conjunct.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ltlsafe.errors import ConfigError, LtlsafeError
from ltlsafe.logic.progression import INF, KIND_R, Letter, Nodes, conjuncts, formula_letters
from ltlsafe.logic.syntax import Const, Formula

DEFAULT_MAX_STATES = 5000
MAX_LETTERS = 16
_MAX_TABLE = 1 << 24  # states × letters entries per automaton (int32: 64 MB)


__all__ = [
    "COUNTING_MODES",
    "DEFAULT_MAX_STATES",
    "MAX_LETTERS",
    "Automaton",
    "compile_automata",
    "conjuncts",
    "formula_letters",
]


@dataclass(frozen=True, eq=False)
class Automaton:
    """One compiled DFA with verdict and cost tables (all numpy arrays).

    Attributes:
        formula: the conjunct this automaton decides.
        letters: the letter bits: bit ``j`` of a column index is the truth of ``letters[j]``.
        delta: ``(n_states, 2**len(letters))`` int32 transition table.
        out: same shape, int32: violations counted on each transition.
        accepting_end: ``(n_states,)`` bool: the trace read so far satisfies the conjunct if it
            ends now (False for the initial state, which has no verdict).
        doomed: ``(n_states,)`` bool: no continuation (including none) satisfies.
        certain: ``(n_states,)`` bool: every continuation (including none) satisfies.
        open_violations: ``(n_states,)`` int32: open instances a complete trace ending now
            leaves violated (instance counting only; else 0).
        initial: the initial state.
        counting: ``"instances"`` (``G ψ``, per-instance cost) or ``"first"``.
    """

    formula: Formula
    letters: tuple[Letter, ...]
    delta: np.ndarray
    out: np.ndarray
    accepting_end: np.ndarray
    doomed: np.ndarray
    certain: np.ndarray
    open_violations: np.ndarray
    initial: int
    counting: str

    @property
    def n_states(self) -> int:
        """Number of states."""
        return int(self.delta.shape[0])

    @property
    def verdicts(self) -> np.ndarray:
        """``(n_states,)`` int8: 2 (VIOLATED) if doomed, 1 (SATISFIED) if certain, else 0."""
        v = np.zeros(self.n_states, dtype=np.int8)
        v[self.certain] = 1
        v[self.doomed] = 2
        return v


# --------------------------------------------------------------------------- tables


class _Letters:
    """Helpers mapping partial assignments of some bits onto all ``2**k`` letters."""

    def __init__(self, k: int):
        self.k = k
        self.n = 1 << k
        self.bits = (np.arange(self.n)[:, None] >> np.arange(k)[None, :]) & 1
        self._idx: dict[int, tuple[list[int], np.ndarray]] = {}

    def support(self, mask: int) -> tuple[list[int], np.ndarray]:
        """Letters to enumerate for a bit mask, and each full letter's index among them."""
        hit = self._idx.get(mask)
        if hit is None:
            vs = [v for v in range(self.k) if (mask >> v) & 1]
            idx = self.bits[:, vs] @ (1 << np.arange(len(vs), dtype=np.int64))
            subs = [sum(((a >> j) & 1) << v for j, v in enumerate(vs)) for a in range(1 << len(vs))]
            hit = (subs, idx.astype(np.int64))
            self._idx[mask] = hit
        return hit


def _too_big(what: Formula, reached: int, limit: int, n_letters: int) -> LtlsafeError:
    why = ""
    if limit == _MAX_TABLE // n_letters:
        why = f" (a table of at most {_MAX_TABLE} entries over {n_letters} letters)"
    return LtlsafeError(
        f"the automaton for `{what}` exceeds {limit} states{why} (reached {reached}, over "
        f"{n_letters} letters); split it into a conjunction of smaller formulas, use smaller "
        "bounds, or raise max_states"
    )


def _state_limit(max_states: int, n_letters: int) -> int:
    return max(1, min(max_states, _MAX_TABLE // n_letters))


def _explore(
    nodes: Nodes, root: int, lt: _Letters, limit: int, what: Formula
) -> tuple[np.ndarray, np.ndarray]:
    """Progression DFA: state 0 is initial; others are (obligation, ends_ok) pairs."""
    keys: list[tuple[int, bool]] = [(root, False)]
    ids: dict[tuple[int, bool], int] = {}
    rows: list[np.ndarray] = []
    i = 0
    while i < len(keys):
        obl = keys[i][0]
        subs, idx = lt.support(nodes.now[obl])
        small = np.empty(len(subs), dtype=np.int32)
        for a, letter in enumerate(subs):
            nid, end = nodes.prog(obl, letter)
            nk = (nodes.canon(nid), end)
            s = ids.get(nk)
            if s is None:
                s = len(keys)
                if s >= limit:
                    raise _too_big(what, s + 1, limit, lt.n)
                ids[nk] = s
                keys.append(nk)
            small[a] = s
        rows.append(small[idx])
        i += 1
    delta = np.stack(rows).astype(np.int32)
    acc = np.array([e for _, e in keys], dtype=bool)
    acc[0] = False
    return delta, acc


def _rows_classes(cols: list[np.ndarray]) -> np.ndarray:
    """Exact class ids of the rows formed by integer columns (equal rows, equal ids).

    Folds one column at a time into a dense code with a 1-D ``np.unique`` (codes stay below
    the number of rows, so ``code * (max + 1) + col`` never overflows int64).
    """
    code = np.zeros(cols[0].shape[0], dtype=np.int64)
    for c in cols:
        c = c.astype(np.int64, copy=False)
        code = np.unique(code * (int(c.max()) + 1) + c, return_inverse=True)[1].reshape(-1)
    return code


def _minimise(
    delta: np.ndarray, out: np.ndarray, acc: np.ndarray, initial: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, np.ndarray]:
    """Moore refinement; returns (delta, out, acc, initial, old→new map), BFS-numbered.

    Unreachable states are dropped; the initial state starts in a class of its own.
    """
    q = delta.shape[0]
    start = acc.astype(np.int64)
    start[initial] = 2
    cls = _rows_classes([start] + [out[:, j] for j in range(out.shape[1])])
    ncls = int(cls.max()) + 1
    while True:
        new = _rows_classes([cls] + [cls[delta[:, j]] for j in range(delta.shape[1])])
        nnew = int(new.max()) + 1
        cls = new
        if nnew == ncls:
            break
        ncls = nnew
    rep = np.zeros(ncls, dtype=np.int64)
    rep[cls[::-1]] = np.arange(q)[::-1]  # first member of each class
    cdelta = cls[delta[rep]]
    # breadth-first renumbering from the initial class: stable, readable state numbers
    seen = np.zeros(ncls, dtype=bool)
    first = int(cls[initial])
    seen[first] = True
    order = [np.array([first])]
    frontier = order[0]
    while frontier.size:
        nxt = np.unique(cdelta[frontier].reshape(-1))
        nxt = nxt[~seen[nxt]]
        seen[nxt] = True
        if nxt.size:
            order.append(nxt)
        frontier = nxt
    order_a = np.concatenate(order)
    renum = np.full(ncls, -1, dtype=np.int64)
    renum[order_a] = np.arange(order_a.size)
    new_delta = renum[cdelta[order_a]].astype(np.int32)
    new_out = out[rep[order_a]].astype(np.int32)
    new_acc = acc[rep[order_a]].copy()
    return new_delta, new_out, new_acc, 0, renum[cls]


def _reach(target: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """States from which a ``target`` state is reachable in zero or more steps."""
    r = target.copy()
    while True:
        nr = r | r[delta].any(axis=1)
        if (nr == r).all():
            return r
        r = nr


def _finish(
    formula: Formula,
    letters: tuple[Letter, ...],
    delta: np.ndarray,
    out: np.ndarray | None,
    acc: np.ndarray,
    initial: int,
    open_viol: np.ndarray | None,
    counting: str,
) -> Automaton:
    q = delta.shape[0]
    is_init = np.zeros(q, dtype=bool)
    is_init[initial] = True
    doomed = ~_reach(acc & ~is_init, delta)
    certain = ~_reach(~acc & ~is_init, delta)
    if out is None:  # first-violation cost: entering doom from a live (or initial) state
        was_live = ~doomed | is_init
        out = (was_live[:, None] & doomed[delta]).astype(np.int32)
    if open_viol is None:  # failing at the end of a complete trace, not yet counted online
        open_viol = (~acc & ~doomed & ~is_init).astype(np.int32)
    return Automaton(
        formula, letters, delta, out, acc, doomed, certain, open_viol, initial, counting
    )


def _dfa(
    nodes: Nodes, root: int, formula: Formula, letters: tuple[Letter, ...], limit: int
) -> Automaton:
    lt = _Letters(len(letters))
    delta, acc = _explore(nodes, root, lt, limit, formula)
    zero = np.zeros_like(delta)
    delta, _, acc, init, _ = _minimise(delta, zero, acc, 0)
    return _finish(formula, letters, delta, None, acc, init, None, "first")


def _instances(psi: Automaton, formula: Formula, limit: int) -> Automaton | None:
    """Instance-counting automaton for ``G ψ`` from ψ's DFA, or None if too large.

    Explored breadth-first one layer at a time, vectorised over the layer's states and all
    letters: a state is a bit mask of open ψ-states (bit 63: "violated before").
    """
    m = psi.n_states
    if m > 63:
        return None
    live_ok = ~psi.doomed & ~psi.certain
    one = np.uint64(1)
    contrib = np.where(live_ok[psi.delta], one << psi.delta.astype(np.uint64), np.uint64(0))
    dead = psi.doomed[psi.delta].astype(np.int32)  # (m, n_letters)
    c0, d0 = contrib[psi.initial], dead[psi.initial]
    flag = np.uint64(1) << np.uint64(63)
    shifts = np.arange(m, dtype=np.uint64)
    ids: dict[int, int] = {}
    keys: list[int] = [0]  # state 0: the initial state (no letter read yet)
    rows: list[np.ndarray] = []
    outs: list[np.ndarray] = []
    frontier = np.zeros(1, dtype=np.uint64)
    while frontier.size:
        members = ((frontier[:, None] >> shifts[None, :]) & one).astype(bool)  # (F, m)
        succ = np.broadcast_to(c0, (frontier.size, c0.size)).copy()
        for b in range(m):
            col = members[:, b]
            if col.any():
                succ[col] |= contrib[b]
        cnt = members.astype(np.int32) @ dead + d0
        was = (frontier & flag) != 0
        succ |= np.where(was[:, None] | (cnt > 0), flag, np.uint64(0))
        uniq, inv = np.unique(succ, return_inverse=True)
        targets = np.empty(uniq.size, dtype=np.int32)
        fresh: list[int] = []
        for u, key in enumerate(uniq.tolist()):
            sid = ids.get(key)
            if sid is None:
                sid = len(keys)
                if sid >= limit:
                    return None
                ids[key] = sid
                keys.append(key)
                fresh.append(key)
            targets[u] = sid
        rows.append(targets[inv.reshape(succ.shape)])
        outs.append(cnt.astype(np.int32))
        frontier = np.array(fresh, dtype=np.uint64)
    delta = np.concatenate(rows).astype(np.int32)
    out = np.concatenate(outs).astype(np.int32)
    karr = np.array(keys, dtype=np.uint64)
    members = ((karr[:, None] >> shifts[None, :]) & one).astype(bool)
    open_v = (members & ~psi.accepting_end[None, :]).sum(axis=1).astype(np.int32)
    acc = ((karr & flag) == 0) & (open_v == 0)
    acc[0] = False
    open_v[0] = 0
    return _with_open(formula, psi.letters, delta, out, acc, open_v, "instances")


def _with_open(
    formula: Formula,
    letters: tuple[Letter, ...],
    delta: np.ndarray,
    out: np.ndarray,
    acc: np.ndarray,
    open_v: np.ndarray,
    counting: str,
) -> Automaton:
    """Minimise a counting automaton whose states also carry an open-violation count."""
    # open_violations must survive minimisation: expose it as an extra output column
    # (with a dummy transition column) so that refinement separates states that differ.
    aug_out = np.concatenate([out, open_v[:, None]], axis=1)
    aug_delta = np.concatenate([delta, delta[:, :1]], axis=1)
    d2, o2, acc2, init, _ = _minimise(aug_delta, aug_out, acc, 0)
    return _finish(
        formula,
        letters,
        np.ascontiguousarray(d2[:, :-1]),
        np.ascontiguousarray(o2[:, :-1]),
        acc2,
        init,
        np.ascontiguousarray(o2[:, -1]),
        counting,
    )


def _restart(gpsi: Automaton) -> Automaton:
    """Restart-counting automaton for ``G ψ`` from the DFA of ``G ψ`` itself.

    Cost 1 when the ``G ψ`` obligation becomes doomed; monitoring then restarts from the
    next step (the pending instances are dropped) with a "violated before" flag set.
    """
    q = gpsi.n_states
    nxt = gpsi.delta
    hit = gpsi.doomed[nxt]
    base = np.where(hit, gpsi.initial, nxt)
    delta = np.concatenate([np.where(hit, base + q, base), base + q]).astype(np.int32)
    out = np.concatenate([hit, hit]).astype(np.int32)
    acc = np.concatenate([gpsi.accepting_end, np.zeros(q, dtype=bool)])
    acc[gpsi.initial] = False
    # a complete trace ending on a failing G ψ obligation fails once more, at its end
    open_v = np.concatenate([~gpsi.accepting_end, ~gpsi.accepting_end]).astype(np.int32)
    open_v[[gpsi.initial, gpsi.initial + q]] = 0
    return _with_open(gpsi.formula, gpsi.letters, delta, out, acc, open_v, "restart")


COUNTING_MODES = ("instances", "restart", "first")


def compile_automata(
    formula: Formula,
    *,
    max_states: int = DEFAULT_MAX_STATES,
    split: bool = True,
    counting: str = "instances",
) -> list[Automaton]:
    """Compile a formula into one minimal automaton per top-level conjunct.

    Args:
        formula: the formula (AST).
        max_states: the largest automaton allowed (before minimisation).
        split: split top-level conjunctions into separate automata (smaller, faster to
            build; the online VIOLATED verdict of the conjunction is then the disjunction of
            the conjuncts' — sound, but it can stay PENDING on a prefix that only the
            conjuncts *together* doom). ``False`` builds one automaton for the whole formula.
        counting: how a ``G ψ`` conjunct counts violations: ``"instances"`` (default; exact
            per-instance count, falling back to ``"restart"`` when that automaton would
            exceed ``max_states``), ``"restart"`` (1 when ``G ψ`` fails, then monitoring
            restarts; at most twice the verdict DFA's states) or ``"first"`` (1 at the first
            failure only).

    Returns:
        The automata, in conjunct order (at least one).

    Raises:
        LtlsafeError: a conjunct reads more than :data:`MAX_LETTERS` atoms/predicates, its
            automaton would exceed ``max_states``, or a bound is invalid.
    """
    if max_states < 2:
        raise ConfigError(f"max_states must be at least 2, got {max_states}")
    if counting not in COUNTING_MODES:
        raise ConfigError(
            f"counting={counting!r} is not a counting mode; allowed: {', '.join(COUNTING_MODES)}"
        )
    parts = (conjuncts(formula) or [Const(True)]) if split else [formula]
    result = []
    built: dict[Formula, Automaton] = {}  # a repeated conjunct is compiled once (immutable)
    for part in parts:
        if part in built:
            result.append(built[part])
            continue
        letters = formula_letters(part)
        if len(letters) > MAX_LETTERS:
            raise LtlsafeError(
                f"`{part}` reads {len(letters)} atoms/predicates; at most {MAX_LETTERS} per "
                "conjunct are supported (each doubles the letter alphabet). Split the formula "
                "into a conjunction of formulas over fewer atoms"
            )
        limit = _state_limit(max_states, 1 << len(letters))
        nodes = Nodes(letters, max_chain=limit)
        root = nodes.from_formula(part)
        key = nodes.keys[root]
        auto: Automaton | None = None
        is_g = key[0] == KIND_R and key[1] == nodes.F and key[3] == INF  # G ψ
        if is_g and counting == "instances":
            psi = _dfa(nodes, key[2], part, letters, limit)
            auto = _instances(psi, part, limit)
        if auto is None:
            auto = _dfa(nodes, root, part, letters, limit)
            if is_g and counting != "first":
                auto = _restart(auto)
        built[part] = auto
        result.append(auto)
    return result
