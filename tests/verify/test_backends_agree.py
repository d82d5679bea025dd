"""Storm and the built-in checker agree on random DTMCs, for every property form.

Also: the PRISM-language export parses in stormpy and gives the same values; infinite
expected rewards are reported as inf by both. The prism backend (real PRISM and a fake one)
is tested in ``test_prism_backend.py``.
"""

from __future__ import annotations

import math
import os
import tempfile

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import HealthCheck, given, settings

from helpers.chains import PROPERTIES, agree, random_dtmcs
from ltlsafe.verify import DTMC, check
from ltlsafe.verify.check.backends import storm as storm_backend
from ltlsafe.verify.model import prism_io

stormpy = pytest.importorskip("stormpy")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_dtmcs())
def test_storm_and_builtin_agree_on_random_dtmcs(dtmc):
    storm = check(dtmc, PROPERTIES, "storm")
    builtin = check(dtmc, PROPERTIES, "builtin")
    for prop, a, b in zip(PROPERTIES, storm, builtin):
        assert agree(a, b), f"{prop}: storm {a!r} vs builtin {b!r}"
        for v in (a, b):  # never a huge number standing for infinity, never below 0
            assert math.isinf(v) or 0 <= v < 1e15
            assert not prop.startswith("P") or v <= 1


def test_agree_on_a_larger_chain_with_the_iterative_solver():
    # 5000 states > DIRECT_SOLVE_MAX, so the builtin side uses BiCGSTAB here.
    rng = np.random.default_rng(7)
    n = 5000
    rows = np.repeat(np.arange(n), 3)
    cols = rng.integers(0, n, 3 * n)
    vals = rng.random(3 * n)
    done_col = np.full(n, n - 1)
    m = sp.csr_array(
        (
            np.concatenate([vals, np.full(n, 0.1)]),
            (np.concatenate([rows, np.arange(n)]), np.concatenate([cols, done_col])),
        ),
        shape=(n, n),
    ).tolil()
    m[n - 1, :] = 0
    m[n - 1, n - 1] = 1
    m = sp.csr_array(m)
    m = sp.csr_array(m.multiply(1.0 / m.sum(axis=1)[:, None]))
    done = np.arange(n) == n - 1
    d = DTMC(
        m, np.eye(n)[0], {"done": done, "a": rng.random(n) < 0.5}, {"steps": (~done).astype(float)}
    )
    props = ['R=? [F "done"]', 'P=? ["a" U "done"]', 'P=? [G !"done"]']
    for a, b in zip(check(d, props, "storm"), check(d, props, "builtin")):
        assert agree(a, b, 1e-8)


def test_infinite_expected_reward_is_inf_not_huge():
    # from state 0: half the time to "done", half the time to a trap that never ends
    m = np.array([[0, 0.5, 0.5], [0, 1, 0], [0, 0, 1]])
    d = DTMC(m, [1, 0, 0], {"done": [0, 1, 0]}, {"steps": [1, 0, 1]})
    for backend in ("storm", "builtin"):
        values = check(d, ['R=? [F "done"]', 'P=? [F "done"]'], backend)
        assert values[0] == math.inf
        assert values[1] == pytest.approx(0.5, rel=1e-9)


def test_zero_reward_trap_is_still_infinite():
    # PRISM semantics: infinite if the target is missed with positive probability, even
    # when the reward collected in the trap is zero.
    m = np.array([[0, 0.5, 0.5], [0, 1, 0], [0, 0, 1]])
    d = DTMC(m, [1, 0, 0], {"done": [0, 1, 0]}, {"r": [1, 0, 0]})
    assert (
        check(d, ['R=? [F "done"]'], "storm")
        == check(d, ['R=? [F "done"]'], "builtin")
        == [math.inf]
    )


def test_known_values():
    # geometric: leave state 0 with prob 0.25 per step -> expected 4 steps
    m = np.array([[0.75, 0.25], [0, 1]])
    d = DTMC(m, [1, 0], {"done": [0, 1]}, {"steps": [1, 0]})
    for backend in ("storm", "builtin"):
        steps, bounded, cum = check(
            d, ['R=? [F "done"]', 'P=? [F<=2 "done"]', "R=? [C<=2]"], backend
        )
        assert steps == pytest.approx(4.0, rel=1e-9)
        assert bounded == pytest.approx(1 - 0.75**2, rel=1e-12)
        assert cum == pytest.approx(1 + 0.75, rel=1e-12)  # rewards of steps 0 and 1


@settings(max_examples=15, deadline=None)
@given(random_dtmcs())
def test_prism_language_export_parses_in_stormpy_with_same_values(dtmc):
    # A .pm file holds a set of initial states, so non-uniform chains get a start state.
    p = dtmc.initial[dtmc.initial_states]
    d = dtmc if np.allclose(p, p[0]) else dtmc.with_start_state()
    props = ['P=? [F "done"]', 'P=? ["a" U<=3 "b"]', 'R{"steps"}=? [F "done"]', 'R{"r"}=? [C<=4]']
    with tempfile.TemporaryDirectory() as tmp:
        pm = os.path.join(tmp, "chain.pm")
        prism_io.write_prism_language(d, pm, os.path.join(tmp, "chain.props"), props)
        program = stormpy.parse_prism_program(pm)
    model = stormpy.build_model(program)  # no properties given: every label and reward kept
    assert model.nr_states == d.restrict_reachable().n_states
    env = storm_backend.environment()
    for prop in props:
        formula = stormpy.parse_properties(prop, program)[0]
        result = stormpy.model_checking(model, formula, environment=env)
        init = list(model.initial_states)
        from_text = [float(result.get_value(s)) for s in init]
        from_text_value = math.inf if math.isinf(max(from_text)) else sum(from_text) / len(init)
        assert agree(from_text_value, check(d, [prop], "storm")[0]), prop


def _paths_chain(n_paths: int, length: int, loop_back: bool) -> DTMC:
    """Disjoint paths from a shared start to "done" (trajectory chains look like this);
    with ``loop_back`` every path end returns to the start with probability 0.5."""
    n = 2 + n_paths * length  # 0 = start, 1 = done, then the paths
    edges = [(1, 1, 1.0)]
    for p in range(n_paths):
        first = 2 + p * length
        last = first + length - 1
        edges.append((0, first, 1.0 / n_paths))
        edges += [(first + k, first + k + 1, 1.0) for k in range(length - 1)]
        edges += [(last, 1, 0.5), (last, 0, 0.5)] if loop_back else [(last, 1, 1.0)]
    rows, cols, vals = zip(*edges)
    m = sp.csr_array((vals, (rows, cols)), shape=(n, n))
    done = np.arange(n) == 1
    return DTMC(m, np.eye(n)[0], {"done": done}, {"steps": (~done).astype(float)})


@pytest.mark.parametrize("loop_back", [False, True])
def test_long_paths_beyond_the_direct_size(loop_back):
    # 25 paths of 200 steps: 5002 states. Acyclic: the block-triangular direct solve;
    # with loops back to the start: one giant component, the iterative route.
    d = _paths_chain(25, 200, loop_back)
    expected = (1 + 200) * (2 if loop_back else 1)  # start + path, repeated geometrically
    for backend in ("storm", "builtin"):
        assert check(d, ['R=? [F "done"]'], backend)[0] == pytest.approx(expected, rel=1e-8)
