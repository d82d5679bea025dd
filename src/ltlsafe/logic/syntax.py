"""The abstract syntax of ltlsafe's temporal logic.

Formulas are immutable, hashable dataclasses compared by structure, so they can be used as
dictionary keys (the automaton compiler memoises on them) and round-trip through the
printer: ``parse(str(f)) == f``.

Two layers:

* **Arithmetic expressions** over named numeric signals (:class:`Num`, :class:`Signal`,
  :class:`Neg`, :class:`Arith`), used only inside a :class:`Predicate` comparison such as
  ``min_dist >= 0.5``.
* **Formulas**: constants, atoms, predicates, Boolean connectives and temporal operators.
  Bounds are in steps; ``hi=None`` means unbounded. ``F[a:b]`` is :class:`Finally` with
  ``lo=a, hi=b``; PRISM's ``F<=k`` is the same node with ``lo=0, hi=k``.

Finite-trace conventions (docs/logic.md) are documented on each temporal node and implemented by
:mod:`ltlsafe.logic.semantics` (the reference evaluator).

The canonical Spot printer (:func:`to_spot`, :func:`format_expr`) lives here too, because
``str(node)`` is defined by it: keeping it next to the nodes means this module imports no
other part of :mod:`ltlsafe.logic`. :mod:`ltlsafe.logic.export` re-exports it beside the
PRISM and ltlf2dfa printers.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from typing import ClassVar, TypeAlias, cast

from ltlsafe.errors import LtlsafeError


class ExportError(LtlsafeError, ValueError):
    """A formula has no faithful rendering in the requested target syntax."""


class _Node:
    """Base of every expression and formula node: ``str(node)`` is its canonical Spot text.

    Equality, hashing and ``repr`` are the dataclass ones (by class and fields, in field
    order) but computed with explicit stacks instead of recursion: a flat chain of a
    thousand ``&`` or ``+`` operands is a tree a thousand levels deep, and the generated
    dataclass methods would exceed Python's recursion limit on it. The hash is cached on
    the node (it is immutable) and left out of pickles (string hashes differ between
    processes).
    """

    __slots__ = ()

    def __str__(self) -> str:
        if isinstance(self, (Num, Signal, Neg, Arith)):
            return format_expr(self)
        return to_spot(cast("Formula", self))

    def __eq__(self, other: object) -> bool:
        if self is other:
            return True
        if type(other) is not type(self):
            return NotImplemented
        return _equal(self, cast(_Node, other))

    def __ne__(self, other: object) -> bool:
        result = self.__eq__(other)
        return result if result is NotImplemented else not result

    def __hash__(self) -> int:
        cached: int | None = self.__dict__.get("_hash")
        return cached if cached is not None else _hash(self)

    def __repr__(self) -> str:
        return _repr(self)

    def __getstate__(self) -> dict[str, object]:
        state = dict(self.__dict__)
        state.pop("_hash", None)
        return state


_FIELD_NAMES: dict[type, tuple[str, ...]] = {}


def _fields(node: _Node) -> tuple[str, ...]:
    names = _FIELD_NAMES.get(type(node))
    if names is None:
        names = _FIELD_NAMES[type(node)] = tuple(f.name for f in dataclasses.fields(node))  # type: ignore[arg-type]
    return names


def _hash(root: _Node) -> int:
    """The hash of ``(class name, field values)``, children hashed first, without recursion."""
    stack: list[tuple[_Node, bool]] = [(root, False)]
    while stack:
        node, ready = stack.pop()
        if "_hash" in node.__dict__:
            continue
        values = [getattr(node, name) for name in _fields(node)]
        if not ready:
            stack.append((node, True))
            stack += [(v, False) for v in values if isinstance(v, _Node)]
            continue
        key = tuple(v.__dict__["_hash"] if isinstance(v, _Node) else v for v in values)
        object.__setattr__(node, "_hash", hash((type(node).__name__, key)))
    result: int = root.__dict__["_hash"]
    return result


def _equal(a: _Node, b: _Node) -> bool:
    """Structural equality of two nodes of the same class, without recursion."""
    stack = [(a, b)]
    while stack:
        x, y = stack.pop()
        if x is y:
            continue
        if type(x) is not type(y):
            return False
        hx, hy = x.__dict__.get("_hash"), y.__dict__.get("_hash")
        if hx is not None and hy is not None and hx != hy:
            return False
        for name in _fields(x):
            vx, vy = getattr(x, name), getattr(y, name)
            if isinstance(vx, _Node):
                stack.append((vx, vy))
            elif not (vx is vy or vx == vy):
                return False
    return True


def _repr(root: _Node) -> str:
    """``Class(field=value, ...)`` as the dataclass repr writes it, without recursion."""
    out: list[str] = []
    stack: list[_Node | str] = [root]
    while stack:
        item = stack.pop()
        if isinstance(item, str):
            out.append(item)
            continue
        parts: list[_Node | str] = [f"{type(item).__qualname__}("]
        for i, name in enumerate(_fields(item)):
            value = getattr(item, name)
            parts += [
                f"{', ' if i else ''}{name}=",
                value if isinstance(value, _Node) else repr(value),
            ]
        parts.append(")")
        stack += reversed(parts)
    return "".join(out)


# --------------------------------------------------------------------------- expressions


@dataclass(frozen=True, eq=False, repr=False)
class Num(_Node):
    """A numeric literal inside a predicate."""

    value: float


@dataclass(frozen=True, eq=False, repr=False)
class Signal(_Node):
    """A named numeric signal (a label whose value is a number), e.g. ``min_dist``."""

    name: str


@dataclass(frozen=True, eq=False, repr=False)
class Neg(_Node):
    """Arithmetic negation ``-e``."""

    operand: Expr


@dataclass(frozen=True, eq=False, repr=False)
class Arith(_Node):
    """A binary arithmetic operation; ``op`` is one of ``+ - * /``."""

    op: str
    left: Expr
    right: Expr

    OPS: ClassVar[tuple[str, ...]] = ("+", "-", "*", "/")


Expr: TypeAlias = Num | Signal | Neg | Arith

# --------------------------------------------------------------------------- formulas


@dataclass(frozen=True, eq=False, repr=False)
class Const(_Node):
    """``true`` or ``false``."""

    value: bool


@dataclass(frozen=True, eq=False, repr=False)
class Atom(_Node):
    """A Boolean atomic proposition, written bare (``collision``) or quoted (``"collision"``)."""

    name: str


@dataclass(frozen=True, eq=False, repr=False)
class Predicate(_Node):
    """A numeric comparison ``left op right``; ``op`` is one of ``< <= > >= == !=``.

    Predicates bind tighter than every logic operator.
    """

    op: str
    left: Expr
    right: Expr

    OPS: ClassVar[tuple[str, ...]] = ("<", "<=", ">", ">=", "==", "!=")


@dataclass(frozen=True, eq=False, repr=False)
class Not(_Node):
    """``! φ``."""

    operand: Formula


@dataclass(frozen=True, eq=False, repr=False)
class And(_Node):
    """``φ & ψ``."""

    left: Formula
    right: Formula


@dataclass(frozen=True, eq=False, repr=False)
class Or(_Node):
    """``φ | ψ``."""

    left: Formula
    right: Formula


@dataclass(frozen=True, eq=False, repr=False)
class Xor(_Node):
    """``φ xor ψ``."""

    left: Formula
    right: Formula


@dataclass(frozen=True, eq=False, repr=False)
class Implies(_Node):
    """``φ -> ψ`` (right-associative)."""

    left: Formula
    right: Formula


@dataclass(frozen=True, eq=False, repr=False)
class Iff(_Node):
    """``φ <-> ψ`` (right-associative)."""

    left: Formula
    right: Formula


@dataclass(frozen=True, eq=False, repr=False)
class Next(_Node):
    """``X φ`` (weak: true at the last step) or ``X[!] φ`` (strong: false at the last step)."""

    operand: Formula
    strong: bool = False


@dataclass(frozen=True, eq=False, repr=False)
class Finally(_Node):
    """``F φ`` / ``F[lo:hi] φ`` / ``F<=hi φ``: strong, a witness must lie inside the trace.

    At step i it holds iff φ holds at some step j with ``i+lo <= j <= min(i+hi, n-1)``
    (``hi=None``: up to ``n-1``).
    """

    operand: Formula
    lo: int = 0
    hi: int | None = None


@dataclass(frozen=True, eq=False, repr=False)
class Globally(_Node):
    """``G φ`` / ``G[lo:hi] φ`` / ``G<=hi φ``: weak, φ at every step of the window inside the trace."""

    operand: Formula
    lo: int = 0
    hi: int | None = None


@dataclass(frozen=True, eq=False, repr=False)
class Until(_Node):
    """``φ U ψ`` (strong) or ``φ U<=hi ψ`` (ψ within ``hi`` steps, φ before it)."""

    left: Formula
    right: Formula
    hi: int | None = None


@dataclass(frozen=True, eq=False, repr=False)
class WeakUntil(_Node):
    """``φ W ψ`` = ``(φ U ψ) | G φ``."""

    left: Formula
    right: Formula


@dataclass(frozen=True, eq=False, repr=False)
class Release(_Node):
    """``φ R ψ`` = ``!(!φ U !ψ)`` (weak)."""

    left: Formula
    right: Formula


@dataclass(frozen=True, eq=False, repr=False)
class StrongRelease(_Node):
    """``φ M ψ`` = ``ψ U (φ & ψ)`` (strong)."""

    left: Formula
    right: Formula


Formula: TypeAlias = (
    Const
    | Atom
    | Predicate
    | Not
    | And
    | Or
    | Xor
    | Implies
    | Iff
    | Next
    | Finally
    | Globally
    | Until
    | WeakUntil
    | Release
    | StrongRelease
)

TRUE = Const(True)
FALSE = Const(False)

# --------------------------------------------------------------------------- Spot printer

_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
# Kept in sync with parser.KEYWORDS (not imported, so that printing never needs the parser).
_SPOT_KEYWORDS = frozenset({"X", "F", "G", "U", "W", "R", "M", "true", "false", "xor"})

# Binding strength (higher binds tighter) and associativity of each binary node.
_LEVEL_IMPLIES, _LEVEL_OR, _LEVEL_XOR, _LEVEL_AND, _LEVEL_UNTIL, _LEVEL_UNARY, _LEVEL_ATOM = range(
    1, 8
)
_BINARY: dict[type, tuple[str, int, bool]] = {  # node type -> (symbol, level, right-assoc)
    Implies: ("->", _LEVEL_IMPLIES, True),
    Iff: ("<->", _LEVEL_IMPLIES, True),
    Or: ("|", _LEVEL_OR, False),
    Xor: ("xor", _LEVEL_XOR, False),
    And: ("&", _LEVEL_AND, False),
    Until: ("U", _LEVEL_UNTIL, True),
    WeakUntil: ("W", _LEVEL_UNTIL, True),
    Release: ("R", _LEVEL_UNTIL, True),
    StrongRelease: ("M", _LEVEL_UNTIL, True),
}


def _level(f: Formula) -> int:
    if isinstance(f, (Not, Next, Finally, Globally)):
        return _LEVEL_UNARY
    entry = _BINARY.get(type(f))
    return entry[1] if entry else _LEVEL_ATOM


def format_number(value: float) -> str:
    """A literal that reads back as exactly ``value`` (integral values without ``.0``).

    Raises:
        ExportError: ``value`` is NaN (no literal denotes it).
    """
    if math.isnan(value):
        raise ExportError("NaN cannot be written as a number literal in a formula")
    if math.isinf(value):
        return "1e999" if value > 0 else "-1e999"  # float("1e999") is inf
    if value == int(value) and abs(value) < 1e15:
        return str(int(value))
    return repr(float(value))  # shortest text that round-trips (Python's float repr)


def format_name(name: str) -> str:
    """A bare name when it is a plain identifier and not a keyword, else a quoted one."""
    if _IDENT.match(name) and name not in _SPOT_KEYWORDS:
        return name
    return '"' + name.replace("\\", "\\\\").replace('"', '\\"') + '"'


_ARITH_LEVEL = {"+": 1, "-": 1, "*": 2, "/": 2}


def format_expr(e: Expr, level: int = 0) -> str:
    """Arithmetic with minimal parentheses (``+ -`` < ``* /`` < unary ``-``, left-assoc)."""
    if isinstance(e, Num):
        return format_number(e.value)
    if isinstance(e, Signal):
        return format_name(e.name)
    if isinstance(e, Neg):
        # `-2` would read back as the literal Num(-2), so a negated literal keeps its parentheses.
        inner = format_expr(e.operand, 3)
        if isinstance(e.operand, Num):
            inner = f"({format_number(e.operand.value)})"
        text = "-" + inner
        return text if level <= 3 else f"({text})"
    own = _ARITH_LEVEL[e.op]
    # `x + y + z + …` nests to the left: print its spine in a loop, not by recursion.
    rights: list[Arith] = []
    node: Expr = e
    while isinstance(node, Arith) and _ARITH_LEVEL[node.op] == own:
        rights.append(node)
        node = node.left
    parts = [format_expr(node, own)]
    for op_node in reversed(rights):
        parts.append(f" {op_node.op} {format_expr(op_node.right, own + 1)}")
    text = "".join(parts)
    return f"({text})" if own < level else text


def to_spot(f: Formula) -> str:
    """Canonical Spot-style text of ``f`` with minimal unambiguous parentheses.

    Bounded operators print as ``F[a:b]``/``G[a:b]`` (``F[a:]`` when unbounded above) and
    ``U<=k``; atoms that are not plain identifiers or are keywords are quoted. Predicates
    under a unary operator are parenthesised for readability (``G (min_dist >= 0.5)``).

    Args:
        f: The formula.

    Returns:
        Text that :func:`ltlsafe.logic.parse` reads back as a formula equal to ``f``.
    """
    if isinstance(f, Const):
        return "true" if f.value else "false"
    if isinstance(f, Atom):
        return format_name(f.name)
    if isinstance(f, Predicate):
        return f"{format_expr(f.left)} {f.op} {format_expr(f.right)}"
    if isinstance(f, (Not, Next, Finally, Globally)):
        operand = f.operand
        inner = to_spot(operand)
        if _level(operand) < _LEVEL_UNARY or isinstance(operand, Predicate):
            inner = f"({inner})"
        if isinstance(f, Not):
            return "!" + inner
        if isinstance(f, Next):
            return ("X[!] " if f.strong else "X ") + inner
        name = "F" if isinstance(f, Finally) else "G"
        if f.lo == 0 and f.hi is None:
            return f"{name} {inner}"
        return f"{name}[{f.lo}:{'' if f.hi is None else f.hi}] {inner}"
    if isinstance(f, (And, Or, Xor)) and isinstance(f.left, type(f)):
        # Long left-nested chains (a & b & c & ...) are printed iteratively, not recursively.
        operands = [f.right]
        node: Formula = f.left
        while type(node) is type(f):
            operands.append(node.right)  # type: ignore[union-attr]
            node = node.left  # type: ignore[union-attr]
        symbol, level, _ = _BINARY[type(f)]
        parts = [_operand_text(node, level, False)]
        parts += [_operand_text(g, level, True) for g in reversed(operands)]
        return f" {symbol} ".join(parts)
    symbol, level, right_assoc = _BINARY[type(f)]
    if isinstance(f, Until) and f.hi is not None:
        symbol = f"U<={f.hi}"
    left, right = to_spot(f.left), to_spot(f.right)
    left_level, right_level = _level(f.left), _level(f.right)
    if left_level < level or (right_assoc and left_level == level):
        left = f"({left})"
    if right_level < level or (not right_assoc and right_level == level):
        right = f"({right})"
    return f"{left} {symbol} {right}"


def _operand_text(g: Formula, level: int, right: bool) -> str:
    """An operand of a left-associative operator at ``level``."""
    text = to_spot(g)
    own = _level(g)
    return f"({text})" if own < level or (right and own == level) else text
