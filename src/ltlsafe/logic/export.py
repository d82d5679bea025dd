"""Printers: canonical Spot syntax, PRISM/Storm property syntax, and ltlf2dfa's syntax.

* :func:`to_spot` is the canonical text of a formula (``str(f)``); it uses as few
  parentheses as the precedence of :mod:`ltlsafe.logic.parser` allows, so that
  ``parse(to_spot(f)) == f`` for every formula (tested with hypothesis). It is defined in
  :mod:`ltlsafe.logic.syntax` (which needs it for ``str``, and must not import this module)
  and re-exported here, as are :class:`ExportError`, ``format_expr``, ``format_name`` and
  ``format_number``.
* :func:`to_prism` writes a path formula for ``P=? [ ... ]`` in PRISM and Storm, fully
  parenthesised because PRISM's temporal precedence is the opposite of Spot's
  (there ``F a & b`` means ``F (a & b)``).
* :func:`to_ltlf2dfa` writes the input language of the ``ltlf2dfa`` package, with the bounded
  operators expanded into nested next operators under the finite-trace conventions of docs/logic.md;
  the test suite uses it as an independent oracle.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable

from ltlsafe.logic.syntax import (
    And,
    Atom,
    Const,
    ExportError,
    Expr,
    Finally,
    Formula,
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
    Until,
    WeakUntil,
    Xor,
    format_number,
    to_spot,
)
from ltlsafe.logic.syntax import format_expr as format_expr  # re-exported: the Spot printer
from ltlsafe.logic.syntax import format_name as format_name

__all__ = ["ExportError", "to_ltlf2dfa", "to_prism", "to_spot"]

# PRISM identifiers: letters, digits and '_', not starting with a digit.
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
# PRISM's reserved words (PRISM manual, "Identifiers"): they cannot name a variable.
_PRISM_WORDS = (
    "A bool clock const ctmc C double dtmc E endinit endinvariant endmodule endrewards "
    "endsystem false formula filter func F global G init invariant I int label max mdp "
    "min module X nondeterministic Pmax Pmin P probabilistic prob pta rate rewards Rmax "
    "Rmin R S stochastic system true U W"
)
_PRISM_KEYWORDS = frozenset(_PRISM_WORDS.split())


# --------------------------------------------------------------------------- PRISM / Storm

_PRISM_COMPARISON = {"<": "<", "<=": "<=", ">": ">", ">=": ">=", "==": "=", "!=": "!="}


def _prism_identifier(name: str, what: str) -> str:
    if not _IDENT.match(name):
        raise ExportError(
            f"{what} {name!r} is not a PRISM identifier (letters, digits and '_', not starting "
            "with a digit); rename it to export the formula to PRISM/Storm"
        )
    return name


def _prism_expr(e: Expr) -> str:
    if isinstance(e, Num):
        if not math.isfinite(e.value):
            raise ExportError(f"the number {e.value} has no PRISM literal")
        text = format_number(e.value)
        return f"({text})" if e.value < 0 else text
    if isinstance(e, Signal):
        name = _prism_identifier(e.name, "signal")
        if name in _PRISM_KEYWORDS:
            raise ExportError(f"signal {name!r} is a PRISM keyword and cannot name a variable")
        return name
    if isinstance(e, Neg):
        return f"(-{_prism_expr(e.operand)})"
    base, steps = _spine(e)
    text = _prism_expr(base)  # type: ignore[arg-type]
    for node in steps:
        text = f"({text} {node.op} {_prism_expr(node.right)})"  # type: ignore[attr-defined]
    return text


#: Longest export written: ``xor`` writes each operand twice, so a chain doubles per operand.
MAX_EXPORT_CHARS = 2_000_000


def _spine(node: object) -> tuple[object, list[object]]:
    """A left-nested chain of one node class (``a & b & c``, ``x + y - z``), as its innermost
    left operand and the chain's nodes from the inside out: printers loop over it instead of
    recursing a thousand levels on a flat chain of a thousand operands."""
    kind = type(node)
    chain: list[object] = []
    while type(node) is kind:
        chain.append(node)
        node = node.left  # type: ignore[attr-defined]
    chain.reverse()
    return node, chain


def _binary_chain(
    f: Formula, render: Callable[[Formula], str], combine: Callable[[str, str], str]
) -> str:
    """Render a left chain of ``And``/``Or``/``Xor`` pairwise, as the recursive form would."""
    base, chain = _spine(f)
    text = render(base)  # type: ignore[arg-type]
    for node in chain:
        text = combine(text, render(node.right))  # type: ignore[attr-defined]
        if len(text) > MAX_EXPORT_CHARS:
            raise ExportError(
                f"the export of this formula would exceed {MAX_EXPORT_CHARS:,} characters "
                "(xor writes both operands twice); split the formula"
            )
    return text


def to_prism(f: Formula) -> str:
    """A PRISM/Storm path formula for ``P=? [ ... ]``, fully parenthesised.

    ``-> <-> xor W R M`` are rewritten into ``! & | U``; bounded windows become PRISM's
    ``F<=k``, ``F>=a`` and ``F[a,b]`` (Storm rejects bounded ``G``, so ``G[a:b] φ`` is written
    ``!(F[a,b] !φ)``). Atoms become labels (``"name"``), which the model must define;
    predicates become expressions over model variables of the same names (``min_dist >=
    0.5``), which the model must declare (as variables, constants or formulas).

    Raises:
        ExportError: ``X[!]`` (strong next only differs from ``X`` at the end of a finite
            trace; PRISM's paths are infinite, so there is no faithful translation), or a name
            that is not a PRISM identifier.
    """
    if isinstance(f, Const):
        return "true" if f.value else "false"
    if isinstance(f, Atom):
        return '"' + _prism_identifier(f.name, "atom") + '"'
    if isinstance(f, Predicate):
        return f"({_prism_expr(f.left)} {_PRISM_COMPARISON[f.op]} {_prism_expr(f.right)})"
    if isinstance(f, Not):
        return f"(!{to_prism(f.operand)})"
    if isinstance(f, Next):
        if f.strong:
            raise ExportError(
                "X[!] (strong next) cannot be exported to PRISM/Storm: it differs from X only "
                "at the last step of a finite trace, and PRISM's paths are infinite; use X"
            )
        return f"(X {to_prism(f.operand)})"
    if isinstance(f, (Finally, Globally)):
        if f.lo == 0 and f.hi is None:
            return f"({'F' if isinstance(f, Finally) else 'G'} {to_prism(f.operand)})"
        if f.lo == 0:
            bound = f"<={f.hi}"
        elif f.hi is None:
            bound = f">={f.lo}"
        else:
            bound = f"[{f.lo},{f.hi}]"
        if isinstance(f, Finally):
            return f"(F{bound} {to_prism(f.operand)})"
        return f"(!(F{bound} (!{to_prism(f.operand)})))"
    if isinstance(f, And):
        return _binary_chain(f, to_prism, lambda a, b: f"({a} & {b})")
    if isinstance(f, Or):
        return _binary_chain(f, to_prism, lambda a, b: f"({a} | {b})")
    if isinstance(f, Xor):
        return _binary_chain(f, to_prism, lambda a, b: f"(({a} & (!{b})) | ((!{a}) & {b}))")
    a, b = to_prism(f.left), to_prism(f.right)
    if isinstance(f, Implies):
        return f"((!{a}) | {b})"
    if isinstance(f, Iff):
        return f"(({a} & {b}) | ((!{a}) & (!{b})))"
    if isinstance(f, Until):
        return f"({a} U {b})" if f.hi is None else f"({a} U<={f.hi} {b})"
    if isinstance(f, WeakUntil):  # a W b == !(!b U (!a & !b))
        return f"(!((!{b}) U ((!{a}) & (!{b}))))"
    if isinstance(f, Release):  # a R b == !(!a U !b)
        return f"(!((!{a}) U (!{b})))"
    return f"({b} U ({a} & {b}))"  # StrongRelease: a M b == b U (a & b)


# --------------------------------------------------------------------------- ltlf2dfa

_LTLF2DFA_ATOM = re.compile(r"[a-z][a-z0-9_]*\Z")
_LTLF2DFA_RESERVED = frozenset({"true", "false", "last"})  # matched case-insensitively there


def _strong_next(text: str, times: int) -> str:
    for _ in range(times):
        text = f"(X {text})"
    return text


def _weak_next(text: str, times: int) -> str:
    for _ in range(times):
        text = f"(WX {text})"
    return text


def to_ltlf2dfa(f: Formula) -> str:
    """The formula in the ``ltlf2dfa`` package's syntax, fully parenthesised.

    The finite-trace conventions (docs/logic.md) are spelled out with ltlf2dfa's strong ``X`` and weak ``WX``:
    ``F[a:b] φ`` = ``X^a (φ | X (φ | ... X φ))`` (strong: the witness lies inside the trace),
    ``G[a:b] φ`` = ``WX^a (φ & WX (φ & ... WX φ))`` (weak), ``φ U<=k ψ`` =
    ``ψ | (φ & X (ψ | (φ & X ...)))``; ``W`` and ``M`` via ``U``, ``R`` via ``!(!φ U !ψ)``.

    Raises:
        ExportError: a numeric predicate, or an atom name ltlf2dfa cannot read (it needs
            lowercase ``[a-z][a-z0-9_]*`` and reserves ``true``, ``false``, ``last``).
    """
    if isinstance(f, Const):
        return "true" if f.value else "false"
    if isinstance(f, Atom):
        if not _LTLF2DFA_ATOM.match(f.name) or f.name in _LTLF2DFA_RESERVED:
            raise ExportError(
                f"atom {f.name!r} cannot be written for ltlf2dfa (lowercase [a-z][a-z0-9_]*, "
                "not true/false/last)"
            )
        return f.name
    if isinstance(f, Predicate):
        raise ExportError(f"numeric predicate {to_spot(f)!r} cannot be exported to ltlf2dfa")
    if isinstance(f, Not):
        return f"(!{to_ltlf2dfa(f.operand)})"
    if isinstance(f, Next):
        return f"({'X' if f.strong else 'WX'} {to_ltlf2dfa(f.operand)})"
    if isinstance(f, Finally):
        body = to_ltlf2dfa(f.operand)
        if f.hi is None:
            return _strong_next(f"(F {body})", f.lo)
        window = body
        for _ in range(f.hi - f.lo):
            window = f"({body} | (X {window}))"
        return _strong_next(window, f.lo)
    if isinstance(f, Globally):
        body = to_ltlf2dfa(f.operand)
        if f.hi is None:
            return _weak_next(f"(G {body})", f.lo)
        window = body
        for _ in range(f.hi - f.lo):
            window = f"({body} & (WX {window}))"
        return _weak_next(window, f.lo)
    if isinstance(f, And):
        return _binary_chain(f, to_ltlf2dfa, lambda a, b: f"({a} & {b})")
    if isinstance(f, Or):
        return _binary_chain(f, to_ltlf2dfa, lambda a, b: f"({a} | {b})")
    if isinstance(f, Xor):
        return _binary_chain(f, to_ltlf2dfa, lambda a, b: f"(({a} & (!{b})) | ((!{a}) & {b}))")
    a, b = to_ltlf2dfa(f.left), to_ltlf2dfa(f.right)
    if isinstance(f, Implies):
        return f"({a} -> {b})"
    if isinstance(f, Iff):
        return f"({a} <-> {b})"
    if isinstance(f, Until):
        if f.hi is None:
            return f"({a} U {b})"
        text = b
        for _ in range(f.hi):
            text = f"({b} | ({a} & (X {text})))"
        return text
    if isinstance(f, WeakUntil):
        return f"(({a} U {b}) | (G {a}))"
    if isinstance(f, Release):
        return f"(!((!{a}) U (!{b})))"
    return f"({b} U ({a} & {b}))"  # StrongRelease
