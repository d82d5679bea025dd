"""Parser: precedence and associativity hand cases, atoms vs signals, and the round trip."""

from __future__ import annotations

import pickle
import re
from pathlib import Path

import pytest
from hypothesis import given, settings

from helpers.strategies import formulas
from ltlsafe.logic.export import to_spot
from ltlsafe.logic.parser import LTLSyntaxError, parse
from ltlsafe.logic.syntax import (
    FALSE,
    TRUE,
    And,
    Arith,
    Atom,
    Finally,
    Globally,
    Iff,
    Implies,
    Neg,
    Next,
    Not,
    Num,
    Or,
    Predicate,
    Release,
    Signal,
    StrongRelease,
    Until,
    WeakUntil,
    Xor,
)

a, b, c, d = Atom("a"), Atom("b"), Atom("c"), Atom("d")
x, y = Signal("x"), Signal("y")

PRECEDENCE = [
    ("F a & b", And(Finally(a), b)),
    ("G a | b", Or(Globally(a), b)),
    ("X a U b", Until(Next(a), b)),
    ("a U b W c", Until(a, WeakUntil(b, c))),
    ("a R b M c", Release(a, StrongRelease(b, c))),
    ("a -> b -> c", Implies(a, Implies(b, c))),
    ("a <-> b -> c", Iff(a, Implies(b, c))),
    ("a => b <=> c", Implies(a, Iff(b, c))),
    ("!a U b", Until(Not(a), b)),
    ("~a", Not(a)),
    ("a & b & c", And(And(a, b), c)),
    ("a | b | c", Or(Or(a, b), c)),
    ("a || b && c", Or(a, And(b, c))),
    ("a | b xor c & d", Or(a, Xor(b, And(c, d)))),
    ("a ^ b xor c", Xor(Xor(a, b), c)),
    ("a & b U c", And(a, Until(b, c))),
    ("a U b & c", And(Until(a, b), c)),
    ("a -> b | c", Implies(a, Or(b, c))),
    ("(a -> b) -> c", Implies(Implies(a, b), c)),
    ("G F a", Globally(Finally(a))),
    ("!F !a", Not(Finally(Not(a)))),
    ("X[!] a", Next(a, strong=True)),
    ("X a", Next(a)),
    ("X[!] X a", Next(Next(a), strong=True)),
    ("X[2] a", Next(Next(a))),
    ("G<=3 a", Globally(a, 0, 3)),
    ("F<=3 a", Finally(a, 0, 3)),
    ("F>=2 a", Finally(a, 2, None)),
    ("F[2:5] a", Finally(a, 2, 5)),
    ("G[1..4] a", Globally(a, 1, 4)),
    ("F[2,5] a", Finally(a, 2, 5)),
    ("F[3:] a", Finally(a, 3, None)),
    ("a U<=2 b", Until(a, b, 2)),
    ("a U <= 2 b U c", Until(a, Until(b, c), 2)),
    ("true & false", And(TRUE, FALSE)),
    ("1 | 0", Or(TRUE, FALSE)),
    ("a -> 0", Implies(a, FALSE)),
    ('"U" & "a b"', And(Atom("U"), Atom("a b"))),
    ('"true"', Atom("true")),
    ('"say \\"hi\\""', Atom('say "hi"')),
    ("Fa", Atom("Fa")),  # no Spot-style splitting of GFa: a name is a name
    ("((a))", a),
]


@pytest.mark.parametrize(("text", "expected"), PRECEDENCE)
def test_precedence_and_associativity(text: str, expected: object) -> None:
    assert parse(text) == expected


PREDICATES = [
    ("G (min_dist >= 0.5)", Globally(Predicate(">=", Signal("min_dist"), Num(0.5)))),
    ("G min_dist >= 0.5", Globally(Predicate(">=", Signal("min_dist"), Num(0.5)))),
    (
        "battery_0 - battery_1 < 0.3",
        Predicate("<", Arith("-", Signal("battery_0"), Signal("battery_1")), Num(0.3)),
    ),
    ("(x + 1) > 2", Predicate(">", Arith("+", x, Num(1)), Num(2))),
    ("((x + 1) > 2)", Predicate(">", Arith("+", x, Num(1)), Num(2))),
    ("(x) < (y)", Predicate("<", x, y)),
    ("x + y * 2 == 1", Predicate("==", Arith("+", x, Arith("*", y, Num(2))), Num(1))),
    ("x - y - 1 != 0", Predicate("!=", Arith("-", Arith("-", x, y), Num(1)), Num(0))),
    ("x = 1", Predicate("==", x, Num(1))),
    ("x > -0.5", Predicate(">", x, Num(-0.5))),
    ("-x <= 1e-3", Predicate("<=", Neg(x), Num(0.001))),
    ("-(x) < .5", Predicate("<", Neg(x), Num(0.5))),
    ("x / 2 >= 1.5E2", Predicate(">=", Arith("/", x, Num(2)), Num(150.0))),
    ('"min dist" > 0', Predicate(">", Signal("min dist"), Num(0))),
    ("!x > 2", Not(Predicate(">", x, Num(2)))),
    ("F -x > 2", Finally(Predicate(">", Neg(x), Num(2)))),
    ("a & x > 1 | b", Or(And(a, Predicate(">", x, Num(1))), b)),
    ("x->0", Implies(Atom("x"), FALSE)),  # `->` is one token: not `x - > 0`
    ("x<->y", Iff(Atom("x"), Atom("y"))),
    (
        "G !collision & G (min_dist >= 0.5)",
        And(
            Globally(Not(Atom("collision"))),
            Globally(Predicate(">=", Signal("min_dist"), Num(0.5))),
        ),
    ),
]


@pytest.mark.parametrize(("text", "expected"), PREDICATES)
def test_predicates_bind_tighter_than_logic(text: str, expected: object) -> None:
    assert parse(text) == expected


def test_name_is_atom_unless_compared() -> None:
    assert parse("speed") == Atom("speed")
    assert parse("speed > 3") == Predicate(">", Signal("speed"), Num(3))


def test_str_is_canonical_spot_text() -> None:
    f = parse("G(request->F<=10 served)&G min_dist>=0.5")
    assert str(f) == "G (request -> F[0:10] served) & G (min_dist >= 0.5)"
    assert str(Num(2.0)) == "2"
    assert str(Arith("-", x, Arith("-", y, Num(1)))) == "x - (y - 1)"


@pytest.mark.parametrize(
    ("f", "text"),
    [
        (And(a, And(b, c)), "a & (b & c)"),
        (Until(Until(a, b), c), "(a U b) U c"),
        (Implies(Implies(a, b), c), "(a -> b) -> c"),
        (Not(And(a, b)), "!(a & b)"),
        (Finally(Predicate(">", x, Num(1))), "F (x > 1)"),
        (Until(a, b, 4), "a U<=4 b"),
        (Globally(a, 2, None), "G[2:] a"),
        (Next(a, strong=True), "X[!] a"),
        (Predicate("<", Neg(Num(2)), x), "-(2) < x"),
        (Predicate("<", Num(-2), x), "-2 < x"),
        (Predicate("<", x, Num(1e20)), "x < 1e+20"),
        (Atom("G"), '"G"'),
        (Atom("has space"), '"has space"'),
    ],
)
def test_printer_parenthesises_only_where_needed(f: object, text: str) -> None:
    assert to_spot(f) == text  # type: ignore[arg-type]
    assert parse(text) == f


@settings(max_examples=400, deadline=None)
@given(formulas(("a", "b", "c", "U", "x y"), signals=("x", "battery_0")))
def test_round_trip(f: object) -> None:
    text = to_spot(f)  # type: ignore[arg-type]
    assert parse(text) == f, text
    assert str(f) == text


@settings(max_examples=100, deadline=None)
@given(formulas(("a", "b")))
def test_canonical_text_is_a_fixed_point(f: object) -> None:
    text = str(f)
    assert str(parse(text)) == text


def test_long_conjunctions_print_without_deep_recursion() -> None:
    text = " & ".join(f"a{i}" for i in range(3000))
    assert str(parse(text)) == text


def test_syntax_error_survives_pickling() -> None:
    with pytest.raises(LTLSyntaxError) as info:
        parse("a & (b")
    clone = pickle.loads(pickle.dumps(info.value))
    assert (clone.position, clone.text, clone.kind) == (4, "a & (b", "unbalanced")
    assert str(clone) == str(info.value)


def test_non_string_input_is_a_type_error() -> None:
    with pytest.raises(TypeError, match="str"):
        parse(3)  # type: ignore[arg-type]


def _doc_examples() -> list[tuple[str, str]]:
    doc = (Path(__file__).resolve().parents[2] / "docs" / "logic.md").read_text()
    block = doc.split("<!-- precedence-examples -->")[1].split("<!-- /precedence-examples -->")[0]
    rows = re.findall(r"^\| `(.+?)` \| `(.+?)` \|$", block, flags=re.MULTILINE)
    return [(w.replace("\\|", "|"), m.replace("\\|", "|")) for w, m in rows]


def test_docs_precedence_table_is_true() -> None:
    examples = _doc_examples()
    assert len(examples) >= 15
    for written, meaning in examples:
        assert parse(written) == parse(meaning), (written, meaning)
