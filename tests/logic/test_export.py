"""Exports: PRISM/Storm text parses in stormpy; ltlf2dfa text parses in ltlf2dfa; refusals."""

from __future__ import annotations

import pytest
from hypothesis import given, settings

from helpers.strategies import formulas
from ltlsafe.errors import LtlsafeError
from ltlsafe.logic.export import ExportError, to_ltlf2dfa, to_prism, to_spot
from ltlsafe.logic.parser import parse
from ltlsafe.logic.syntax import Atom, Next, Num, Predicate, Signal

PROGRAM = """dtmc
module m
  x : [0..10] init 0;
  [] true -> 0.5:(x'=min(x+1,10)) + 0.5:(x'=max(x-1,0));
endmodule
label "a" = x=0;
label "b" = x>2;
label "c" = x<5;
"""


@pytest.fixture(scope="module")
def prism_program(tmp_path_factory: pytest.TempPathFactory) -> object:
    stormpy = pytest.importorskip("stormpy")
    path = tmp_path_factory.mktemp("prism") / "m.pm"
    path.write_text(PROGRAM)
    return stormpy.parse_prism_program(str(path))


@pytest.mark.parametrize(
    ("text", "prism"),
    [
        ("G !collision", '(G (!"collision"))'),
        ("F a & b", '((F "a") & "b")'),
        ("a -> b", '((!"a") | "b")'),
        ("a <-> b", '(("a" & "b") | ((!"a") & (!"b")))'),
        ("a xor b", '(("a" & (!"b")) | ((!"a") & "b"))'),
        ("a W b", '(!((!"b") U ((!"a") & (!"b"))))'),
        ("a R b", '(!((!"a") U (!"b")))'),
        ("a M b", '("b" U ("a" & "b"))'),
        ("F<=3 a", '(F<=3 "a")'),
        ("F[2:5] a", '(F[2,5] "a")'),
        ("F[2:] a", '(F>=2 "a")'),
        ("G<=3 a", '(!(F<=3 (!"a")))'),
        ("G[2:5] a", '(!(F[2,5] (!"a")))'),
        ("a U<=2 b", '("a" U<=2 "b")'),
        ("X a", '(X "a")'),
        ("G (min_dist >= 0.5)", "(G (min_dist >= 0.5))"),
        ("x == 1 | x != -2", "((x = 1) | (x != (-2)))"),
        ("-x * 2 < 1e-3", "(((-x) * 2) < 0.001)"),
    ],
)
def test_prism_rewrites(text: str, prism: str) -> None:
    assert to_prism(parse(text)) == prism


def test_prism_refuses_strong_next_with_reason() -> None:
    with pytest.raises(ExportError, match=r"X\[!\].*infinite") as info:
        to_prism(parse("G (a -> X[!] b)"))
    assert isinstance(info.value, LtlsafeError)


@pytest.mark.parametrize(
    ("f", "fragment"),
    [
        (Atom("has space"), "not a PRISM identifier"),
        (Predicate(">", Signal("min"), Num(1)), "PRISM keyword"),
        (Predicate(">", Signal("x"), Num(float("inf"))), "no PRISM literal"),
    ],
)
def test_prism_refuses_unrepresentable_names(f: object, fragment: str) -> None:
    with pytest.raises(ExportError, match=fragment):
        to_prism(f)  # type: ignore[arg-type]


@settings(max_examples=150, deadline=None)
@given(formulas(("a", "b", "c"), signals=("x",), strong_next=False, max_leaves=6))
def test_storm_parses_every_prism_export(prism_program: object, f: object) -> None:
    import stormpy

    text = "P=? [ " + to_prism(f) + " ]"  # type: ignore[arg-type]
    properties = stormpy.parse_properties(text, prism_program)
    assert len(properties) == 1, text


# ---------------------------------------------------------------- ltlf2dfa syntax


@pytest.mark.parametrize(
    ("text", "ltlf"),
    [
        ("X a", "(WX a)"),
        ("X[!] a", "(X a)"),
        ("F[0:2] a", "(a | (X (a | (X a))))"),
        ("F[1:2] a", "(X (a | (X a)))"),
        ("G[0:2] a", "(a & (WX (a & (WX a))))"),
        ("G[2:] a", "(WX (WX (G a)))"),
        ("F[1:] a", "(X (F a))"),
        ("a U<=1 b", "(b | (a & (X b)))"),
        ("a U<=0 b", "b"),
        ("a W b", "((a U b) | (G a))"),
        ("a R b", "(!((!a) U (!b)))"),
        ("a M b", "(b U (a & b))"),
        ("a -> b <-> c", "(a -> (b <-> c))"),
        ("true | !false", "(true | (!false))"),
    ],
)
def test_ltlf2dfa_expansions(text: str, ltlf: str) -> None:
    assert to_ltlf2dfa(parse(text)) == ltlf


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("G (x > 1)", "numeric predicate"),
        ("Collision", "cannot be written for ltlf2dfa"),
        ('"last"', "cannot be written for ltlf2dfa"),
    ],
)
def test_ltlf2dfa_refusals(text: str, fragment: str) -> None:
    with pytest.raises(ExportError, match=fragment):
        to_ltlf2dfa(parse(text))


@pytest.fixture(scope="module")
def ltlf_parser() -> object:
    module = pytest.importorskip("ltlf2dfa.parser.ltlf")
    return module.LTLfParser()  # building the lark grammar is slow: once per module


@settings(max_examples=100, deadline=None)
@given(formulas(("a", "b", "c"), max_leaves=6))
def test_ltlf2dfa_parses_every_export(ltlf_parser: object, f: object) -> None:
    parsed = ltlf_parser(to_ltlf2dfa(f))  # type: ignore[arg-type,operator]
    assert {str(s) for s in parsed.find_labels()} <= {"a", "b", "c"}


def test_spot_export_of_strong_next_is_spot_syntax() -> None:
    assert to_spot(Next(Atom("a"), strong=True)) == "X[!] a"
