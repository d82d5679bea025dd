"""Property tests: the compiled monitor against the reference semantics, by brute force."""

from __future__ import annotations

import itertools
from collections import deque

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from helpers.strategies import formulas, traces
from ltlsafe.logic import Monitor, Verdict, compile, evaluate
from ltlsafe.logic.syntax import Atom, Finally, Formula, Globally, Implies, Not, Or

SETTINGS = settings(max_examples=250, deadline=None, suppress_health_check=list(HealthCheck))
ATOMS = ("a", "b")
LETTERS = [dict(zip(ATOMS, bits)) for bits in itertools.product([False, True], repeat=2)]


def expected(f: Formula, trace: list[dict]) -> Verdict:
    return Verdict.SATISFIED if evaluate(f, trace) else Verdict.VIOLATED


def batch_labels(batch: list[list[dict]], t: int) -> dict[str, np.ndarray]:
    names = batch[0][0].keys()
    return {k: np.array([tr[t][k] for tr in batch]) for k in names}


def online(m: Monitor, trace: list[dict]) -> tuple[list[np.ndarray], list[int], int]:
    """States, verdicts and total cost after each step of one trace."""
    state = m.reset(1)
    states, verdicts, total = [], [], 0
    for step in trace:
        state, v, c = m.step(state, {k: np.array([x]) for k, x in step.items()})
        states.append(state)
        verdicts.append(int(v[0]))
        total += int(c[0])
    return states, verdicts, total


@SETTINGS
@given(
    formulas(signals=("x",)),
    st.integers(1, 6).flatmap(
        lambda n: st.lists(traces(signals=("x",), min_size=n, max_size=n), min_size=1, max_size=4)
    ),
)
def test_monitor_equals_reference_semantics(f: Formula, batch: list[list[dict]]) -> None:
    for m in (compile(f), compile(f, split=False)):
        state = m.reset(len(batch))
        for t in range(len(batch[0])):
            state, _, _ = m.step(state, batch_labels(batch, t))
        finals = m.final(state, truncated=False).tolist()
        for tr, got in zip(batch, finals):
            assert got == expected(f, tr)
            assert m.check(tr) == got


@SETTINGS
@given(formulas(atoms=ATOMS, max_leaves=7), traces(atoms=ATOMS, max_size=5))
def test_online_verdicts_are_final_and_sound(f: Formula, trace: list[dict]) -> None:
    """Decided verdicts never change; VIOLATED/SATISFIED hold for every continuation."""
    for m in (compile(f), compile(f, split=False)):
        _, verdicts, _ = online(m, trace)
        for v0, v1 in itertools.pairwise(verdicts):
            assert v0 == Verdict.PENDING or v1 == v0
        last = verdicts[-1]
        if last == Verdict.PENDING:
            continue
        want = last == Verdict.SATISFIED
        for length in range(4):
            for ext in itertools.product(LETTERS, repeat=length):
                assert evaluate(f, trace + list(ext)) == want
        assert m.check(trace, truncated=True) == last


def shortest_word(m: Monitor, state: int, target: np.ndarray) -> list[int] | None:
    """Shortest letter word (≥ 0 letters) from ``state`` to a ``target`` state (one DFA)."""
    auto = m.automata[0]
    prev: dict[int, tuple[int, int] | None] = {state: None}
    todo = deque([state])
    while todo:
        s = todo.popleft()
        if target[s]:
            word: list[int] = []
            while prev[s] is not None:
                s, x = prev[s]  # type: ignore[misc]
                word.append(x)
            return word[::-1]
        for x, t in enumerate(auto.delta[s].tolist()):
            if t not in prev:
                prev[t] = (s, x)
                todo.append(t)
    return None


@SETTINGS
@given(formulas(atoms=ATOMS, max_leaves=7), traces(atoms=ATOMS, max_size=5))
def test_pending_is_genuine_without_splitting(f: Formula, trace: list[dict]) -> None:
    """With one automaton, PENDING means some continuation satisfies and some violates."""
    m = compile(f, split=False)
    states, verdicts, _ = online(m, trace)
    if verdicts[-1] != Verdict.PENDING:
        return
    auto = m.automata[0]
    q = int(states[-1][0, 0])
    names = [x.name for x in auto.letters]  # type: ignore[union-attr]
    for target, want in ((auto.accepting_end, True), (~auto.accepting_end, False)):
        word = shortest_word(m, q, target)
        assert word is not None
        ext = [
            {**{n: False for n in ATOMS}, **{n: bool((x >> j) & 1) for j, n in enumerate(names)}}
            for x in word
        ]
        assert evaluate(f, trace + ext) == want


@SETTINGS
@given(
    formulas(atoms=ATOMS, max_leaves=7),
    traces(atoms=ATOMS, max_size=6),
    st.sampled_from(["instances", "restart", "first"]),
)
def test_cost_is_positive_exactly_when_violated(f: Formula, trace: list[dict], mode: str) -> None:
    m = compile(f, counting=mode)
    states, _, total = online(m, trace)
    total += int(m.final_violations(states[-1])[0])
    assert (total >= 1) == (not evaluate(f, trace))


@SETTINGS
@given(
    st.integers(0, 3),
    st.sampled_from(["a", "b"]),
    traces(atoms=ATOMS, max_size=8),
)
def test_instance_count_is_exact_for_response_and_invariants(
    k: int, trigger: str, trace: list[dict]
) -> None:
    """Cost = number of steps i whose instance of ψ fails, for bounded response and invariants."""
    other = "b" if trigger == "a" else "a"
    for psi in (
        Implies(Atom(trigger), Finally(Atom(other), 0, k)),
        Or(Not(Atom("a")), Atom("b")),
        Not(Atom(trigger)),
    ):
        m = compile(Globally(psi))
        states, _, total = online(m, trace)
        total += int(m.final_violations(states[-1])[0])
        assert total == sum(not evaluate(psi, trace, i) for i in range(len(trace)))
