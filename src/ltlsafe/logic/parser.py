"""A hand-written recursive-descent parser for ltlsafe's temporal logic (docs/logic.md).

The syntax is Spot's, plus PRISM's bounded operators and numeric predicates. Precedence,
lowest first (binary operators of one row share a level)::

    ->  =>  <->  <=>      right-associative
    |   ||                left-associative
    xor ^                 left-associative
    &   &&                left-associative
    U  W  R  M  U<=k      right-associative
    !  ~  X  X[!]  X[n]  F  G  F[a:b]  G[a:b]  F<=k  G<=k  F>=a  G>=a   (prefix)
    comparisons  < <= > >= == = !=   (non-associative, over arithmetic)
    +  -    then  *  /    then unary -   (arithmetic, left-associative)

So ``F a & b`` is ``(F a) & b`` and ``G min_dist >= 0.5`` is ``G (min_dist >= 0.5)``. A
bare name followed by an arithmetic or comparison operator is a numeric ``Signal``, otherwise
an ``Atom``; ``1``/``0`` alone are ``true``/``false`` (as in Spot); keywords are names only
when quoted. Malformed input raises :class:`LTLSyntaxError` (message, 0-based position,
caret line, and a stable ``kind`` code). docs/logic.md is the user-facing reference.
"""

from __future__ import annotations  # noqa: I001 (compact import list below, by hand)

import re
from collections.abc import Callable
from dataclasses import dataclass

from ltlsafe.errors import LtlsafeError
from ltlsafe.logic.syntax import (
    FALSE, TRUE, And, Arith, Atom, Expr, Finally, Formula, Globally, Iff, Implies, Neg, Next,
    Not, Num, Or, Predicate, Release, Signal, StrongRelease, Until, WeakUntil, Xor,
)  # fmt: skip

__all__ = ["KEYWORDS", "LTLSyntaxError", "parse"]

#: Bare words that are operators or constants; as names they must be quoted.
KEYWORDS = frozenset({"X", "F", "G", "U", "W", "R", "M", "true", "false", "xor"})

_KEYWORD_MEANING = {
    "X": "the next operator", "F": "the eventually operator", "G": "the always operator",
    "U": "the until operator", "W": "the weak-until operator", "R": "the release operator",
    "M": "the strong-release operator", "xor": "exclusive or", "true": "a constant",
    "false": "a constant",
}  # fmt: skip

_IMPLIES_OPS = ("->", "=>", "<->", "<=>")
_UNTIL_OPS = ("U", "W", "R", "M")
_COMPARISONS = {"<": "<", "<=": "<=", ">": ">", ">=": ">=", "==": "==", "=": "==", "!=": "!="}
_BOOLEAN_OPS = frozenset({"&", "&&", "|", "||", "^", "->", "=>", "<->", "<=>", "!", "~"})

# Longest operators first so that `<->` is not read as `<` `-` `>` and `!=` not as `!` `=`.
_SYMBOLS = (
    "<->", "<=>", "->", "=>", "<=", ">=", "==", "!=", "&&", "||", "..",
    "<", ">", "=", "!", "~", "&", "|", "^", "(", ")", "[", "]", ":", ",", "+", "-", "*", "/",
)  # fmt: skip
_NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
# A dot followed by another dot belongs to a `..` range, not to the number (`F[2..5]`).
_NUMBER_RE = re.compile(r"(?:\d+(?:\.(?!\.)\d*)?|\.\d+)(?:[eE][+-]?\d+)?")
_INT_RE = re.compile(r"\d+")


class LTLSyntaxError(LtlsafeError):
    """A malformed formula.

    Attributes:
        message: What is wrong, without the caret picture.
        text: The formula as given.
        position: 0-based index into ``text`` of the offending place.
        expected: What the parser would have accepted there (may be empty).
        kind: A stable short code, e.g. ``"unexpected-character"``, ``"bound-order"``.
    """

    def __init__(
        self, message: str, text: str, position: int, *, expected: str = "", kind: str = "syntax"
    ) -> None:
        self.message = message
        self.text = text
        self.position = position
        self.expected = expected
        self.kind = kind
        super().__init__(message)

    def __reduce__(self) -> tuple[object, ...]:
        # Keyword-only arguments would otherwise be lost when the error crosses a process pool.
        return (_rebuild_error, (self.message, self.text, self.position, self.expected, self.kind))

    def __str__(self) -> str:
        head = f"{self.message} (at position {self.position})"
        if self.expected:
            head += f"; expected {self.expected}"
        # Newlines and tabs would break the caret alignment: show them as spaces.
        shown = self.text.replace("\n", " ").replace("\r", " ").replace("\t", " ")
        return f"{head}\n  {shown}\n  {' ' * self.position}^"


def _rebuild_error(
    message: str, text: str, position: int, expected: str, kind: str
) -> LTLSyntaxError:
    return LTLSyntaxError(message, text, position, expected=expected, kind=kind)


# Every error the parser raises: key -> (kind, message template, expected template). One
# table keeps the wording consistent and lists the kinds (see docs/logic.md, "Errors").
_ANY = "a formula (an atom, a comparison, true/false, '(' or a unary operator)"
_BOUND = "a non-negative integer"
_MESSAGES: dict[str, tuple[str, str, str]] = {
    "empty": ("empty", "empty formula", "an LTL formula such as 'G !collision'"),
    "char": ("unexpected-character", "unexpected character {char}",
             "an operator, a name, a number or a parenthesis"),
    "quote": ("unterminated-quote", "unterminated quoted name", "a closing '\"'"),
    "empty-name": ("empty-name", "empty quoted name", "at least one character between the quotes"),
    "number": ("bad-number", "malformed number '{num}'", "a number such as 3, 0.5 or 1e-3"),
    "close-paren": ("unbalanced", "unbalanced parentheses: ')' has no matching '('",
                    "a binary operator or the end of the formula"),
    "open-paren": ("unbalanced", "unbalanced parentheses: this '(' is never closed", "')'"),
    "trailing": ("unexpected-token", "unexpected {tok} after a complete formula",
                 "a binary operator (& | xor -> <-> U W R M) or the end of the formula"),
    "glued": ("unexpected-token", "unexpected {tok} after the name '{name}': operators must be "
              "separated (write '{spaced} ...', as Spot's 'GFa' shorthand is not supported)",
              "a binary operator or the end of the formula"),
    "compare": ("compare-formulas", "comparison '{op}' of a Boolean formula: comparisons are "
                "between numeric expressions over signals (use <-> or xor to compare formulas)", ""),
    "bool-in-expr": ("compare-formulas", "Boolean operator {tok} inside a numeric expression: a "
                     "comparison needs numbers or signals on both sides", "{expected}"),
    "arith": ("arithmetic-on-formula", "arithmetic '{op}' on a Boolean formula: arithmetic is "
              "only over numeric signals and numbers", ""),
    "end": ("unexpected-end", "unexpected end of formula", _ANY),
    "end-after": ("unexpected-end", "unexpected end of formula after {tok}", "{expected}"),
    "end-inside": ("unexpected-end", "unexpected end of formula inside {what}", "{expected}"),
    "operand": ("missing-operand", "missing operand: {after} needs a formula but found {tok}", _ANY),
    "operand-before": ("missing-operand", "missing operand before {tok}", _ANY),
    "empty-parens": ("missing-operand", "empty parentheses", _ANY),
    "expr-operand": ("missing-operand", "missing operand{where}: found {tok}", "{expected}"),
    "keyword": ("keyword-as-name", "'{word}' is a keyword ({meaning}) and cannot be used as a "
                "name here; quote it (\"{word}\") to use it as an atom or signal name", _ANY),
    "no-bound": ("bad-bound", "'{op}' takes no bound: only U, F and G are bounded", "a formula"),
    "until-window": ("bad-bound", "bounded until is written 'U<=k' (a window 'U[a:b]' is not "
                     "supported)", "'U<=k'"),
    "close-bracket": ("bad-bound", "malformed bound {what}: expected ']' to close the '[' at "
                      "position {at}, found {tok}", "']'"),
    "colon": ("bad-bound", "malformed bound {what}: expected ':' after the lower bound, found "
              "{tok}", "':'"),
    "bound-order": ("bound-order", "empty window {op}[{lo}:{hi}]: the lower bound {lo} is "
                    "greater than the upper bound {hi}", "{op}[a:b] with a <= b"),
    "negative": ("negative-bound", "negative bound -{num} in {what}: bounds count steps and "
                 "must be >= 0", _BOUND),
    "non-integer": ("non-integer-bound", "non-integer bound {num} in {what}: bounds count steps",
                    _BOUND),
    "bound-end": ("missing-bound", "unexpected end of formula: {what} needs a step bound", _BOUND),
    "bound": ("missing-bound", "{what} needs a step bound (a non-negative integer), found {tok}",
              _BOUND),
    "strong-next": ("bad-strong-next", "malformed strong next: 'X[!' must be followed by ']'",
                    "']' (write X[!] for the strong next)"),
    "next-bracket": ("bad-strong-next", "malformed next operator: 'X[' must be followed by '!' "
                     "or a step count, found {tok}", "'X[!]' or 'X[n]'"),
    "number-formula": ("number-not-formula", "a number ({num}) is not a formula",
                       "a comparison such as 'x > {num}', or 1/0 for true/false"),
    "no-comparison": ("missing-comparison", "a numeric expression is not a formula: compare it "
                      "with < <= > >= == !=", "a comparison operator after the expression"),
    "too-deep": ("too-deep", "formula nested too deeply for the parser", "fewer nested "
                 "parentheses or unary operators (split the formula into conjuncts)"),
    "chained": ("chained-comparison", "chained comparison '{op} ... {op2}': write two "
                "comparisons joined by '&', e.g. (a < b) & (b < c)", ""),
}  # fmt: skip


def _error(text: str, key: str, pos: int, **fields: object) -> LTLSyntaxError:
    kind, message, expected = _MESSAGES[key]
    return LTLSyntaxError(
        message.format(**fields), text, pos, expected=expected.format(**fields), kind=kind
    )


@dataclass(frozen=True)
class _Token:
    kind: str  # "name" (bare), "qname" (quoted), "number", "op", "kw", "end"
    text: str  # source text (for "qname": the unescaped name)
    pos: int

    def describe(self) -> str:
        if self.kind == "end":
            return "the end of the formula"
        if self.kind == "qname":
            return f'"{self.text}"'
        return f"'{self.text}'"


def _tokenize(text: str) -> list[_Token]:
    tokens: list[_Token] = []
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c.isspace():
            i += 1
            continue
        if c == '"':
            start, i = i, i + 1
            chars: list[str] = []
            while i < n and text[i] != '"':
                if text[i] == "\\" and i + 1 < n:  # \" and \\ escapes, as in Spot
                    i += 1
                chars.append(text[i])
                i += 1
            if i >= n:
                raise _error(text, "quote", start)
            if not chars:
                raise _error(text, "empty-name", start)
            tokens.append(_Token("qname", "".join(chars), start))
            i += 1
            continue
        m = _NUMBER_RE.match(text, i) if (c.isdigit() or c == ".") else None
        if m and not text.startswith("..", i):
            end = m.end()
            rest = text[end : end + 2]
            if rest[:1].isalnum() or rest[:1] == "_" or (rest[:1] == "." and rest != ".."):
                raise _error(text, "number", i, num=text[i : end + 1])
            tokens.append(_Token("number", m.group(), i))
            i = end
            continue
        m = _NAME_RE.match(text, i)
        if m:
            word = m.group()
            tokens.append(_Token("kw" if word in KEYWORDS else "name", word, i))
            i = m.end()
            continue
        for sym in _SYMBOLS:
            if text.startswith(sym, i):
                tokens.append(_Token("op", sym, i))
                i += len(sym)
                break
        else:
            raise _error(text, "char", i, char=repr(c))
    tokens.append(_Token("end", "", n))
    return tokens


class _Backtrack(Exception):
    """Internal: a tentative parse of a parenthesised arithmetic expression failed."""


class _Parser:
    def __init__(self, text: str) -> None:
        self.text = text
        self.tokens = _tokenize(text)
        self.i = 0

    # ------------------------------------------------------------------ token helpers
    @property
    def tok(self) -> _Token:
        return self.tokens[self.i]

    def at(self, *texts: str) -> bool:
        t = self.tok
        return t.kind in ("op", "kw") and t.text in texts

    def at_comparison(self) -> bool:
        return self.tok.kind == "op" and self.tok.text in _COMPARISONS

    def advance(self) -> _Token:
        t = self.tok
        if t.kind != "end":
            self.i += 1
        return t

    def fail(self, key: str, pos: int | None = None, **fields: object) -> LTLSyntaxError:
        """The error ``key`` of :data:`_MESSAGES`, at ``pos`` (default: the current token)."""
        return _error(self.text, key, self.tok.pos if pos is None else pos, **fields)

    # ------------------------------------------------------------------ errors by situation
    def trailing(self, t: _Token) -> LTLSyntaxError:
        """The error for a token left over after a complete (sub)formula."""
        if t.kind == "op" and t.text == ")":
            return self.fail("close-paren", t.pos)
        if t.kind == "op" and t.text in _COMPARISONS:
            return self.fail("compare", t.pos, op=t.text)
        if t.kind == "op" and t.text in ("+", "-", "*", "/"):
            return self.fail("arith", t.pos, op=t.text)
        prev = self.tokens[self.i - 1] if self.i else t
        if prev.kind == "name" and re.fullmatch("[FGX]+", prev.text):  # `GF a`: a glued name
            return self.fail("glued", t.pos, tok=t.describe(), name=prev.text,
                             spaced=" ".join(prev.text))  # fmt: skip
        return self.fail("trailing", t.pos, tok=t.describe())

    def operand_missing(self, after: _Token) -> LTLSyntaxError:
        """The error when a formula is required at the current token but none starts there."""
        t = self.tok
        if t.kind == "end":
            return self.fail("end-after", tok=after.describe(), expected=_ANY)
        if t.kind == "kw" and t.text in ("U", "W", "R", "M", "xor"):
            return self.keyword_as_name(t)
        return self.fail("operand", after=after.describe(), tok=t.describe())

    def keyword_as_name(self, t: _Token) -> LTLSyntaxError:
        return self.fail("keyword", t.pos, word=t.text, meaning=_KEYWORD_MEANING[t.text])

    # ------------------------------------------------------------------ formulas
    def parse(self) -> Formula:
        if self.tok.kind == "end":
            raise self.fail("empty", 0)
        f = self.implies()
        if self.tok.kind != "end":
            raise self.trailing(self.tok)
        return f

    def implies(self) -> Formula:
        left = self.disjunction()
        if self.at(*_IMPLIES_OPS):
            op = self.advance()
            right = self.operand(self.implies, op)  # right-associative
            return Iff(left, right) if op.text in ("<->", "<=>") else Implies(left, right)
        return left

    def disjunction(self) -> Formula:
        f = self.exclusive()
        while self.at("|", "||"):
            op = self.advance()
            f = Or(f, self.operand(self.exclusive, op))
        return f

    def exclusive(self) -> Formula:
        f = self.conjunction()
        while self.at("xor", "^"):
            op = self.advance()
            f = Xor(f, self.operand(self.conjunction, op))
        return f

    def conjunction(self) -> Formula:
        f = self.until()
        while self.at("&", "&&"):
            op = self.advance()
            f = And(f, self.operand(self.until, op))
        return f

    def until(self) -> Formula:
        left = self.unary()
        if not self.at(*_UNTIL_OPS):
            return left
        op = self.advance()
        if op.text != "U" and self.at("<=", ">=", "["):
            raise self.fail("no-bound", op=op.text)
        if op.text == "U" and self.at("["):
            raise self.fail("until-window")
        hi: int | None = None
        if op.text == "U" and self.at("<="):
            hi = self.bound_int("U<=", self.advance())
        right = self.operand(self.until, op)  # right-associative
        if op.text == "U":
            return Until(left, right, hi)
        if op.text == "W":
            return WeakUntil(left, right)
        if op.text == "R":
            return Release(left, right)
        return StrongRelease(left, right)

    def operand(self, parse_fn: Callable[[], Formula], after: _Token) -> Formula:
        """Parse a required operand with ``parse_fn``, or explain why none is there."""
        if not self.starts_formula():
            raise self.operand_missing(after)
        return parse_fn()

    def starts_formula(self) -> bool:
        t = self.tok
        if t.kind in ("name", "qname", "number"):
            return True
        if t.kind == "kw":
            return t.text in ("X", "F", "G", "true", "false")
        return t.kind == "op" and t.text in ("!", "~", "(", "-")

    def unary(self) -> Formula:
        t = self.tok
        if self.at("!", "~"):
            self.advance()
            return Not(self.operand(self.unary, t))
        if t.kind == "kw" and t.text in ("X", "F", "G"):
            self.advance()
            nxt = self.tok
            if nxt.kind == "op" and nxt.text in ("+", "*", "/", "<", ">", "==", "=", "!="):
                raise self.keyword_as_name(t)  # `F > 2`: F used as a signal name
            if t.text == "X":
                return self.next_op(t)
            lo, hi = self.window(t)
            operand = self.operand(self.unary, t)
            return Finally(operand, lo, hi) if t.text == "F" else Globally(operand, lo, hi)
        return self.primary()

    def next_op(self, x: _Token) -> Formula:
        if not self.at("["):
            return Next(self.operand(self.unary, x))
        bracket = self.advance()
        if self.at("!"):
            self.advance()
            if not self.at("]"):
                raise self.fail("strong-next")
            self.advance()
            return Next(self.operand(self.unary, x), strong=True)
        if self.tok.kind != "number":
            raise self.fail("next-bracket", tok=self.tok.describe())
        count = self.bound_int("X[n]", bracket)
        self.expect_close_bracket(bracket, "X[n]")
        f = self.operand(self.unary, x)
        for _ in range(count):  # Spot's X[n]: n nested weak X
            f = Next(f)
        return f

    def expect_close_bracket(self, bracket: _Token, what: str) -> None:
        if not self.at("]"):
            if self.tok.kind == "end":
                raise self.fail("end-inside", what=what, expected="']'")
            raise self.fail("close-bracket", what=what, at=bracket.pos, tok=self.tok.describe())
        self.advance()

    def window(self, op: _Token) -> tuple[int, int | None]:
        """Bounds after F or G: ``[a:b]``, ``[a..b]``, ``[a,b]``, ``[a:]``, ``<=k``, ``>=a``."""
        name = op.text
        if self.at("<="):
            return 0, self.bound_int(f"{name}<=", self.advance())
        if self.at(">="):
            return self.bound_int(f"{name}>=", self.advance()), None
        if not self.at("["):
            return 0, None
        what = f"{name}[a:b]"
        bracket = self.advance()
        lo_pos = self.tok.pos
        lo = self.bound_int(what, bracket)
        if not self.at(":", "..", ","):
            if self.tok.kind == "end":
                raise self.fail("end-inside", what=what, expected="':' and an upper bound")
            raise self.fail("colon", what=what, tok=self.tok.describe())
        sep = self.advance()
        hi = None if self.at("]") else self.bound_int(what, sep)
        self.expect_close_bracket(bracket, what)
        if hi is not None and lo > hi:
            raise self.fail("bound-order", lo_pos, op=name, lo=lo, hi=hi)
        return lo, hi

    def bound_int(self, what: str, after: _Token) -> int:
        """A step bound: a non-negative integer literal."""
        t = self.tok
        nxt = self.tokens[self.i + 1] if t.kind != "end" else t  # "end" is always last
        if t.kind == "op" and t.text == "-" and nxt.kind == "number":
            raise self.fail("negative", num=nxt.text, what=what)
        if t.kind == "number":
            if not _INT_RE.fullmatch(t.text):
                raise self.fail("non-integer", num=t.text, what=what)
            self.advance()
            return int(t.text)
        if t.kind == "end":
            raise self.fail("bound-end", what=what)
        raise self.fail("bound", what=what, tok=t.describe())

    def primary(self) -> Formula:
        t = self.tok
        if t.kind == "kw" and t.text in ("true", "false"):
            self.advance()
            self.no_numeric_suffix()
            return TRUE if t.text == "true" else FALSE
        if t.kind == "op" and t.text == "(":
            return self.parenthesised(t)
        if t.kind in ("name", "qname", "number") or (t.kind == "op" and t.text == "-"):
            return self.name_or_predicate(t)
        if t.kind == "kw":
            raise self.keyword_as_name(t)
        if t.kind == "end":
            raise self.fail("end")
        raise self.fail("operand-before", tok=t.describe())

    def no_numeric_suffix(self) -> None:
        """After a Boolean primary, a comparison or arithmetic operator is a type error."""
        t = self.tok
        if t.kind == "op" and t.text in _COMPARISONS:
            raise self.fail("compare", op=t.text)
        if t.kind == "op" and t.text in ("+", "-", "*", "/"):
            raise self.fail("arith", op=t.text)

    def parenthesised(self, open_tok: _Token) -> Formula:
        # `(x + 1) > 2` and `(a & b)` both start with '(': try arithmetic followed by a
        # comparison first; arithmetic never nests formulas, so this backtracks at most once
        # per parenthesis.
        start = self.i
        try:
            left = self.expr(tentative=True)
            if self.at_comparison():
                return self.comparison_rest(left)
        except _Backtrack:
            pass
        self.i = start
        self.advance()
        if not self.starts_formula():
            raise self.fail("empty-parens") if self.at(")") else self.operand_missing(open_tok)
        f = self.implies()
        if not self.at(")"):
            if self.tok.kind == "end":
                raise self.fail("open-paren", open_tok.pos)
            raise self.trailing(self.tok)
        self.advance()
        self.no_numeric_suffix()
        return f

    def name_or_predicate(self, t: _Token) -> Formula:
        start = self.i
        left = self.expr(tentative=False)
        if self.at_comparison():
            return self.comparison_rest(left)
        if self.i == start + 1 and t.kind in ("name", "qname"):
            return Atom(t.text)
        if self.i == start + 1 and t.kind == "number":
            if t.text in ("0", "1"):  # Spot's constants
                return TRUE if t.text == "1" else FALSE
            raise self.fail("number-formula", t.pos, num=t.text)
        raise self.fail("no-comparison", t.pos)

    def comparison_rest(self, left: Expr) -> Predicate:
        op = self.advance()
        if self.tok.kind == "end":
            raise self.fail("end-after", tok=op.describe(), expected="a numeric expression")
        right = self.expr(tentative=False, after=op)
        if self.at_comparison():
            raise self.fail("chained", op=op.text, op2=self.tok.text)
        return Predicate(_COMPARISONS[op.text], left, right)

    # ------------------------------------------------------------------ arithmetic
    def expr(self, *, tentative: bool, after: _Token | None = None) -> Expr:
        e = self.term(tentative, after)
        while self.at("+", "-"):
            op = self.advance()
            e = Arith(op.text, e, self.term(tentative, op))
        return e

    def term(self, tentative: bool, after: _Token | None) -> Expr:
        e = self.factor(tentative, after)
        while self.at("*", "/"):
            op = self.advance()
            e = Arith(op.text, e, self.factor(tentative, op))
        return e

    def factor(self, tentative: bool, after: _Token | None) -> Expr:
        t = self.tok
        if t.kind == "op" and t.text == "-":
            self.advance()
            if self.tok.kind == "number":  # fold literals: `-0.5` is Num(-0.5), not Neg(0.5)
                return Num(-float(self.advance().text))
            return Neg(self.factor(tentative, t))
        if t.kind == "number":
            self.advance()
            return Num(float(t.text))
        if t.kind in ("name", "qname"):
            self.advance()
            return Signal(t.text)
        if t.kind == "op" and t.text == "(":
            self.advance()
            e = self.expr(tentative=tentative, after=t)
            if not self.at(")"):
                if tentative:
                    raise _Backtrack
                if self.tok.kind == "end":
                    raise self.fail("open-paren", t.pos)
                raise self.in_expression(self.tok, "')'")
            self.advance()
            return e
        if tentative:
            raise _Backtrack
        if t.kind == "kw":
            raise self.keyword_as_name(t)
        expected = "a number, a signal name or '('"
        if t.kind == "end":
            where = after.describe() if after else "the start"
            raise self.fail("end-after", tok=where, expected=expected)
        raise self.in_expression(t, expected, after)

    def in_expression(
        self, t: _Token, expected: str, after: _Token | None = None
    ) -> LTLSyntaxError:
        if t.kind == "op" and t.text in _BOOLEAN_OPS:
            return self.fail("bool-in-expr", t.pos, tok=t.describe(), expected=expected)
        where = f" after {after.describe()}" if after else ""
        return self.fail("expr-operand", t.pos, where=where, tok=t.describe(), expected=expected)


def parse(text: str) -> Formula:
    """Parse a formula written in ltlsafe's Spot/PRISM-compatible syntax (docs/logic.md).

    Args:
        text: The formula, e.g. ``"G !collision & G (min_dist >= 0.5)"``.

    Returns:
        The formula's abstract syntax tree (:mod:`ltlsafe.logic.syntax`).

    Raises:
        LTLSyntaxError: The text is not a well-formed formula; the error carries the
            0-based ``position``, the ``text``, what was ``expected`` and a stable ``kind``.
        TypeError: ``text`` is not a string.
    """
    if not isinstance(text, str):
        raise TypeError(f"parse() expects the formula as a str, got {type(text).__name__}")
    parser = _Parser(text)
    try:
        return parser.parse()
    except RecursionError:  # hundreds of nested levels: report it like any other mistake
        raise parser.fail("too-deep") from None
