"""The progression compiler: splitting, guards, tables, and minimality (checked independently)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from helpers.strategies import formulas
from ltlsafe.errors import ConfigError, LtlsafeError
from ltlsafe.logic.automaton import (
    MAX_LETTERS,
    Automaton,
    compile_automata,
    conjuncts,
    formula_letters,
)
from ltlsafe.logic.syntax import (
    And,
    Atom,
    Finally,
    Globally,
    Implies,
    Next,
    Not,
    Num,
    Or,
    Predicate,
    Signal,
)

a, b = Atom("a"), Atom("b")


def response(r: str, s: str, k: int | None = None) -> Globally:
    return Globally(Implies(Atom(r), Finally(Atom(s), 0, k) if k is not None else Next(Atom(s))))


def distinguishable_pairs(auto: Automaton) -> set[tuple[int, int]]:
    """Myhill–Nerode table filling in plain Python (independent of the Moore code)."""
    q = auto.n_states
    n_let = auto.delta.shape[1]
    delta, out, acc = auto.delta.tolist(), auto.out.tolist(), auto.accepting_end.tolist()
    opens = auto.open_violations.tolist()

    def label(s: int) -> tuple[object, ...]:
        return (s == auto.initial, acc[s], opens[s], tuple(out[s]))

    marked = {(p, r) for p in range(q) for r in range(p + 1, q) if label(p) != label(r)}
    changed = True
    while changed:
        changed = False
        for p in range(q):
            for r in range(p + 1, q):
                if (p, r) in marked:
                    continue
                for x in range(n_let):
                    s, t = sorted((delta[p][x], delta[r][x]))
                    if s != t and (s, t) in marked:
                        marked.add((p, r))
                        changed = True
                        break
    return marked


def reachable(auto: Automaton) -> set[int]:
    seen = {auto.initial}
    todo = [auto.initial]
    while todo:
        s = todo.pop()
        for t in auto.delta[s].tolist():
            if t not in seen:
                seen.add(t)
                todo.append(t)
    return seen


def test_conjunction_splitting() -> None:
    f = And(Globally(Not(Atom("collision"))), And(Finally(Atom("goal")), response("r", "s")))
    assert len(conjuncts(f)) == 3
    autos = compile_automata(f)
    assert len(autos) == 3
    assert [x.formula for x in autos] == conjuncts(f)
    assert len(compile_automata(f, split=False)) == 1


def test_six_response_clauses_split_into_small_automata() -> None:
    clauses = [response(f"r{i}", f"s{i}") for i in range(6)]
    f = clauses[0]
    for c in clauses[1:]:
        f = And(f, c)
    autos = compile_automata(f)
    assert len(autos) == 6
    assert all(x.n_states <= 5 for x in autos)
    assert all(len(x.letters) == 2 for x in autos)


def test_letters_are_atoms_then_predicates() -> None:
    p = Predicate(">=", Signal("min_dist"), Num(0.5))
    f = Globally(Or(And(Atom("z"), p), Atom("a")))
    assert formula_letters(f) == (Atom("a"), Atom("z"), p)
    (auto,) = compile_automata(f)
    assert auto.letters == (Atom("a"), Atom("z"), p)
    assert auto.delta.shape == (auto.n_states, 8)
    assert auto.delta.dtype == np.int32 and auto.out.dtype == np.int32


def test_size_guard_names_the_size() -> None:
    with pytest.raises(LtlsafeError, match=r"exceeds 10 states \(reached 11") as err:
        compile_automata(Finally(a, 0, 30), max_states=10)
    assert "split" in str(err.value)


def test_letter_guard() -> None:
    big = Atom("x0")
    for i in range(1, MAX_LETTERS + 1):
        big = Or(big, Atom(f"x{i}"))
    with pytest.raises(LtlsafeError, match=f"reads {MAX_LETTERS + 1} atoms/predicates"):
        compile_automata(Globally(big))
    # the same atoms spread over conjuncts are fine
    spread = Globally(Atom("x0"))
    for i in range(1, MAX_LETTERS + 1):
        spread = And(spread, Globally(Atom(f"x{i}")))
    assert len(compile_automata(spread)) == MAX_LETTERS + 1


def test_bad_bounds_and_options() -> None:
    with pytest.raises(LtlsafeError, match="bad bounds"):
        compile_automata(Finally(a, 5, 2))
    with pytest.raises(ConfigError, match="counting"):
        compile_automata(a, counting="sometimes")
    with pytest.raises(ConfigError, match="max_states"):
        compile_automata(a, max_states=1)


def test_verdict_tables_of_small_formulas() -> None:
    (fg,) = compile_automata(Finally(Atom("goal")))
    # after "goal": certain; otherwise pending; the initial state is neither
    after_goal = fg.delta[fg.initial, 1]
    after_not = fg.delta[fg.initial, 0]
    assert fg.certain[after_goal] and fg.accepting_end[after_goal]
    assert not fg.doomed[after_not] and not fg.certain[after_not]
    assert not fg.accepting_end[fg.initial]
    (gc,) = compile_automata(Globally(Not(Atom("collision"))))
    hit = gc.delta[gc.initial, 1]
    assert gc.doomed[hit] and gc.out[gc.initial, 1] == 1 and gc.out[gc.initial, 0] == 0
    assert gc.n_states == 3


def test_response_counting_modes() -> None:
    f = response("r", "s", 2)
    (inst,) = compile_automata(f)
    (rest,) = compile_automata(f, counting="restart")
    (first,) = compile_automata(f, counting="first")
    assert (inst.counting, rest.counting, first.counting) == ("instances", "restart", "first")
    assert inst.n_states > rest.n_states
    # too large for instances: falls back to restart, still exact in verdicts
    (fallback,) = compile_automata(response("r", "s", 14), max_states=500)
    assert fallback.counting == "restart"


@settings(max_examples=120, deadline=None, suppress_health_check=list(HealthCheck))
@given(formulas(atoms=("a", "b"), max_bound=2, max_leaves=6))
def test_automata_are_minimal_and_reachable(f) -> None:
    for auto in compile_automata(f, split=False) + compile_automata(f):
        q = auto.n_states
        assert reachable(auto) == set(range(q))
        assert len(distinguishable_pairs(auto)) == q * (q - 1) // 2
        # verdict tables are consistent with acceptance
        assert not (auto.doomed & auto.certain).any()
        post = np.arange(q) != auto.initial
        assert not (auto.doomed & auto.accepting_end & post).any()
        assert (auto.accepting_end[auto.certain & post]).all()


def test_huge_window_start_fails_fast() -> None:
    with pytest.raises(LtlsafeError, match="starts 1000000000 steps ahead"):
        compile_automata(Finally(a, 10**9, 10**9 + 1))
