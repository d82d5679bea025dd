"""Storm and the built-in checker agree on random DTMCs, for every property form.

Also: the PRISM-language export parses in stormpy and gives the same values; infinite
expected rewards are reported as inf by both; the prism backend's command line and result
parser, run against a fake ``prism`` script (PRISM itself is not installed here, so this
tests our side of the interface, not PRISM's numerics).
"""

from __future__ import annotations

import math
import os
import stat
import tempfile

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ltlsafe.verify import DTMC, available_backends, check, prism_files
from ltlsafe.verify.backends import prism as prism_backend
from ltlsafe.verify.backends import storm as storm_backend
from ltlsafe.verify.backends.prism import PrismError, PrismNotAvailable, parse_results

stormpy = pytest.importorskip("stormpy")

PROPERTIES = [
    'P=? [F "done"]',
    'P=? [F "a"]',
    'P=? [G !"b"]',
    'P=? [G "a" | "done"]',
    'P=? ["a" U "done"]',
    'P=? [!"b" U "done" | "a"]',
    'P=? [F<=0 "done"]',
    'P=? [F<=4 "done"]',
    'P=? [G<=3 "a"]',
    'P=? ["a" U<=5 "b"]',
    'P=? [X "b"]',
    'R{"steps"}=? [F "done"]',
    'R{"r"}=? [F "done" | "a"]',
    'R{"r"}=? [F "b"]',
    'R{"r"}=? [C<=0]',
    'R{"r"}=? [C<=6]',
    'R{"steps"}=? [C<=3]',
]


def agree(a: float, b: float, rel: float = 1e-6) -> bool:
    if math.isinf(a) or math.isinf(b):
        return a == b
    # Both solvers stop at ~1e-10 (Storm: relative; builtin: residual), so values near 0
    # (a probability of 2.5e-6 was seen) need an absolute floor of that size.
    return abs(a - b) <= rel * max(abs(a), abs(b)) + 1e-10


@st.composite
def random_dtmcs(draw) -> DTMC:
    """Random sparse chains: a few absorbing targets, random labels and rewards."""
    n = draw(st.integers(2, 25))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n_absorbing = draw(st.integers(1, max(1, n // 4)))
    density = draw(st.floats(0.05, 0.5))
    matrix = rng.random((n, n)) * (rng.random((n, n)) < density)
    absorbing = rng.choice(n, size=n_absorbing, replace=False)
    matrix[absorbing] = 0.0
    matrix[absorbing, absorbing] = 1.0
    empty = matrix.sum(axis=1) == 0
    matrix[empty, rng.integers(0, n, size=int(empty.sum()))] = 1.0
    matrix /= matrix.sum(axis=1, keepdims=True)
    done = np.zeros(n, bool)
    done[absorbing[: max(1, n_absorbing - draw(st.integers(0, 1)))]] = True
    initial = np.zeros(n)
    k = draw(st.integers(1, min(3, n)))
    initial[rng.choice(n, size=k, replace=False)] = rng.random(k) + 0.1
    initial /= initial.sum()
    steps = np.where(done, 0.0, 1.0)
    r = rng.random(n) * (rng.random(n) < 0.7) * 10
    return DTMC(
        sp.csr_array(matrix),
        initial,
        {"done": done, "a": rng.random(n) < 0.4, "b": rng.random(n) < 0.3},
        {"steps": steps, "r": r},
    )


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
        prism_files.write_prism_language(d, pm, os.path.join(tmp, "chain.props"), props)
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


# ---------------------------------------------------------------------- prism (fake)
FAKE_PRISM = """#!/bin/sh
# A stand-in for PRISM: records its arguments and prints canned results.
echo "$@" > "{log}"
cat <<'OUT'
PRISM
=====
Model checking: P=? [ F "done" ]
Result: 0.25 (exact floating point)

Model checking: R{{1}}=? [ F "done" ]
Result: Infinity

Model checking: filter(avg, ...)
Result: 1.5E-7
OUT
"""


@pytest.fixture
def fake_prism(tmp_path, monkeypatch):
    log = tmp_path / "args.txt"
    exe = tmp_path / "bin" / "prism"
    exe.parent.mkdir()
    exe.write_text(FAKE_PRISM.format(log=log))
    exe.chmod(exe.stat().st_mode | stat.S_IEXEC)
    monkeypatch.delenv("LTLSAFE_PRISM", raising=False)
    monkeypatch.setenv("PATH", f"{exe.parent}{os.pathsep}{os.environ['PATH']}")
    return log


def test_prism_backend_runs_prism_and_parses_results(fake_prism):
    m = np.array([[0.5, 0.5], [0, 1]])
    d = DTMC(m, [1, 0], {"done": [0, 1]}, {"steps": [1, 0]})
    assert "prism" in available_backends()
    values = check(d, ['P=? [F "done"]', 'R=? [F "done"]', 'P=? [G !"done"]'], "prism")
    assert values == [0.25, math.inf, 1.5e-7]  # the canned numbers, not PRISM's maths
    args = fake_prism.read_text().split()
    assert args[0] == "-importtrans" and args[1].endswith("model.tra")
    assert "-importlabels" in args and "-importstaterewards" in args and "-dtmc" in args
    assert args[-4:] == ["-ex", "-gs", "-epsilon", "1e-10"]
    assert args[args.index("-dtmc") + 1].endswith("model.props")


def test_prism_property_text_uses_reward_index_and_init_filter():
    from ltlsafe.verify.backends.prism import prism_property
    from ltlsafe.verify.properties import resolve

    prop = resolve('R{"battery"}=? [C<=5]', [], ["steps", "battery"])
    assert prism_property(prop, {"steps": 1, "battery": 2}, False) == "R{2}=? [ C<=5 ]"
    p = resolve('P=? [F "done"]', ["done"], [])
    assert prism_property(p, {}, True) == 'filter(avg, P=? [ F "done" ], "init")'


def test_prism_result_parser_errors():
    with pytest.raises(PrismError, match="expected 2"):
        parse_results("Result: 0.5\n", 2)
    with pytest.raises(PrismError, match="Syntax error"):
        parse_results("Error: Syntax error (line 1).\n", 1)
    assert parse_results("Result: 1/3 (exact)\nResult: 2\n", 2) == [pytest.approx(1 / 3), 2.0]


def test_prism_absent_is_a_clean_error(tmp_path, monkeypatch):
    monkeypatch.delenv("LTLSAFE_PRISM", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))
    assert not prism_backend.is_available()
    d = DTMC(np.eye(1), [1.0])
    with pytest.raises(PrismNotAvailable, match="PRISM is not installed \\(no `prism` on PATH\\)"):
        check(d, ["P=? [F true]"], "prism")


@settings(max_examples=30, deadline=None)
@given(random_dtmcs())
def test_start_state_rewrite_keeps_every_value(dtmc):
    # The prism backend's route for a non-uniform initial distribution, checked with the
    # builtin solver: chain + start state + rewritten properties == original values.
    from ltlsafe.verify.backends.prism import START_LABEL
    from ltlsafe.verify.check import resolve_all
    from ltlsafe.verify.properties import from_start_state

    props = [p for p in PROPERTIES if "X" not in p]
    shifted = dtmc.with_start_state()
    shifted.labels[START_LABEL] = np.arange(shifted.n_states) == 0
    rewritten = [from_start_state(p, START_LABEL) for p in resolve_all(dtmc, props)]
    for prop, a, b in zip(
        props, check(dtmc, props, "builtin"), check(shifted, rewritten, "builtin")
    ):
        assert agree(a, b, 1e-9), prop


def test_prism_backend_non_uniform_initial_uses_a_start_state(fake_prism, monkeypatch):
    captured = {}
    real_run = prism_backend.subprocess.run

    def spy(cmd, **kwargs):
        props = cmd[cmd.index("-dtmc") + 1]
        with open(props) as f:
            captured["props"] = f.read()
        with open(cmd[cmd.index("-importlabels") + 1]) as f:
            captured["lab"] = f.read()
        return real_run(cmd, **kwargs)

    monkeypatch.setattr(prism_backend.subprocess, "run", spy)
    m = np.array([[0.5, 0.5, 0], [0, 0, 1], [0, 0, 1]])
    d = DTMC(m, [0.3, 0.7, 0], {"done": [0, 0, 1]}, {"steps": [1, 1, 0]})
    check(d, ['P=? [F "done"]', 'R=? [F "done"]', 'P=? [G<=2 !"done"]'], "prism")
    lines = captured["props"].splitlines()
    assert lines[0] == 'P=? [ (true | "ltlsafe_start") U ("done" & !"ltlsafe_start") ]'
    assert lines[1] == 'R{1}=? [ F ("done" & !"ltlsafe_start") ]'
    assert lines[2] == 'P=? [ G<=3 (!"done" | "ltlsafe_start") ]'
    assert captured["lab"].splitlines()[:2] == ['0="init" 1="done" 2="ltlsafe_start"', "0: 0 2"]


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
