"""Independent oracle: ltlf2dfa + MONA agree with our semantics and monitor on random traces.

Each corpus formula is exported with :func:`~ltlsafe.logic.export.to_ltlf2dfa`, translated
by ltlf2dfa into a MONA program, and compiled by MONA into a DFA. We run MONA ourselves on a
file in ``tmp_path`` (ltlf2dfa's ``to_dfa()`` writes a scratch file into its own package
folder, which parallel test runs would share) and read MONA's exact ternary guards; the
``to_dfa()`` DOT route is checked separately on one formula. MONA output is validated,
because ltlf2dfa returns a bogus automaton instead of raising when MONA is missing or fails.
Only non-empty traces are compared (the tools' empty-trace conventions differ).
"""

from __future__ import annotations

import itertools
import random
import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings

from helpers.strategies import formulas
from ltlsafe.logic import Formula, evaluate, parse
from ltlsafe.logic import compile as compile_monitor
from ltlsafe.logic.export import to_ltlf2dfa

pytest.importorskip("ltlf2dfa")
MONA = shutil.which("mona")
pytestmark = pytest.mark.skipif(
    MONA is None, reason="MONA is not installed (Debian package 'mona'); the oracle needs it"
)

CORPUS = [
    "G !a",
    "F a",
    "X a",
    "X[!] a",
    "X X X a",
    "X[!] X[!] true",
    "a U b",
    "a W b",
    "a R b",
    "a M b",
    "G (a -> F b)",
    "G (a -> X[!] b)",
    "G (a -> X b)",
    "F G a",
    "G F a",
    "F[2:4] a",
    "G[1:3] a",
    "F<=2 a & G<=2 b",
    "a U<=3 b",
    "a U<=0 b",
    "F[2:] a",
    "G[2:] a",
    "F[0:0] a | X false",
    "G[1:2] (a xor b)",
    "!F[1:3] (a & b)",
    "G (a -> F<=2 b)",
    "(a U b) U c",
    "a U (b R c)",
    "a xor b",
    "a <-> X b",
    "!(a U !b)",
    "G (a -> (b U c))",
    "F (a & X[!] X[!] b)",
    "(a W b) & F c",
    "G (a | b) -> F c",
    "(a M b) | (c W a)",
    "G (a -> X[!] (b W c))",
    "F false",
    "G true",
    "G !a & G (b -> X !c)",
]


@dataclass
class MonaDFA:
    """MONA's DFA: state 0 is its dummy start; ltlf2dfa's DOT starts after it, at state 1."""

    variables: list[str]
    accepting: set[int]
    transitions: dict[int, list[tuple[str, int]]]

    def step(self, q: int, letter: dict[str, bool]) -> int:
        for guard, target in self.transitions[q]:
            if all(
                g == "X" or letter[v] == (g == "1")
                for v, g in zip(self.variables, guard, strict=True)
            ):
                return target
        raise AssertionError(f"MONA DFA has no transition from state {q} on {letter}")

    def accepts(self, trace: list[dict[str, bool]]) -> bool:
        q = self.step(0, dict.fromkeys(self.variables, False))  # MONA's dummy first letter
        for letter in trace:
            q = self.step(q, letter)
        return q in self.accepting


def mona_dfa(text: str, workdir: Path, parser: object) -> MonaDFA:
    from ltlf2dfa.base import MonaProgram

    program = MonaProgram(parser(to_ltlf2dfa(parse(text))))  # type: ignore[operator]
    path = workdir / "formula.mona"
    path.write_text(program.mona_program())
    out = subprocess.run(
        [str(MONA), "-q", "-u", "-w", str(path)], capture_output=True, text=True, timeout=60
    ).stdout
    header = re.search(r"DFA for formula with free variables:(.*)", out)
    accepting = re.search(r"Accepting states:(.*)", out)
    # A missing header is the "bogus automaton" case: fail loudly rather than compare nonsense.
    assert header and accepting, f"MONA produced no DFA for {text!r}:\n{out[:500]}"
    transitions: dict[int, list[tuple[str, int]]] = {}
    for src, guard, dst in re.findall(r"State (\d+): ([01X]*) -> state (\d+)", out):
        transitions.setdefault(int(src), []).append((guard, int(dst)))
    return MonaDFA(
        variables=[v.lower() for v in header.group(1).split()],
        accepting={int(s) for s in accepting.group(1).split()},
        transitions=transitions,
    )


@pytest.fixture(scope="module")
def ltlf_parser() -> object:
    from ltlf2dfa.parser.ltlf import LTLfParser

    return LTLfParser()


def random_traces(atoms: list[str], seed: int) -> list[list[dict[str, bool]]]:
    rng = random.Random(seed)
    traces = [
        [dict(zip(atoms, bits, strict=True))]
        for bits in itertools.product([False, True], repeat=len(atoms))
    ]  # every one-step trace: the last-step conventions (X vs X[!]) live there
    for _ in range(80):
        length = rng.randint(1, 8)
        traces.append([{a: rng.random() < 0.5 for a in atoms} for _ in range(length)])
    return traces


def test_corpus_is_large_enough() -> None:
    assert len(CORPUS) >= 30
    assert len(set(CORPUS)) == len(CORPUS)


@pytest.mark.parametrize("text", CORPUS)
def test_same_verdicts_as_ltlf2dfa_and_mona(text: str, tmp_path: Path, ltlf_parser: object) -> None:
    dfa = mona_dfa(text, tmp_path, ltlf_parser)
    monitor = compile_monitor(text)
    formula = parse(text)
    atoms = ["a", "b", "c"]
    disagreements = []
    for trace in random_traces(atoms, seed=CORPUS.index(text)):
        expected = dfa.accepts(trace)
        ours = evaluate(formula, trace)
        verdict = monitor.check(trace)
        if ours != expected or (verdict.name == "SATISFIED") != expected:
            disagreements.append((trace, expected, ours, verdict.name))
    assert not disagreements, f"{text}: first disagreement {disagreements[0]}"


def test_mona_dfa_sanity(tmp_path: Path, ltlf_parser: object) -> None:
    # Guard against a silently wrong reading of MONA's output: known answers.
    dfa = mona_dfa("X[!] a", tmp_path, ltlf_parser)
    assert dfa.accepts([{"a": False}, {"a": True}])
    assert not dfa.accepts([{"a": True}])
    weak = mona_dfa("X a", tmp_path, ltlf_parser)
    assert weak.accepts([{"a": False}])


def test_ltlf2dfa_dot_route_is_not_bogus(ltlf_parser: object) -> None:
    # The documented API: to_dfa() returns DOT. With MONA missing it would return an automaton
    # without accepting states; check that a satisfiable formula has some.
    dot = ltlf_parser(to_ltlf2dfa(parse("a U b"))).to_dfa()  # type: ignore[operator]
    accepting = re.search(r"node \[shape = doublecircle\];([^;\n]*)", dot)
    assert accepting and accepting.group(1).strip(), dot
    assert re.search(r'-> \d+ \[label="b"\]', dot), dot


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(formula=formulas(("a", "b"), max_bound=2, max_leaves=5))
def test_random_formulas_agree_with_mona(
    formula: Formula, tmp_path: Path, ltlf_parser: object
) -> None:
    dfa = mona_dfa(str(formula), tmp_path, ltlf_parser)
    for trace in random_traces(["a", "b"], seed=0)[:40]:
        assert evaluate(formula, trace) == dfa.accepts(trace), (str(formula), trace)
