"""The monitor's fast paths give exactly what its batched reference path gives.

* ``Monitor.step_one`` (plain Python, one environment) against ``Monitor.step`` on a batch:
  new state, verdict, violations, margin, final verdict and open violations, step by step.
* The batched step over widened tables (``ltlsafe.logic.batched``) against the
  per-automaton batched step it replaces when the tables fit.
* ``Monitor.step`` at N = 1 (routed through ``step_one``) against the batch.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from helpers.strategies import formulas, traces
from ltlsafe.errors import LabelError, LtlsafeError
from ltlsafe.logic import Monitor, Verdict, compile
from ltlsafe.logic.scalar import MAX_STRAIGHT
from ltlsafe.logic.syntax import Formula

SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=list(HealthCheck))
SIGNALS = ("x", "y")


def batches() -> st.SearchStrategy[list[list[dict]]]:
    """2 to 5 traces of one length over atoms a, b, c and signals x, y."""
    return st.integers(1, 6).flatmap(
        lambda n: st.lists(traces(signals=SIGNALS, min_size=n, max_size=n), min_size=2, max_size=5)
    )


def labels_at(batch: list[list[dict]], t: int) -> dict[str, np.ndarray]:
    return {k: np.array([tr[t][k] for tr in batch]) for k in batch[0][0]}


def per_automaton(m: Monitor) -> Monitor:
    """The same monitor forced onto the per-automaton batched path."""
    local = copy.copy(m)
    local._global = None
    local.__dict__.pop("step", None)  # the generated step: back to the general method
    return local


def same_float(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def check_against_batch(m: Monitor, batch: list[list[dict]]) -> None:
    state = m.reset(len(batch))
    ones = [m.reset_one() for _ in batch]
    for t in range(len(batch[0])):
        labels = labels_at(batch, t)
        state, verdict, cost = m.step(state, labels)
        margins = m.margin(labels)
        for i, tr in enumerate(batch):
            ones[i], v, c = m.step_one(ones[i], tr[t])
            assert ones[i] == tuple(state[i].tolist())
            assert v == verdict[i] and c == cost[i]
            assert isinstance(v, int) and isinstance(c, int)
            assert m.verdict_one(ones[i]) == verdict[i]
            assert same_float(m.margin_one(tr[t]), float(margins[i]))
    for truncated in (False, True):
        finals = m.final(state, truncated=truncated)
        for i in range(len(batch)):
            assert m.final_one(ones[i], truncated=truncated) == finals[i]
    open_v = m.final_violations(state)
    for i in range(len(batch)):
        assert m.final_violations_one(ones[i]) == open_v[i]


@SETTINGS
@given(formulas(signals=SIGNALS, max_leaves=8), batches())
def test_generated_step_equals_the_general_step(f: Formula, batch: list[list[dict]]) -> None:
    m = compile(f)
    assert "step" in m.__dict__  # small formulas get the generated step
    s_gen, s_ref = m.reset(len(batch)), m.reset(len(batch))
    for t in range(len(batch[0])):
        labels = labels_at(batch, t)
        labels = {
            k: v.astype(bool) if v.dtype == np.bool_ else v.astype(float) for k, v in labels.items()
        }
        got, want = m.step(s_gen, labels), m._step_general(s_ref, labels)
        for a, b in zip(got, want):
            assert a.shape == b.shape and a.dtype == b.dtype and (a == b).all()
        s_gen, s_ref = got[0], want[0]


@SETTINGS
@given(formulas(signals=SIGNALS, max_leaves=8), batches())
def test_step_one_equals_the_batched_step(f: Formula, batch: list[list[dict]]) -> None:
    for m in (compile(f), compile(f, split=False), compile(f, counting="restart")):
        check_against_batch(m, batch)


@SETTINGS
@given(formulas(signals=SIGNALS, max_leaves=8), batches())
def test_widened_tables_equal_the_per_automaton_step(f: Formula, batch: list[list[dict]]) -> None:
    m = compile(f)
    assert m._global is not None  # small formulas always fit
    local = per_automaton(m)
    s_fast, s_ref = m.reset(len(batch)), local.reset(len(batch))
    for t in range(len(batch[0])):
        labels = labels_at(batch, t)
        s_fast, v_fast, c_fast = m.step(s_fast, labels)
        s_ref, v_ref, c_ref = local.step(s_ref, labels)
        assert s_fast.shape == s_ref.shape and s_fast.dtype == np.int32
        assert (s_fast == s_ref).all()
        assert v_fast.dtype == np.int8 and (v_fast == v_ref).all()
        assert c_fast.dtype == np.int32 and (c_fast == c_ref).all()


@SETTINGS
@given(formulas(signals=SIGNALS, max_leaves=8), traces(signals=SIGNALS, max_size=6))
def test_array_step_of_one_equals_the_batch(f: Formula, trace: list[dict]) -> None:
    m = compile(f)
    one, two = m.reset(1), m.reset(2)
    for step in trace:
        one, v1, c1 = m.step(one, {k: np.array([v]) for k, v in step.items()})
        two, v2, c2 = m.step(two, {k: np.array([v, v]) for k, v in step.items()})
        assert one.shape == (1, m.n_automata) and one.dtype == np.int32
        assert (one[0] == two[0]).all() and v1[0] == v2[0] and c1[0] == c2[0]
        assert v1.dtype == np.int8 and c1.dtype == np.int32
    assert m.check(trace) == Verdict(int(m.final(one, truncated=False)[0]))


def test_many_automata_use_the_loop_and_agree() -> None:
    k = MAX_STRAIGHT + 8
    text = " & ".join(
        f"G (a{i % 5} -> F<=2 b{i % 3})" if i % 2 else f"G !a{i % 5}" for i in range(k)
    )
    m = compile(text)
    assert m.n_automata == k
    rng = np.random.default_rng(1)
    names = [f"a{i}" for i in range(5)] + [f"b{i}" for i in range(3)]
    batch = [[{n: bool(rng.random() < 0.3) for n in names} for _ in range(7)] for _ in range(3)]
    check_against_batch(m, batch)


def test_long_arithmetic_is_evaluated_by_the_loop_and_agrees() -> None:
    m = compile("G (" + " + ".join(["x"] * 60) + " - y / 2 > 3)")
    batch = [[{"x": x, "y": y} for x, y in zip(xs, ys)] for xs, ys in (([0.05, 0.1], [0, 1]),)]
    batch.append([{"x": 0.5, "y": 0.0}, {"x": 0.0, "y": 0.0}])
    check_against_batch(m, batch)


def test_step_one_is_pure_and_reports_label_errors() -> None:
    m = compile("G (request -> F<=3 served) & G (d >= 0.5)")
    start = m.reset_one()
    assert start == tuple(m.reset(1)[0].tolist())
    new, v, c = m.step_one(start, {"request": True, "served": False, "d": 1})
    assert start == m.reset_one() and new != start and (v, c) == (0, 0)
    with pytest.raises(LabelError, match="'served'"):
        m.step_one(start, {"request": True, "d": 1.0})
    with pytest.raises(LtlsafeError, match="signal 'd' is 'far'"):
        m.step_one(start, {"request": True, "served": True, "d": "far"})
    assert m.step_one(start, {"request": 1, "served": 0, "d": np.float32(0.7), "zz": 3})[1] == 0


@pytest.mark.parametrize("text", ["G (d < 0.5)", "G !(d >= 0.5)", "F (d / e > 1)"])
def test_nan_in_a_signal_is_bad_input_on_every_path(text: str) -> None:
    from ltlsafe.logic import evaluate

    m = compile(text)
    nan = float("nan")
    trace = [{"d": 0.7, "e": 1.0}, {"d": nan, "e": 1.0}]
    for call in (
        lambda: m.step_one(m.reset_one(), trace[1]),
        lambda: m.margin_one(trace[1]),
        lambda: m.step(m.reset(3), {"d": np.array([0.1, nan, 0.2]), "e": np.ones(3)}),
        lambda: m.step(m.reset(1), {"d": np.array([nan]), "e": np.ones(1)}),
        lambda: m.margin({"d": np.array([0.1, nan]), "e": np.ones(2)}),
    ):
        with pytest.raises(LtlsafeError, match="signal 'd' is NaN"):
            call()
    for call in (lambda: m.check(trace), lambda: m.run(trace), lambda: evaluate(m.formula, trace)):
        with pytest.raises(LtlsafeError, match="signal 'd' is NaN at step 1"):
            call()
    # computed NaN (0/0) is not bad input: IEEE arithmetic, as documented
    assert compile("G (d / e > 1)").check([{"d": 0.0, "e": 0.0}]) == Verdict.VIOLATED


def test_monitors_pickle_without_their_generated_functions() -> None:
    import pickle

    m = compile("G !collision & G (request -> F<=2 served)")
    m.step_one(m.reset_one(), {"collision": False, "request": True, "served": False})
    back = pickle.loads(pickle.dumps(m))
    labels = {
        "collision": np.array([False, True]),
        "request": np.ones(2, bool),
        "served": np.zeros(2, bool),
    }
    for a, b in zip(back.step(back.reset(2), labels), m.step(m.reset(2), labels)):
        assert (a == b).all()
    one = {"collision": True, "request": False, "served": False}
    assert back.step_one(back.reset_one(), one)[1:] == (2, 1)
