"""A built-in PCTL checker on scipy.sparse: an independent oracle for Storm and PRISM.

Semantics follow PRISM/Storm exactly so values can be compared:

* unbounded ``P=? [φ U ψ]``: graph analysis first (prob0: states that cannot reach ψ through
  φ-states; prob1: states that cannot leave the φ-region towards prob0), then one linear
  solve on the remaining states reachable from the initial distribution. Solving only on
  the "maybe" states makes ``I - A`` non-singular (every maybe state can reach ψ).
* bounded ``U<=k``: up to k sparse matrix–vector products, stopping once the values stop
  changing (bit for bit: the result is that of all k), so a huge k costs no more than the
  steps to convergence.
* ``G φ`` = 1 − ``P[F !φ]`` (duality), bounded likewise.
* ``R=? [F φ]``: rewards of the states visited *before* φ (a state's reward is earned on
  leaving it); infinite in every state from which φ is reached with probability < 1 —
  decided by graph analysis, so an infinity is never a huge finite number.
* ``R=? [C<=k]``: the rewards of the states at steps 0..k−1.

The value of a property is its per-state value weighted by the initial distribution; an
infinite value in any initial state of positive probability makes it infinite.

Linear solves: a direct ``spsolve`` below :data:`DIRECT_SOLVE_MAX` unknowns (exact to
rounding); on larger chains whose strongly connected components are all small (chains
built from trajectories: long paths with small loops), a direct solve in topological order
of the components, which has fill-in only inside them; otherwise BiCGSTAB with relative
residual tolerance :data:`ITERATIVE_RTOL`, its residual checked by us (GMRES, then a direct
solve, if it did not converge). A plain direct solve is avoided on large unstructured
chains because its fill-in is catastrophic (docs/design.md, "Model checking").
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import connected_components

from ltlsafe.errors import LtlsafeError
from ltlsafe.verify.model.dtmc import DTMC
from ltlsafe.verify.properties.parser import (
    Const,
    Not,
    ProbQuery,
    Property,
    RewardQuery,
    StateFormula,
    evaluate_state_formula,
)

DIRECT_SOLVE_MAX = 2000
"""Largest system solved with a direct sparse LU."""

ITERATIVE_RTOL = 1e-12
"""Relative residual tolerance of the iterative solvers."""

BOUNDED_STEP_LIMIT = 1_000_000
"""Most steps a bounded property (``U<=k``, ``C<=k``) may take without its values settling."""

SETTINGS = {
    "method": f"graph analysis, then sparse LU (<= {DIRECT_SOLVE_MAX} unknowns, or per "
    "strongly connected component in topological order), else BiCGSTAB",
    "criterion": "relative residual (iterative solves; checked)",
    "precision": ITERATIVE_RTOL,
}
"""What ``verify.json`` records about this backend's precision."""


class SolverError(LtlsafeError, RuntimeError):
    """The built-in linear solver did not converge (report it; try --backend storm)."""


def check(dtmc: DTMC, properties: Sequence[Property]) -> list[float]:
    """Values of resolved properties at the initial distribution (``inf`` for infinite)."""
    checker = _Checker(dtmc)
    return [checker.value(prop) for prop in properties]


class _Checker:
    def __init__(self, dtmc: DTMC) -> None:
        self.dtmc = dtmc
        self.matrix = dtmc.transitions
        self.reachable = dtmc.reachable()
        self._transposed: sp.csr_array | None = None

    @property
    def transposed(self) -> sp.csr_array:
        if self._transposed is None:
            self._transposed = sp.csr_array(self.matrix.T)
        return self._transposed

    def mask(self, formula: StateFormula) -> np.ndarray:
        return evaluate_state_formula(formula, self.dtmc.labels, self.dtmc.initial)

    def at_initial(self, values: np.ndarray) -> float:
        init = self.dtmc.initial
        support = init > 0
        if np.any(np.isinf(values[support])):
            return float("inf")
        return float(init[support] @ values[support])

    # ------------------------------------------------------------------ dispatch
    def value(self, prop: Property) -> float:
        if isinstance(prop, RewardQuery):
            return self.at_initial(self.reward(prop))
        # the initial weights sum to 1 only within rounding: 1.0000000000000002 is 1
        return min(max(self.at_initial(self.probability(prop)), 0.0), 1.0)

    def probability(self, prop: ProbQuery) -> np.ndarray:
        n = self.dtmc.n_states
        if prop.op == "X":
            values = self.mask(prop.right).astype(np.float64)
            for _ in range(prop.nexts):
                values = self.matrix @ values
            return values
        if prop.op == "G":
            # G φ = ¬F ¬φ: 1 − P[true U ¬φ], same bound
            dual = ProbQuery("F", Not(prop.right), bound=prop.bound)
            return np.clip(1.0 - self.probability(dual), 0.0, 1.0)
        left = np.ones(n, dtype=bool) if prop.op == "F" else self.mask(prop.left or Const(True))
        right = self.mask(prop.right)
        if prop.bound is not None:
            return self.bounded_until(left, right, prop.bound)
        return self.until(left, right)

    # ------------------------------------------------------------------ graph analysis
    def backward_reach(self, target: np.ndarray, through: np.ndarray) -> np.ndarray:
        """States that reach ``target`` along paths whose other states are in ``through``."""
        seen = target.copy()
        frontier = np.flatnonzero(target)
        tt = self.transposed
        while frontier.size:
            starts, ends = tt.indptr[frontier], tt.indptr[frontier + 1]
            lengths = ends - starts
            offsets = np.repeat(starts - np.cumsum(lengths) + lengths, lengths)
            pred = np.unique(tt.indices[np.arange(int(lengths.sum())) + offsets])
            pred = pred[through[pred] & ~seen[pred]]
            seen[pred] = True
            frontier = pred
        return seen

    def prob01(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(prob0, prob1) masks of ``left U right`` (the standard graph algorithms)."""
        can_reach = self.backward_reach(right, left & ~right)
        prob0 = ~can_reach
        # prob1: states that cannot reach prob0 through left & ¬right states
        can_fail = self.backward_reach(prob0, left & ~right)
        prob1 = ~can_fail
        return prob0, prob1

    # ------------------------------------------------------------------ probabilities
    def until(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        prob0, prob1 = self.prob01(left, right)
        values = prob1.astype(np.float64)
        maybe = ~prob0 & ~prob1 & self.reachable
        if maybe.any():
            idx = np.flatnonzero(maybe)
            sub = self.matrix[idx]
            rhs = np.asarray(sub[:, np.flatnonzero(prob1)].sum(axis=1)).reshape(-1)
            values[idx] = np.clip(_solve(sub[:, idx], rhs), 0.0, 1.0)
        return values

    def bounded_until(self, left: np.ndarray, right: np.ndarray, k: int) -> np.ndarray:
        stay = (left & ~right).astype(np.float64)
        goal = right.astype(np.float64)
        return _iterate(lambda v: goal + stay * (self.matrix @ v), goal.copy(), k, "U<=k")

    # ------------------------------------------------------------------ rewards
    def reward(self, prop: RewardQuery) -> np.ndarray:
        assert prop.reward is not None, "resolve() fills in the reward name"  # internal
        rewards = self.dtmc.rewards[prop.reward]
        if prop.op == "C":
            start = np.zeros(self.dtmc.n_states)
            return _iterate(lambda v: rewards + self.matrix @ v, start, prop.bound or 0, "C<=k")
        assert prop.target is not None  # internal: the parser always sets it for F
        target = self.mask(prop.target)
        everywhere = np.ones_like(target)
        _, sure = self.prob01(everywhere, target)
        values = np.full(self.dtmc.n_states, np.inf)
        values[target] = 0.0
        # Successors of states that reach the target surely reach it surely too, so the
        # system on `maybe` is closed and (I − A) on it is non-singular.
        maybe = sure & ~target & self.reachable
        if maybe.any():
            idx = np.flatnonzero(maybe)
            values[idx] = np.maximum(_solve(self.matrix[idx][:, idx], rewards[idx]), 0.0)
        return values


def _iterate(
    step: Callable[[np.ndarray], np.ndarray], start: np.ndarray, k: int, what: str
) -> np.ndarray:
    """``step`` applied ``k`` times to ``start``, stopping as soon as the values settle.

    ``step`` is deterministic: once it returns exactly (bit for bit) its input, every later
    step would too, so stopping there gives the very floats of all ``k`` steps. Bounded
    values settle when they meet the unbounded ones (geometrically fast on chains that reach
    their targets or absorbing states), which makes ``F<=100000000`` cost what ``F<=200``
    does. A chain whose values keep changing (a reward earned forever, very slow mixing)
    still costs ``k`` steps; past :data:`BOUNDED_STEP_LIMIT` of them it is refused.

    Raises:
        SolverError: More than :data:`BOUNDED_STEP_LIMIT` steps did not settle the values.
    """
    values = start
    for done in range(k):
        if done >= BOUNDED_STEP_LIMIT:
            raise SolverError(
                f"{what} with k = {k}: the values still change after {BOUNDED_STEP_LIMIT} "
                f"steps on this chain; use --backend storm or a smaller bound"
            )
        new = step(values)
        if np.array_equal(new, values):
            return new
        values = new
    return values


def _solve(sub: sp.csr_array, rhs: np.ndarray) -> np.ndarray:
    """Solve ``(I − sub) x = rhs``: direct when small or block-triangular, else iterative."""
    m = sub.shape[0]
    system = sp.csr_array(sp.identity(m, format="csr") - sub)
    if m <= DIRECT_SOLVE_MAX:
        return _direct(system, rhs)
    order = _block_triangular_order(sub)
    if order is not None:
        # Chains from trajectories are mostly acyclic (long paths, small loops): in SCC
        # order the system is block upper triangular, so LU in that order fills in only
        # inside the small diagonal blocks — exact and linear-time. Krylov solvers, in
        # contrast, can break down on such nearly nilpotent matrices (seen: 2.7e39 for 200).
        x = np.empty(m)
        x[order] = _direct(system[order][:, order], rhs[order], natural=True)
        return x
    x0 = rhs.copy()
    x, _ = spla.bicgstab(
        system, rhs, x0=x0, rtol=ITERATIVE_RTOL, atol=0.0, maxiter=min(20 * m, 20_000)
    )
    if not _converged(system, x, rhs):
        x, _ = spla.gmres(
            system, rhs, x0=x0, rtol=ITERATIVE_RTOL, atol=0.0, restart=50, maxiter=200
        )
    if not _converged(system, x, rhs):
        if m > 50 * DIRECT_SOLVE_MAX:
            raise SolverError(
                f"the built-in solver did not converge on {m} unknowns; use --backend storm"
            )
        x = _direct(system, rhs)
    return np.asarray(x, dtype=np.float64).reshape(-1)


def _direct(system: sp.csr_array, rhs: np.ndarray, *, natural: bool = False) -> np.ndarray:
    permc = "NATURAL" if natural else "COLAMD"
    x = spla.spsolve(sp.csc_array(system), rhs, permc_spec=permc)
    return np.asarray(x, dtype=np.float64).reshape(-1)


def _converged(system: sp.csr_array, x: np.ndarray, rhs: np.ndarray) -> bool:
    """Check the residual ourselves: solvers can report success on a diverged iterate."""
    if not np.all(np.isfinite(x)):
        return False
    scale = float(np.linalg.norm(rhs)) or 1.0
    return float(np.linalg.norm(system @ x - rhs)) <= 1e-9 * scale


def _block_triangular_order(sub: sp.csr_array) -> np.ndarray | None:
    """A state order making ``sub`` block upper triangular with blocks <= DIRECT_SOLVE_MAX.

    None when some strongly connected component is larger (e.g. a random chain: one
    giant component) or the component labels do not come in topological order.
    """
    n_comp, labels = connected_components(sub, directed=True, connection="strong")
    if np.bincount(labels, minlength=n_comp).max() > DIRECT_SOLVE_MAX:
        return None
    coo = sub.tocoo()
    across = labels[coo.row] != labels[coo.col]
    # scipy's Pearce algorithm numbers components in reverse topological order (every
    # edge between components goes from a higher to a lower label); verify, don't assume.
    if not np.all(labels[coo.row[across]] > labels[coo.col[across]]):
        return None
    return np.argsort(-labels, kind="stable")


def is_available() -> bool:
    """Always: the built-in checker needs only scipy."""
    return True
