"""Confidence intervals (coverage on known cases) and interval-DTMC bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp

from ltlsafe.errors import LtlsafeError
from ltlsafe.stats import mean_ci, proportion_ci, wilson_interval
from ltlsafe.testing import SYNTHETIC_REWARDS, SYNTHETIC_SAFETY_LABELS, synthetic_random_walk
from ltlsafe.verify import check
from ltlsafe.verify.build.from_trajectories import build_dtmc_from_trajectories
from ltlsafe.verify.check.intervals import interval_bounds, iteration_budget, transition_intervals
from ltlsafe.verify.properties.trace_check import observed_estimates


def test_wilson_coverage_is_near_nominal():
    rng = np.random.default_rng(0)
    p, n, reps = 0.3, 50, 4000
    k = rng.binomial(n, p, size=reps)
    low, high = wilson_interval(k, np.full(reps, n), 1.959964)
    coverage = np.mean((low <= p) & (p <= high))
    assert 0.92 <= coverage <= 0.975


def test_wilson_coverage_near_the_edge():
    # Wald intervals collapse at p near 0; Wilson keeps reasonable coverage.
    rng = np.random.default_rng(1)
    p, n, reps = 0.02, 100, 4000
    k = rng.binomial(n, p, size=reps)
    low, high = wilson_interval(k, np.full(reps, n), 1.959964)
    assert np.mean((low <= p) & (p <= high)) >= 0.9


def test_student_t_coverage():
    rng = np.random.default_rng(2)
    hits = 0
    reps = 1000
    for _ in range(reps):
        x = rng.exponential(2.0, size=30)
        hits += mean_ci(x).contains(2.0)
    assert 0.9 <= hits / reps <= 0.98


def test_proportion_ci_edges_and_errors():
    zero = proportion_ci(0, 20)
    assert zero.value == 0 and zero.low == 0 and 0 < zero.high < 0.2
    full = proportion_ci(20, 20)
    assert full.high == 1 and full.low > 0.8
    with pytest.raises(LtlsafeError, match="successes"):
        proportion_ci(5, 3)
    with pytest.raises(LtlsafeError, match="confidence"):
        proportion_ci(1, 3, confidence=1.5)
    with pytest.raises(LtlsafeError, match="at least one"):
        mean_ci([])
    single = mean_ci([3.0])
    assert single.value == 3.0 and math.isinf(single.high)


def test_monte_carlo_estimates_come_from_the_property_text():
    df = synthetic_random_walk(100, length=6, max_steps=25, seed=3)
    props = {
        "steps": 'R{"steps"}=? [F ("done" | "cut")]',
        "battery": 'R{"battery"}=? [F ("done" | "cut")]',
        "no_collision": 'P=? [G !"collision"]',
        "done": 'P=? [F "done"]',
        "done_within_k": 'P=? [F<=10 "done"]',
        "to_done": 'R{"steps"}=? [F "done"]',  # infinite on truncated episodes: no estimate
        "unknown": 'P=? [F "nope"]',  # does not resolve: no estimate
    }
    est = observed_estimates(
        [df], props, rewards=SYNTHETIC_REWARDS, safety_labels=SYNTHETIC_SAFETY_LABELS
    )
    episodes = df.groupby("episode")
    assert est["steps"].value == pytest.approx(episodes.size().mean())
    assert est["steps"].low < est["steps"].value < est["steps"].high
    assert est["battery"].value == pytest.approx(episodes["battery_used"].sum().mean())
    assert est["no_collision"].method == "wilson"
    assert est["no_collision"].value == pytest.approx(
        (episodes["label:collision"].sum() == 0).mean()
    )
    assert est["done"].value == pytest.approx(episodes["terminated"].any().mean())
    short = (episodes.size() <= 10) & episodes["terminated"].any()
    assert est["done_within_k"].value == pytest.approx(short.mean())
    assert "to_done" not in est and "unknown" not in est
    # Two frames are one sample.
    halves = [df[df["episode"] < 50], df[df["episode"] >= 50]]
    split = observed_estimates(halves, props, rewards=SYNTHETIC_REWARDS, safety_labels=())
    assert split["steps"].value == pytest.approx(est["steps"].value)


def test_transition_intervals():
    counts = sp.csr_array(np.array([[30.0, 10.0, 0.0], [0.0, 0.0, 5.0], [0.0, 0.0, 0.0]]))
    lower, upper = transition_intervals(counts)
    lo, hi = lower.toarray(), upper.toarray()
    assert lo[0, 0] < 0.75 < hi[0, 0] and lo[0, 1] < 0.25 < hi[0, 1]
    assert lo[0, 1] > 0  # observed transitions keep a positive lower bound (graph-preserving)
    assert lo[1, 2] == hi[1, 2] == 1.0  # one observed successor: exact
    assert lo[2, 2] == hi[2, 2] == 1.0  # empty row: absorbing
    assert lo[0, 2] == hi[0, 2] == 0.0  # unobserved stays impossible


def test_interval_bounds_bracket_the_point_value_and_shrink_with_data():
    props = [
        'R{"steps"}=? [F ("done" | "cut")]',
        'P=? [F<=8 "done"]',
        'P=? [G !"at_goal"]',
        'P=? [F "at_goal"]',
    ]
    widths = []
    for n in (30, 600):
        df = synthetic_random_walk(n, length=4, max_steps=20, seed=5)
        d = build_dtmc_from_trajectories(df, "exact").dtmc
        values = check(d, props, backend="builtin")
        result = interval_bounds(d, props)
        assert not result.not_converged
        bounds = result.bounds
        for v, (lo, hi) in zip(values, bounds):
            assert lo - 1e-6 <= v <= hi + 1e-6
        # G is checked by duality: P(G !a) = 1 - P(F a), bounds mirrored.
        assert bounds[2][0] == pytest.approx(1 - bounds[3][1], abs=1e-6)
        widths.append(bounds[0][1] - bounds[0][0])
    assert widths[1] < widths[0]


def test_interval_bounds_need_counts():
    df = synthetic_random_walk(5)
    d = build_dtmc_from_trajectories(df, "exact").dtmc
    from ltlsafe.verify.model.dtmc import DTMC

    bare = DTMC(d.transitions, d.initial, d.labels, d.rewards)
    with pytest.raises(LtlsafeError, match="counts"):
        interval_bounds(bare, ['P=? [F "done"]'])


def test_initial_distribution_uncertainty_widens_the_bounds():
    df = synthetic_random_walk(60, length=4, max_steps=20, seed=9)
    built = build_dtmc_from_trajectories(df, "round:0")
    d = built.dtmc
    assert d.initial_states.size == 2  # the first action is random: two start states
    props = ['R{"steps"}=? [F ("done" | "cut")]', 'P=? [F<=6 "done"]']
    known = interval_bounds(d, props).bounds
    counts = np.rint(d.initial * built.episodes)
    estimated = interval_bounds(d, props, initial_counts=counts).bounds
    (value_steps, value_p) = check(d, props, backend="builtin")
    for (lo_k, hi_k), (lo_e, hi_e), v in zip(known, estimated, (value_steps, value_p)):
        assert lo_e <= lo_k + 1e-9 and hi_k <= hi_e + 1e-9
        assert lo_e - 1e-6 <= v <= hi_e + 1e-6
    with pytest.raises(LtlsafeError, match="initial_counts"):
        interval_bounds(d, props, initial_counts=np.zeros(3))


def test_extreme_mix_is_a_fractional_knapsack():
    from ltlsafe.verify.check.intervals import _extreme_mix

    values = np.array([1.0, 5.0, 3.0])
    low = np.array([0.1, 0.1, 0.1])
    high = np.array([0.5, 0.6, 0.9])
    assert _extreme_mix(values, low, high, maximise=False) == pytest.approx(
        0.5 * 1 + 0.1 * 5 + 0.4 * 3
    )
    assert _extreme_mix(values, low, high, maximise=True) == pytest.approx(
        0.1 * 1 + 0.6 * 5 + 0.3 * 3
    )
    assert _extreme_mix(np.array([1.0, np.inf]), np.array([0.5, 0.1]), np.ones(2), True) == np.inf


def _heavy_self_loops(n: int = 60) -> object:
    """A chain whose states mostly stand still (2000 of 2007 observed steps): the interval
    model lets nature close the loops, and robust value iteration crawls."""
    from ltlsafe.verify.model.dtmc import DTMC

    rows, cols, vals = [], [], []
    for i in range(n - 2):
        for j, c in ((i, 2000.0), (i + 1, 3.0), (max(i - 1, 0), 3.0), (n - 1, 1.0)):
            rows.append(i)
            cols.append(j)
            vals.append(c)
    rows += [n - 2, n - 1]
    cols += [n - 2, n - 1]
    vals += [1.0, 1.0]
    counts = sp.csr_array((np.array(vals), (rows, cols)), shape=(n, n))
    counts.sum_duplicates()
    probs = sp.csr_array(counts / counts.sum(axis=1)[:, None])
    initial = np.zeros(n)
    initial[0] = 1.0
    labels = {"goal": np.arange(n) == n - 2, "lava": np.arange(n) == n - 1}
    return DTMC(probs, initial, labels, counts=counts)


def test_interval_iteration_has_a_budget_and_says_when_it_ran_out():
    d = _heavy_self_loops()
    props = ['P=? [F "lava"]', 'P=? [G !"lava"]']
    starved = interval_bounds(d, props, work=1)  # the minimum number of iterations
    assert starved.iterations == iteration_budget(d.n_transitions, 1) == 1_000
    assert starved.not_converged == [0, 1]
    assert all(math.isnan(lo) and math.isnan(hi) for lo, hi in starved.bounds)
    done = []
    easy = synthetic_random_walk(40, length=4, max_steps=20, seed=5)
    chain = build_dtmc_from_trajectories(easy, "exact").dtmc
    finished = interval_bounds(chain, ['P=? [F "done"]'], progress=done.append)
    assert finished.not_converged == [] and done == [1]
    assert 0 <= finished.bounds[0][0] <= finished.bounds[0][1] <= 1
