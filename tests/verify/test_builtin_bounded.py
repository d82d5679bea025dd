"""The built-in checker's step-bounded properties: early stop once the values settle.

For small bounds the answer is bit for bit that of k matrix-vector products (a plain loop
here is the reference); for a huge bound it is the unbounded value, without k steps.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from helpers.chains import random_dtmc
from ltlsafe.cli import main
from ltlsafe.verify import DTMC, check
from ltlsafe.verify.check.backends import builtin
from ltlsafe.verify.check.backends.builtin import SolverError
from ltlsafe.verify.model import prism_io

HUGE = 100_000_000


def _absorbed_chain(seed: int, n: int = 12) -> DTMC:
    """Every state reaches the absorbing ``done`` state: rewards stop accruing there."""
    rng = np.random.default_rng(seed)
    matrix = rng.random((n, n)) * (rng.random((n, n)) < 0.4)
    matrix[:, -1] += 0.05 + 0.2 * rng.random(n)
    matrix[-1] = 0.0
    matrix[-1, -1] = 1.0
    matrix /= matrix.sum(axis=1, keepdims=True)
    done = np.zeros(n, bool)
    done[-1] = True
    initial = np.zeros(n)
    initial[: n // 2] = rng.random(n // 2) + 0.1
    initial /= initial.sum()
    r = np.where(done, 0.0, rng.random(n) * 5)
    labels = {"done": done, "a": rng.random(n) < 0.5}
    return DTMC(sp.csr_array(matrix), initial, labels, {"steps": (~done).astype(float), "r": r})


def _at_initial(dtmc: DTMC, values: np.ndarray) -> float:
    """As the checker weighs per-state values by the initial distribution."""
    support = dtmc.initial > 0
    return float(dtmc.initial[support] @ values[support])


def _linear_until(dtmc: DTMC, left: np.ndarray, right: np.ndarray, k: int) -> float:
    stay = (left & ~right).astype(np.float64)
    goal = right.astype(np.float64)
    values = goal.copy()
    for _ in range(k):
        values = goal + stay * (dtmc.transitions @ values)
    return min(max(_at_initial(dtmc, values), 0.0), 1.0)


def _linear_cumulative(dtmc: DTMC, reward: str, k: int) -> float:
    values = np.zeros(dtmc.n_states)
    for _ in range(k):
        values = dtmc.rewards[reward] + dtmc.transitions @ values
    return _at_initial(dtmc, values)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(2, 15), k=st.integers(0, 60))
def test_small_bounds_equal_the_linear_method_exactly(seed: int, n: int, k: int) -> None:
    d = random_dtmc(seed, n)
    done, a = d.labels["done"], d.labels["a"]
    everywhere = np.ones(n, bool)
    got = check(
        d,
        [f'P=? [F<={k} "done"]', f'P=? ["a" U<={k} "done"]', f'R{{"r"}}=? [C<={k}]'],
        backend="builtin",
    )
    assert got[0] == _linear_until(d, everywhere, done, k)
    assert got[1] == _linear_until(d, a, done, k)
    assert got[2] == _linear_cumulative(d, "r", k)


@pytest.mark.parametrize("seed", range(6))
def test_a_huge_bound_gives_the_unbounded_value(seed: int) -> None:
    d = _absorbed_chain(seed)
    bounded = check(
        d,
        [
            f'P=? [F<={HUGE} "done"]',
            f'P=? ["a" U<={HUGE} "done"]',
            f'P=? [G<={HUGE} !"done"]',
            f'R{{"steps"}}=? [C<={HUGE}]',
            f'R{{"r"}}=? [C<={HUGE}]',
        ],
        backend="builtin",
    )
    unbounded = check(
        d,
        [
            'P=? [F "done"]',
            'P=? ["a" U "done"]',
            'P=? [G !"done"]',
            'R{"steps"}=? [F "done"]',
            'R{"r"}=? [F "done"]',
        ],
        backend="builtin",
    )
    assert bounded == pytest.approx(unbounded, rel=1e-9, abs=1e-12)


def test_the_issue_example_answers(tmp_path, capsys) -> None:
    # P=? [F<=100000000 "done"] on 3 states: did not answer within 90 s before.
    tra, lab = tmp_path / "m.tra", tmp_path / "m.lab"
    tra.write_text("3 4\n0 0 0.5\n0 1 0.5\n1 2 1\n2 2 1\n")
    lab.write_text('0="init" 1="done"\n0: 0\n2: 1\n')
    argv = ["mc", "--tra", str(tra), "--lab", str(lab), "--backend", "builtin"]
    assert main([*argv, "--prop", f'P=? [F<={HUGE} "done"]']) == 0
    assert float(capsys.readouterr().out) == 1.0
    d = prism_io.read_prism_explicit(tra, lab)
    assert check(d, [f'P=? [F<={HUGE} "done"]'], backend="storm") == [1.0]


def test_values_that_never_settle_are_refused_past_the_limit(
    monkeypatch: pytest.MonkeyPatch, tmp_path, capsys
) -> None:
    monkeypatch.setattr(builtin, "BOUNDED_STEP_LIMIT", 500)
    # A two-state cycle earning a reward every other step: C<=k grows with k, forever.
    d = DTMC(
        sp.csr_array(np.array([[0.0, 1.0], [1.0, 0.0]])),
        [1.0, 0.0],
        {"done": [False, True]},
        {"r": [1.0, 0.0]},
    )
    assert check(d, ['R{"r"}=? [C<=500]'], backend="builtin") == [250.0]  # within the limit
    with pytest.raises(SolverError, match=r"C<=k with k = 501: the values still change after 500"):
        check(d, ['R{"r"}=? [C<=501]'], backend="builtin")
    files = prism_io.write_prism_explicit(d, tmp_path / "cycle")
    argv = ["mc", "--tra", str(files.tra), "--lab", str(files.lab), "--backend", "builtin"]
    argv += ["--srew", str(files.srew["r"]), "--prop", "R=? [C<=100000]"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "use --backend storm or a smaller bound" in err
