"""Interval bounds on DTMC values when the transition probabilities are estimated from counts.

For a chain built from transition counts (:func:`interval_bounds`), each row's observed
transition probabilities get simultaneous Wilson intervals (Bonferroni over the row's
successors, so each row's box holds the true row with probability ≥ the confidence level
under the binomial approximation); the resulting interval DTMC is checked by Storm's robust
value iteration (``stormpy.model_checking(..., uncertainty_resolution_mode=MINIMIZE/MAXIMIZE)``
on a ``SparseDtmc[Interval]``, built by the Storm backend's own model builder) for the
minimum and the maximum of each property. The support of each row is the *observed* one
(Storm mis-handles intervals ``[0, x]``, storm PR #853), so the bounds say how far the values
can move within the observed graph, not what unseen transitions could do; and the per-row
guarantee is not a joint one across all rows. The initial distribution (episode starts) gets
the same kind of box (``initial_counts``). ``P=? [G ψ]`` is not implemented for interval
models in Storm 2.0, so it is checked as ``1 - P=? [F !ψ]`` with the resolution mode swapped.

Robust value iteration can converge very slowly: a state with a heavy observed self-loop
gets an interval that lets nature close the loop almost entirely (a few hundred states of
a chain where most steps stand still kept it busy for over ten minutes). Every call
therefore gets an iteration budget (:func:`iteration_budget`: a fixed amount of work,
spread over the chain's transitions), and Storm's own report that it stopped at the
budget rather than at its precision is read from its log: such a property gets no bound
(``nan``) and is named in ``not_converged``, since a bound from an unfinished iteration
would be too narrow.
"""

from __future__ import annotations

import math
import os
import re
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy import stats as scipy_stats

from ltlsafe.errors import LtlsafeError
from ltlsafe.stats import check_confidence, wilson_interval
from ltlsafe.verify.check.backends.storm import build_model
from ltlsafe.verify.model.dtmc import DTMC


def transition_intervals(
    counts: sp.csr_array | sp.spmatrix, confidence: float = 0.95
) -> tuple[sp.csr_array, sp.csr_array]:
    """Simultaneous per-row Wilson intervals on each observed transition probability.

    Row ``s`` with ``N_s`` visits and ``d_s`` observed successors gets, for each successor,
    the Wilson interval at level ``1 - (1 - confidence) / d_s`` (Bonferroni). Rows with a
    single observed successor are exact (probability 1, the observed support). Rows with
    no counts (absorbing states) get ``[1, 1]`` on the diagonal.

    Returns:
        ``(lower, upper)`` sparse matrices with the pattern of ``counts`` (plus the diagonal
        of empty rows); every lower bound of an observed transition is > 0.
    """
    check_confidence(confidence)
    c = sp.csr_array(counts, dtype=np.float64)
    c.sum_duplicates()
    c.eliminate_zeros()
    n = c.shape[0]
    degree = np.diff(c.indptr)
    totals = np.asarray(c.sum(axis=1)).reshape(-1)
    rows = np.repeat(np.arange(n), degree)
    alpha = (1.0 - confidence) / np.maximum(degree, 1)
    z = scipy_stats.norm.ppf(1.0 - alpha / 2)[rows]
    low, high = wilson_interval(c.data, totals[rows], z)
    single = degree[rows] == 1
    low = np.where(single, 1.0, np.maximum(low, 1e-12))
    high = np.where(single, 1.0, high)
    empty = np.flatnonzero(degree == 0)
    all_rows = np.r_[rows, empty]
    all_cols = np.r_[c.indices, empty]
    lower = sp.csr_array((np.r_[low, np.ones(empty.size)], (all_rows, all_cols)), shape=(n, n))
    upper = sp.csr_array((np.r_[high, np.ones(empty.size)], (all_rows, all_cols)), shape=(n, n))
    lower.sort_indices()
    upper.sort_indices()
    return lower, upper


def _row_box(counts: np.ndarray, confidence: float) -> tuple[np.ndarray, np.ndarray]:
    """Simultaneous (Bonferroni) Wilson intervals of one row of positive counts."""
    d = len(counts)
    if d == 1:
        return np.ones(1), np.ones(1)
    z = float(scipy_stats.norm.ppf(1.0 - (1.0 - confidence) / d / 2))
    total = np.full(d, counts.sum())
    low, high = wilson_interval(counts, total, z)
    return np.maximum(low, 1e-12), high


#: Work budget of one robust value iteration: transitions × iterations.
WORK_BUDGET = 2e8
#: Fewest iterations any chain gets.
MIN_ITERATIONS = 1_000


def iteration_budget(n_transitions: int, work: float = WORK_BUDGET) -> int:
    """The iteration cap of one robust value iteration over ``n_transitions`` entries."""
    return max(MIN_ITERATIONS, int(work // max(1, n_transitions)))


@dataclass
class IntervalBounds:
    """Min and max of each property over the interval DTMC.

    Attributes:
        bounds: ``(low, high)`` per property (``inf`` where infinite; ``nan`` where Storm
            cannot check it on interval models or did not converge).
        not_converged: indices of the properties whose iteration hit the budget.
        iterations: the iteration cap each call had.
    """

    bounds: list[tuple[float, float]]
    not_converged: list[int] = field(default_factory=list)
    iterations: int = 0


_GLOBALLY = re.compile(r"^\s*P\s*=\s*\?\s*\[\s*G\s*(<=\s*\d+)?\s*(.*?)\s*\]\s*$", re.DOTALL)


def interval_bounds(
    dtmc: DTMC,
    properties: Sequence[str],
    *,
    confidence: float = 0.95,
    precision: float = 1e-8,
    initial_counts: np.ndarray | None = None,
    work: float = WORK_BUDGET,
    progress: Callable[[int], None] | None = None,
) -> IntervalBounds:
    """Min and max of each property over the interval DTMC built from ``dtmc.counts``.

    Robust value iteration resolves the uncertainty state by state, so one policy of
    "nature" attains every state's minimum (maximum) at once; the initial distribution,
    when ``initial_counts`` is given, gets the same simultaneous Wilson box as a
    transition row, and the extreme mix of the per-state extremes over that box is taken
    (a fractional knapsack). Without ``initial_counts`` it is treated as known.

    Args:
        dtmc: a DTMC with ``counts`` (built from trajectories).
        properties: PRISM/Storm property strings (``P=?``/``R=?`` forms).
        confidence: per-row confidence level of the transition intervals.
        precision: Storm's convergence precision for robust value iteration.
        initial_counts: ``(n,)`` episodes that started in each state (``dtmc.initial`` ×
            episodes); makes the bounds account for the estimated initial distribution.
        work: the work budget of one robust value iteration (:func:`iteration_budget`).
        progress: called with the number of properties done after each one.

    Returns:
        The bounds: ``(nan, nan)`` for a property Storm cannot check on interval models
        (e.g. LTL beyond ``F``/``U``/``G``) or whose iteration did not converge.

    Raises:
        LtlsafeError: the DTMC has no transition counts.
    """
    import stormpy

    if dtmc.counts is None:
        raise LtlsafeError(
            "interval bounds need transition counts (a DTMC built from trajectories)"
        )
    lower, upper = transition_intervals(dtmc.counts, confidence)
    model = build_model(dtmc, intervals=(lower, upper))
    support = dtmc.initial_states
    box: tuple[np.ndarray, np.ndarray]
    if initial_counts is None:
        box = (dtmc.initial[support], dtmc.initial[support])
    else:
        starts = np.asarray(initial_counts, dtype=np.float64).reshape(-1)
        if starts.shape != (dtmc.n_states,) or (starts[support] <= 0).any():
            raise LtlsafeError(
                "initial_counts must give, per state, the episodes that started there "
                f"(shape ({dtmc.n_states},), positive on the initial states)"
            )
        box = _row_box(starts[support], confidence)
    env = stormpy.Environment()
    env.solver().min_max().precision = stormpy.Rational(precision)
    iterations = iteration_budget(dtmc.n_transitions, work)
    env.solver().min_max().maximal_number_of_iterations = iterations
    out = IntervalBounds([], [], iterations)
    for i, text in enumerate(properties):
        bound, converged = _check_interval(stormpy, model, text, support, box, env)
        out.bounds.append(bound if converged else (math.nan, math.nan))
        if not converged:
            out.not_converged.append(i)
        if progress is not None:
            progress(i + 1)
    return out


def _extreme_mix(values: np.ndarray, low: np.ndarray, high: np.ndarray, maximise: bool) -> float:
    """min (max) of ``Σ μ_s v_s`` over distributions with ``low ≤ μ ≤ high``.

    A fractional knapsack: every state gets its lower bound, the remaining mass goes to
    the smallest (largest) values first, each up to its upper bound.
    """
    order = np.argsort(-values if maximise else values, kind="stable")
    mass = low.astype(np.float64).copy()
    left = 1.0 - float(mass.sum())
    for s in order:  # one pass over the initial states (few), not over steps
        if left <= 0:
            break
        add = min(float(high[s] - mass[s]), left)
        mass[s] += add
        left -= add
    used = mass > 0
    if np.isinf(values[used]).any():
        return math.inf
    return float(mass[used] @ values[used])


@contextmanager
def _storm_log() -> Iterator[Callable[[], str]]:
    """Storm's log lines of the calls inside, captured from the process's stdout/stderr
    (Storm writes them from C++, below Python's streams); yields a reader."""
    import stormpy

    developer = stormpy.developer
    level = developer.get_log_level()
    # Warnings are what tell a capped iteration; the expected "switching to robust value
    # iteration" notice of every interval call is captured with them, so nobody sees it.
    developer.set_log_level(developer.LogLevel.WARN)
    sys.stdout.flush()
    sys.stderr.flush()
    saved = (os.dup(1), os.dup(2))
    with tempfile.TemporaryFile() as log:
        os.dup2(log.fileno(), 1)
        os.dup2(log.fileno(), 2)
        try:
            yield lambda: (log.seek(0), log.read().decode(errors="replace"))[1]
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
            developer.set_log_level(level)


_NOT_CONVERGED = "did not converge"


def _check_interval(
    stormpy: Any,
    model: Any,
    text: str,
    support: np.ndarray,
    box: tuple[np.ndarray, np.ndarray],
    env: Any,
) -> tuple[tuple[float, float], bool]:
    """``((low, high), converged)`` of one property."""
    modes = (
        stormpy.UncertaintyResolutionMode.MINIMIZE,
        stormpy.UncertaintyResolutionMode.MAXIMIZE,
    )
    formula, negate = text, False
    m = _GLOBALLY.match(text)
    if m:
        bound = m.group(1) or ""
        formula, negate = f"P=? [F{bound} !({m.group(2)})]", True
    values = []
    with _storm_log() as read_log:
        try:
            prop = stormpy.parse_properties(formula)[0]
            for maximise, mode in zip((False, True), modes):
                result = stormpy.model_checking(
                    model, prop, uncertainty_resolution_mode=mode, environment=env
                )
                per_state = np.array([float(result.get_value(int(s))) for s in support])
                values.append(_extreme_mix(per_state, box[0], box[1], maximise))
        except RuntimeError:
            return (math.nan, math.nan), True
        converged = _NOT_CONVERGED not in read_log()
    lo, hi = min(values), max(values)
    if negate:
        lo, hi = 1.0 - hi, 1.0 - lo
    return (lo, hi), converged
