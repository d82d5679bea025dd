"""Reference semantics: a direct, obviously-correct LTLf evaluator on complete finite traces.

This module is the oracle the compiled monitor is tested against, so it favours clarity over
speed: every operator is evaluated straight from its definition in docs/logic.md, by recursion on
the formula and quantification over trace positions. Memoisation on ``(subformula, i)`` keeps
it polynomial on the short traces the tests use; nothing here is used on a hot path.

Conventions (trace ``w`` of length ``n >= 1``, positions ``0 … n-1``, evaluated at ``i``):

* ``X φ`` is weak: true at the last step; ``X[!] φ`` is strong: false at the last step.
* ``F[a:b] φ`` is strong: φ at some ``j`` with ``i+a <= j <= min(i+b, n-1)`` (false if the
  window is empty); ``G[a:b] φ`` is weak: φ at every such ``j`` (true if the window is empty).
  Unbounded ``F``/``G`` run to ``n-1``; ``F<=k`` is ``F[0:k]``.
* ``φ U ψ`` (strong): ψ at some ``j <= n-1`` and φ at ``i … j-1``; ``φ U<=k ψ`` additionally
  needs ``j <= i+k``.
* ``φ W ψ = (φ U ψ) | G φ``; ``φ R ψ = !(!φ U !ψ)`` (weak); ``φ M ψ = ψ U (φ & ψ)`` (strong),
  as in Spot.
* A predicate is evaluated on the signal values at the current step with IEEE-754 float64
  arithmetic: division by zero gives ``±inf`` (or ``nan`` for ``0/0``), and every comparison
  with such a computed ``nan`` is false except ``!=``, exactly as numpy does in the
  vectorised monitor. A signal whose *value* is NaN is bad input (docs/logic.md): evaluating
  a predicate on it raises :class:`LtlsafeError` naming the signal and the step, as the
  monitor does.

There is no verdict on an empty trace: :func:`evaluate` raises :class:`LtlsafeError`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from ltlsafe.errors import LabelError, LtlsafeError
from ltlsafe.logic.predicates import nan_error
from ltlsafe.logic.syntax import (
    And,
    Arith,
    Atom,
    Const,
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
    StrongRelease,
    Until,
    WeakUntil,
    Xor,
)

Value = bool | int | float
Trace = Sequence[Mapping[str, Value]]

__all__ = ["Trace", "Value", "eval_expr", "evaluate", "label_value"]


def label_value(step: Mapping[str, Value], name: str, trace: Trace, i: int) -> Value:
    """Return the value of label ``name`` at one step, or raise a :class:`LabelError`.

    Args:
        step: the mapping of the step.
        name: the atom or signal name.
        trace: the whole trace (only used to list the labels it has in the message).
        i: the step index (for the message).
    """
    try:
        return step[name]
    except KeyError:
        known = sorted({k for s in trace for k in s})
        raise LabelError(
            f"the trace has no label {name!r} (at step {i}); the formula needs it. "
            f"Labels in the trace: {', '.join(known) if known else '(none)'}"
        ) from None


def eval_expr(expr: Expr, step: Mapping[str, Value], trace: Trace, i: int) -> float:
    """Evaluate an arithmetic expression on one step with float64 (IEEE) arithmetic.

    Args:
        expr: the expression.
        step: the label values of the step.
        trace: the whole trace (for error messages).
        i: the step index (for error messages).

    Returns:
        The value as a Python float (may be ``inf`` or ``nan`` after a division by zero).
    """
    if isinstance(expr, Num):
        return float(expr.value)
    if isinstance(expr, Signal):
        value = float(label_value(step, expr.name, trace, i))
        if value != value:
            raise nan_error(expr.name, f"step {i}")
        return value
    if isinstance(expr, Neg):
        return -eval_expr(expr.operand, step, trace, i)
    if isinstance(expr, Arith):
        # A flat chain `x + y + z + …` nests to the left: walk its spine in a loop, so that
        # thousands of terms do not recurse (each right operand is shallow).
        spine: list[Arith] = []
        node: Expr = expr
        while isinstance(node, Arith):
            spine.append(node)
            node = node.left
        value = np.float64(eval_expr(node, step, trace, i))
        for op_node in reversed(spine):
            b = np.float64(eval_expr(op_node.right, step, trace, i))
            value = np.float64(_arith(op_node.op, value, b))
        return float(value)
    raise LtlsafeError(f"not an arithmetic expression: {expr!r}")


def _arith(op: str, a: np.float64, b: np.float64) -> float:
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if op == "+":
            return float(a + b)
        if op == "-":
            return float(a - b)
        if op == "*":
            return float(a * b)
        if op == "/":
            return float(a / b)
    raise LtlsafeError(f"unknown arithmetic operator {op!r}; allowed: + - * /")


def _check_signals(f: Formula, trace: Trace) -> None:
    """NaN in a signal the formula reads is bad input at *every* step, as in the monitor.

    The evaluator itself is lazy (``G p`` stops at the first failing step), so without this
    scan a NaN after that step would go unnoticed here and be refused by the monitor.
    """
    names: set[str] = set()
    stack: list[object] = [f]
    while stack:
        g = stack.pop()
        if isinstance(g, Signal):
            names.add(g.name)
        elif isinstance(g, (Atom, Const, Num)):
            continue
        elif isinstance(g, (Predicate, Arith)) or hasattr(g, "left"):
            stack += [g.left, g.right]  # type: ignore[attr-defined]
        else:
            stack.append(g.operand)  # type: ignore[attr-defined]
    for i, step in enumerate(trace):
        for name in names:
            value = step.get(name)
            if isinstance(value, (float, np.floating)) and value != value:
                raise nan_error(name, f"step {i}")


def _compare(op: str, a: float, b: float) -> bool:
    if op == "<":
        return a < b
    if op == "<=":
        return a <= b
    if op == ">":
        return a > b
    if op == ">=":
        return a >= b
    if op == "==":
        return a == b
    if op == "!=":
        return a != b
    raise LtlsafeError(f"unknown comparison {op!r}; allowed: < <= > >= == !=")


def _chain(g: And | Or | Xor) -> list[Formula]:
    """``a & b & c & …`` nests to the left: its operands, in order, without recursion."""
    operands: list[Formula] = []
    node: Formula = g
    while type(node) is type(g):
        operands.append(node.right)  # type: ignore[union-attr]
        node = node.left  # type: ignore[union-attr]
    operands.append(node)
    operands.reverse()
    return operands


def evaluate(f: Formula, trace: Trace, i: int = 0) -> bool:
    """Decide whether the complete finite trace satisfies ``f`` at position ``i`` (LTLf).

    Args:
        f: the formula.
        trace: a non-empty sequence of mappings from label name to bool or number; extra
            labels are ignored.
        i: the position to evaluate at, ``0 <= i < len(trace)``.

    Returns:
        True iff ``trace, i ⊨ f`` under the conventions in the module docstring.

    Raises:
        LtlsafeError: the trace is empty or ``i`` is out of range.
        LabelError: the trace lacks an atom or signal the formula reads.
    """
    n = len(trace)
    if n == 0:
        raise LtlsafeError("cannot evaluate a formula on an empty trace: no verdict is defined")
    if not 0 <= i < n:
        raise LtlsafeError(f"position i={i} is outside the trace (allowed 0 … {n - 1})")
    _check_signals(f, trace)
    memo: dict[tuple[int, int], bool] = {}
    keep: list[Formula] = []  # keeps ids in memo valid (formulas alive for the whole call)

    def ev(g: Formula, k: int) -> bool:
        key = (id(g), k)
        hit = memo.get(key)
        if hit is not None:
            return hit
        keep.append(g)
        r = _ev(g, k)
        memo[key] = r
        return r

    def window(k: int, lo: int, hi: int | None) -> range:
        last = n - 1 if hi is None else min(k + hi, n - 1)
        return range(k + lo, last + 1)  # empty when k + lo > last

    def until(a: Formula, b: Formula, k: int, hi: int | None) -> bool:
        for j in window(k, 0, hi):
            if ev(b, j):
                return True
            if not ev(a, j):
                return False
        return False

    def _ev(g: Formula, k: int) -> bool:
        if isinstance(g, Const):
            return g.value
        if isinstance(g, Atom):
            return bool(label_value(trace[k], g.name, trace, k))
        if isinstance(g, Predicate):
            a = eval_expr(g.left, trace[k], trace, k)
            b = eval_expr(g.right, trace[k], trace, k)
            return _compare(g.op, a, b)
        if isinstance(g, Not):
            return not ev(g.operand, k)
        if isinstance(g, (And, Or, Xor)):
            operands = _chain(g)
            if isinstance(g, And):
                return all(ev(h, k) for h in operands)
            if isinstance(g, Or):
                return any(ev(h, k) for h in operands)
            return sum(ev(h, k) for h in operands) % 2 == 1
        if isinstance(g, Implies):
            return (not ev(g.left, k)) or ev(g.right, k)
        if isinstance(g, Iff):
            return ev(g.left, k) == ev(g.right, k)
        if isinstance(g, Next):
            if k == n - 1:
                return not g.strong
            return ev(g.operand, k + 1)
        if isinstance(g, Finally):
            return any(ev(g.operand, j) for j in window(k, g.lo, g.hi))
        if isinstance(g, Globally):
            return all(ev(g.operand, j) for j in window(k, g.lo, g.hi))
        if isinstance(g, Until):
            return until(g.left, g.right, k, g.hi)
        if isinstance(g, WeakUntil):
            return until(g.left, g.right, k, None) or all(ev(g.left, j) for j in range(k, n))
        if isinstance(g, Release):
            # φ R ψ = !(!φ U !ψ): no j where ψ fails with φ failing on every step before it.
            for j in range(k, n):
                if not ev(g.right, j):
                    return False
                if ev(g.left, j):
                    return True
            return True
        if isinstance(g, StrongRelease):
            # φ M ψ = ψ U (φ & ψ)
            for j in range(k, n):
                if ev(g.left, j) and ev(g.right, j):
                    return True
                if not ev(g.right, j):
                    return False
            return False
        raise LtlsafeError(f"not a formula: {g!r}")

    return ev(f, i)
