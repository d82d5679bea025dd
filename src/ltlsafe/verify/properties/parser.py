"""The PCTL subset ltlsafe checks on DTMCs: a parser into a small AST, and label resolution.

Supported (PRISM syntax, whitespace free):

* ``P=? [ F φ ]``, ``P=? [ G φ ]``, ``P=? [ φ U ψ ]``, ``P=? [ X φ ]`` (also nested,
  ``P=? [ X X φ ]``: PRISM's LTL form, which the start-state rewriting needs), and the
  step-bounded ``F<=k``, ``G<=k``, ``U<=k``;
* ``R{"name"}=? [ F φ ]`` (expected reward accumulated until φ; infinite unless φ is
  reached with probability 1) and ``R{"name"}=? [ C<=k ]`` (cumulated over k steps);
  an unnamed ``R=?`` means the DTMC's only reward structure;
* state formulas over quoted labels: ``"done"``, ``!``, ``&``, ``|``, ``=>``, parentheses,
  ``true``/``false``; ``"init"`` is PRISM's built-in label of the initial states.

``str(prop)`` is canonical PRISM syntax (fully parenthesised state formulas, reward names
filled in after :func:`resolve`), which is what the Storm and PRISM backends are given.
Anything else raises :class:`PropertyError` with the position of the offending token.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from ltlsafe.errors import LabelError, LtlsafeError


class PropertyError(LtlsafeError, ValueError):
    """A property is unparsable or outside the supported subset.

    Attributes:
        text: the property as given.
        position: 0-based index of the offending character.
        reason: the message without the caret diagnostic.
    """

    def one_line(self) -> str:
        """The error on one line (for command-line tools that print one)."""
        return f"{self.reason} at position {self.position} in {self.text!r}"

    def __init__(self, message: str, text: str, position: int) -> None:
        self.text = text
        self.position = position
        self.reason = message
        caret = " " * position + "^"
        super().__init__(f"{message} at position {position}\n  {text}\n  {caret}")


# ---------------------------------------------------------------------- AST
@dataclass(frozen=True)
class Label:
    """A quoted label, e.g. ``"done"``."""

    name: str

    def __str__(self) -> str:
        return f'"{self.name}"'


@dataclass(frozen=True)
class Const:
    """``true`` or ``false``."""

    value: bool

    def __str__(self) -> str:
        return "true" if self.value else "false"


@dataclass(frozen=True)
class Not:
    """``!φ``."""

    arg: StateFormula

    def __str__(self) -> str:
        return f"!{self.arg}"


@dataclass(frozen=True)
class BinOp:
    """``φ & ψ``, ``φ | ψ`` or ``φ => ψ``."""

    op: str
    left: StateFormula
    right: StateFormula

    def __str__(self) -> str:
        return f"({self.left} {self.op} {self.right})"


StateFormula = Label | Const | Not | BinOp


@dataclass(frozen=True)
class ProbQuery:
    """``P=? [ path ]``; ``op`` is ``F``, ``G``, ``U`` or ``X``; ``left`` only for ``U``.

    ``nexts`` (``X`` only) is the number of nested next operators: ``X X φ`` has 2.
    """

    op: str
    right: StateFormula
    left: StateFormula | None = None
    bound: int | None = None
    nexts: int = 1

    def __str__(self) -> str:
        b = "" if self.bound is None else f"<={self.bound}"
        if self.op == "U":
            return f"P=? [ {self.left} U{b} {self.right} ]"
        if self.op == "X":
            return f"P=? [ {'X ' * self.nexts}{self.right} ]"
        return f"P=? [ {self.op}{b} {self.right} ]"


@dataclass(frozen=True)
class RewardQuery:
    """``R{"name"}=? [ F φ ]`` (``op="F"``) or ``R{"name"}=? [ C<=k ]`` (``op="C"``)."""

    op: str
    reward: str | None
    target: StateFormula | None = None
    bound: int | None = None

    def __str__(self) -> str:
        r = "R" if self.reward is None else f'R{{"{self.reward}"}}'
        if self.op == "C":
            return f"{r}=? [ C<={self.bound} ]"
        return f"{r}=? [ F {self.target} ]"


Property = ProbQuery | RewardQuery

# ---------------------------------------------------------------------- lexer
_TOKEN = re.compile(
    r"""\s*(?:
      (?P<label>"[^"]*")
    | (?P<int>\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)
    | (?P<op>=\?|<=>|<=|>=|=>|->|[\[\](){}!&|<>=+\-*/:,])
    | (?P<name>[A-Za-z_][A-Za-z0-9_]*)
    )""",
    re.VERBOSE,
)

_SUPPORTED = (
    "supported: P=? [F φ], P=? [G φ], P=? [φ U ψ], P=? [X φ] (and X X φ), bounds <=k on F/G/U, "
    'R{"name"}=? [F φ], R{"name"}=? [C<=k]; state formulas over "labels" with ! & | => '
    "( ) true false"
)


#: Path operators of PRISM's PCTL/LTL, which cannot stand where a state formula is expected.
_PATH_OPERATORS = ("X", "F", "G", "U", "W", "R", "M")


@dataclass
class _Tok:
    kind: str
    text: str
    pos: int


def _lex(text: str) -> list[_Tok]:
    tokens: list[_Tok] = []
    pos = 0
    while pos < len(text):
        if text[pos:].strip() == "":
            break
        m = _TOKEN.match(text, pos)
        if not m or m.end() == pos:
            start = pos + (len(text[pos:]) - len(text[pos:].lstrip()))
            raise PropertyError(f"unexpected character {text[start]!r}", text, start)
        kind = m.lastgroup or ""
        tokens.append(_Tok(kind, m.group(kind), m.start(kind)))
        pos = m.end()
    tokens.append(_Tok("end", "", len(text)))
    return tokens


class _Parser:
    def __init__(self, text: str) -> None:
        self.text = text
        self.toks = _lex(text)
        self.i = 0

    @property
    def tok(self) -> _Tok:
        return self.toks[self.i]

    def fail(self, message: str, tok: _Tok | None = None) -> PropertyError:
        tok = tok or self.tok
        return PropertyError(message, self.text, tok.pos)

    def describe(self, tok: _Tok) -> str:
        return "end of property" if tok.kind == "end" else repr(tok.text)

    def accept(self, text: str) -> bool:
        if self.tok.text == text and self.tok.kind in ("op", "name"):
            self.i += 1
            return True
        return False

    def expect(self, text: str, what: str | None = None) -> _Tok:
        tok = self.tok
        if not self.accept(text):
            raise self.fail(f"expected {what or repr(text)}, found {self.describe(tok)}")
        return tok

    # property := P=? [path] | R{"r"}=? [rpath]
    def parse_property(self) -> Property:
        tok = self.tok
        if tok.kind == "name" and tok.text in ("P", "R"):
            self.i += 1
            prop: Property = self.prob_query() if tok.text == "P" else self.reward_query()
        elif tok.kind == "name" and re.fullmatch(r"[PR](min|max)", tok.text):
            raise self.fail(f"{tok.text} is for MDPs; on a DTMC use {tok.text[0]}=?")
        elif tok.kind == "name" and tok.text in ("S", "E", "A", "filter", "multi", "Pmin"):
            raise self.fail(f"{tok.text!r} is not supported; {_SUPPORTED}")
        else:
            raise self.fail(f"expected a query P=? or R=?, found {self.describe(tok)}")
        if self.tok.kind != "end":
            raise self.fail(f"unexpected {self.describe(self.tok)} after the property")
        return prop

    def query_op(self) -> None:
        if self.tok.text in ("<", "<=", ">", ">=", "="):
            raise self.fail(
                f"only numerical queries '=?' are supported, found {self.describe(self.tok)}"
            )
        self.expect("=?", "'=?'")

    def bound(self) -> int | None:
        if self.tok.text in ("<", ">", ">=", "="):
            raise self.fail(
                f"only step bounds '<=k' are supported, found {self.describe(self.tok)}"
            )
        if self.tok.text == "[":
            raise self.fail("interval bounds [a,b] are not supported; use <=k")
        if not self.accept("<="):
            return None
        tok = self.tok
        if tok.kind != "int" or not tok.text.isdigit():
            raise self.fail(
                f"expected a non-negative integer step bound, found {self.describe(tok)}"
            )
        self.i += 1
        return int(tok.text)

    def prob_query(self) -> ProbQuery:
        self.query_op()
        self.expect("[")
        tok = self.tok
        if tok.kind == "name" and tok.text == "X":
            nexts = 0
            while self.accept("X"):
                nexts += 1
            prop = ProbQuery("X", self.state_formula(), nexts=nexts)
        elif tok.kind == "name" and tok.text in ("F", "G"):
            self.i += 1
            bound = self.bound()
            prop = ProbQuery(tok.text, self.state_formula(), bound=bound)
        elif tok.kind == "name" and tok.text in ("W", "R", "I", "C"):
            raise self.fail(f"path operator {tok.text!r} is not supported; {_SUPPORTED}")
        else:
            left = self.state_formula()
            if self.tok.text in ("W", "R"):
                raise self.fail(f"path operator {self.tok.text!r} is not supported; {_SUPPORTED}")
            self.expect("U", "a path operator (F, G, X or U)")
            bound = self.bound()
            prop = ProbQuery("U", self.state_formula(), left=left, bound=bound)
        self.expect("]", "']'")
        return prop

    def reward_query(self) -> RewardQuery:
        name = None
        if self.accept("{"):
            tok = self.tok
            if tok.kind != "label":
                raise self.fail(
                    f'expected a quoted reward name like {{"steps"}}, found {self.describe(tok)}'
                )
            name = tok.text[1:-1]
            self.i += 1
            self.expect("}")
        self.query_op()
        self.expect("[")
        tok = self.tok
        if self.accept("F"):
            prop = RewardQuery("F", name, target=self.state_formula())
        elif self.accept("C"):
            if self.tok.text != "<=":
                raise self.fail("total reward C without a bound is not supported; use C<=k")
            prop = RewardQuery("C", name, bound=self.bound())
        else:
            raise self.fail(
                f"reward operator {self.describe(tok)} is not supported; use F φ or C<=k"
            )
        self.expect("]", "']'")
        return prop

    # state formulas, loosest first: =>, |, &, !
    def state_formula(self) -> StateFormula:
        left = self.disjunction()
        if self.accept("=>"):
            return BinOp("=>", left, self.state_formula())
        if self.tok.text in ("<=>", "->"):
            raise self.fail(f"{self.tok.text!r} is not supported; write => or combine with & |")
        return left

    def disjunction(self) -> StateFormula:
        left = self.conjunction()
        while self.accept("|"):
            left = BinOp("|", left, self.conjunction())
        return left

    def conjunction(self) -> StateFormula:
        left = self.negation()
        while self.accept("&"):
            left = BinOp("&", left, self.negation())
        return left

    def negation(self) -> StateFormula:
        if self.accept("!"):
            return Not(self.negation())
        tok = self.tok
        if tok.kind == "label":
            self.i += 1
            return Label(tok.text[1:-1])
        if self.accept("("):
            inner = self.state_formula()
            self.expect(")", "')'")
            return inner
        if tok.kind == "name" and tok.text in ("true", "false"):
            self.i += 1
            return Const(tok.text == "true")
        if tok.kind == "name" and tok.text in ("P", "R", "S"):
            raise self.fail("nested P/R/S operators are not supported")
        if tok.kind == "name" and tok.text in _PATH_OPERATORS:
            # ``F X φ``, ``G F φ``: a path operator where a state formula must stand (a label
            # that happens to be called X would be written "X").
            raise self.fail(
                f"nested path operator {tok.text!r} is not supported (only X X … nests); a "
                f'label named {tok.text} is written "{tok.text}"'
            )
        if tok.kind == "name":
            raise self.fail(f'labels are quoted in PRISM: write "{tok.text}", not {tok.text}')
        raise self.fail(f"expected a state formula, found {self.describe(tok)}")


def parse_property(text: str) -> Property:
    """Parse one property of the supported PCTL subset.

    Raises:
        PropertyError: with the position of the first offending token.
    """
    if not isinstance(text, str) or not text.strip():
        raise PropertyError("empty property", str(text), 0)
    return _Parser(text).parse_property()


# ---------------------------------------------------------------------- resolution
def labels_of(formula: StateFormula | None) -> list[str]:
    """Every label name a state formula reads, in order of appearance."""
    if formula is None or isinstance(formula, Const):
        return []
    if isinstance(formula, Label):
        return [formula.name]
    if isinstance(formula, Not):
        return labels_of(formula.arg)
    return labels_of(formula.left) + labels_of(formula.right)


def resolve(
    prop: Property | str, label_names: Sequence[str], reward_names: Sequence[str]
) -> Property:
    """Check a property against a DTMC's labels and rewards; fill in an unnamed reward.

    Raises:
        LabelError: naming the unknown label and listing the known ones.
        PropertyError: for an unknown reward structure or an ambiguous unnamed ``R=?``.
    """
    text = prop if isinstance(prop, str) else str(prop)
    parsed = parse_property(prop) if isinstance(prop, str) else prop
    known = ["init", *label_names]
    formulas = [parsed.left, parsed.right] if isinstance(parsed, ProbQuery) else [parsed.target]
    for formula in formulas:
        for name in labels_of(formula):
            if name not in known:
                raise LabelError(
                    f'unknown label "{name}" in {text!r}; known labels: '
                    + ", ".join(f'"{k}"' for k in known)
                )
    if isinstance(parsed, RewardQuery):
        rewards = list(reward_names)
        if parsed.reward is None:
            if len(rewards) != 1:
                listing = ", ".join(f'"{r}"' for r in rewards) or "none"
                raise PropertyError(
                    f"unnamed R=? needs exactly one reward structure, the model has "
                    f'{len(rewards)} ({listing}); name one as R{{"name"}}=?',
                    text,
                    0,
                )
            parsed = replace(parsed, reward=rewards[0])
        elif parsed.reward not in rewards:
            listing = ", ".join(f'"{r}"' for r in rewards) or "none"
            raise PropertyError(
                f'unknown reward structure "{parsed.reward}"; known: {listing}', text, 2
            )
    return parsed


def evaluate_state_formula(
    formula: StateFormula, labels: Mapping[str, np.ndarray], initial: np.ndarray
) -> np.ndarray:
    """The bool mask of states satisfying a state formula (``"init"``: ``initial > 0``)."""
    n = initial.shape[0]
    if isinstance(formula, Const):
        return np.full(n, formula.value, dtype=bool)
    if isinstance(formula, Label):
        if formula.name == "init":
            return initial > 0
        return np.asarray(labels[formula.name], dtype=bool)
    if isinstance(formula, Not):
        return ~evaluate_state_formula(formula.arg, labels, initial)
    left = evaluate_state_formula(formula.left, labels, initial)
    right = evaluate_state_formula(formula.right, labels, initial)
    if formula.op == "&":
        return left & right
    if formula.op == "|":
        return left | right
    return ~left | right
