"""The PCTL subset parser: the AST, canonical printing, errors with positions."""

from __future__ import annotations

import pytest

from ltlsafe.errors import LabelError
from ltlsafe.verify.properties.parser import (
    BinOp,
    Label,
    Not,
    ProbQuery,
    PropertyError,
    RewardQuery,
    parse_property,
    resolve,
)


@pytest.mark.parametrize(
    ("text", "canonical"),
    [
        ('P=? [F "done"]', 'P=? [ F "done" ]'),
        ('P=?[G !"collision"]', 'P=? [ G !"collision" ]'),
        ('P=? [ "a" U "b" ]', 'P=? [ "a" U "b" ]'),
        ('P=? [F<=10 "done"]', 'P=? [ F<=10 "done" ]'),
        ('P=? [G<=3 "safe"]', 'P=? [ G<=3 "safe" ]'),
        ('P=? [ !"a" & "b" | "c" U<=5 true ]', 'P=? [ ((!"a" & "b") | "c") U<=5 true ]'),
        ('P=? [ X "a" ]', 'P=? [ X "a" ]'),
        ('R{"steps"}=? [ F "done" ]', 'R{"steps"}=? [ F "done" ]'),
        ('R{"battery"}=? [C<=100]', 'R{"battery"}=? [ C<=100 ]'),
        ('R=? [F "done" | "cut"]', 'R=? [ F ("done" | "cut") ]'),
        ('P=? [F ("a" => false)]', 'P=? [ F ("a" => false) ]'),
    ],
)
def test_parse_and_canonical_text(text, canonical):
    prop = parse_property(text)
    assert str(prop) == canonical
    assert parse_property(str(prop)) == prop  # canonical text parses back to the same AST


def test_ast_shapes():
    assert parse_property('P=? [ "a" U<=4 !"b" ]') == ProbQuery(
        "U", Not(Label("b")), left=Label("a"), bound=4
    )
    assert parse_property('R{"r"}=? [C<=2]') == RewardQuery("C", "r", bound=2)
    assert parse_property('P=? [F "a" & "b" | "c"]').right == BinOp(
        "|", BinOp("&", Label("a"), Label("b")), Label("c")
    )


@pytest.mark.parametrize(
    ("text", "message", "position"),
    [
        ("P=? [F done]", 'labels are quoted in PRISM: write "done"', 7),
        ('P>=0.5 [F "d"]', "only numerical queries '=?'", 1),
        ('Pmax=? [F "d"]', "Pmax is for MDPs", 0),
        ('P=? [F "d"', "expected ']', found end of property", 10),
        ("R=? [C]", "C without a bound is not supported", 6),
        ('P=? ["a" W "b"]', "path operator 'W' is not supported", 9),
        ("R=? [I=5]", "reward operator 'I' is not supported", 5),
        ('P=? [F<=2.5 "d"]', "non-negative integer step bound", 8),
        ('P=? [F "d"] x', "unexpected 'x' after the property", 12),
        ('P=? [F "d" $]', "unexpected character '$'", 11),
        ('P=? [F[1,2] "d"]', "interval bounds", 6),
        ('S=? ["d"]', "'S' is not supported", 0),
        ("", "empty property", 0),
        ('P=? [F P=? [F "a"]]', "nested P/R/S", 7),
    ],
)
def test_unparsable_or_unsupported_properties(text, message, position):
    with pytest.raises(PropertyError) as info:
        parse_property(text)
    assert message in str(info.value)
    assert info.value.position == position
    assert "^" in str(info.value).splitlines()[-1]  # caret line under the text
    assert "\n" not in info.value.one_line()


def test_unknown_label_lists_known_ones():
    with pytest.raises(LabelError) as info:
        resolve('P=? [F "colision"]', ["collision", "done"], [])
    assert '"colision"' in str(info.value)
    assert '"collision", "done"' in str(info.value)


def test_unnamed_reward_resolves_to_the_only_one():
    assert resolve('R=? [F "done"]', ["done"], ["steps"]) == RewardQuery(
        "F", "steps", target=Label("done")
    )


def test_unnamed_reward_with_several_is_an_error_naming_them():
    with pytest.raises(PropertyError, match='has 2 \\("steps", "battery"\\)'):
        resolve('R=? [F "done"]', ["done"], ["steps", "battery"])
    with pytest.raises(PropertyError, match="has 0 \\(none\\)"):
        resolve('R=? [F "done"]', ["done"], [])


def test_unknown_reward_lists_known_ones():
    with pytest.raises(PropertyError, match='unknown reward structure "bat"; known: "steps"'):
        resolve('R{"bat"}=? [C<=3]', [], ["steps"])


def test_init_is_a_builtin_label():
    assert resolve('P=? [F "init"]', [], []) == ProbQuery("F", Label("init"))
