"""Numeric predicates compiled to vectorised numpy evaluators, with robustness margins.

A :class:`~ltlsafe.logic.syntax.Predicate` such as ``min_dist >= 0.5`` compares two arithmetic
expressions over named numeric signals. :class:`CompiledPredicate` evaluates it for N
environments at once from a mapping ``name -> (N,) array``:

* :meth:`CompiledPredicate.truth` — the Boolean value (a bit of the monitor's letter);
* :meth:`CompiledPredicate.margin` — the signed robustness margin, positive when satisfied:

  ==========  =====================
  predicate   margin
  ==========  =====================
  ``a >= b``  ``a - b``
  ``a >  b``  ``a - b``
  ``a <= b``  ``b - a``
  ``a <  b``  ``b - a``
  ``a == b``  ``-|a - b|``
  ``a != b``  ``|a - b|``
  ==========  =====================

  The tie at 0 is ambiguous, as in every STL tool: margin 0 means *satisfied* for the
  non-strict ``>=``, ``<=``, ``==`` and *violated* for the strict ``>``, ``<``, ``!=``. The
  Boolean verdict always comes from :meth:`truth`, never from the sign of the margin.

**NaN in a signal is bad input** (docs/logic.md): the monitor refuses it
(:func:`check_signal` names the signal) rather than letting ``x < 0.5`` and ``!(x >= 0.5)``
disagree on it. Arithmetic on valid signals is float64 IEEE-754 under
``np.errstate(all="ignore")``: a division by zero gives ``±inf`` (``nan`` for ``0/0``)
silently rather than spamming ``RuntimeWarning`` once per step; a comparison with such a
computed ``nan`` is false except ``!=``, and the margin is then ``nan``. This matches
:func:`ltlsafe.logic.semantics.evaluate` exactly.

Expressions are compiled to a postfix program (:func:`expr_program`) evaluated by a loop, so
a flat chain of thousands of ``+`` terms neither recurses when compiled nor when evaluated.
The same program gives the plain-Python evaluator of the single-environment monitor
(:func:`scalar_source`, :func:`eval_scalar`), with the same IEEE results.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ltlsafe.errors import LabelError, LtlsafeError
from ltlsafe.logic.syntax import Arith, Expr, Neg, Num, Predicate, Signal

Labels = Mapping[str, np.ndarray]
ExprFn = Callable[[Labels], np.ndarray]

__all__ = [
    "CompiledPredicate",
    "check_signal",
    "compile_expr",
    "compile_predicate",
    "eval_scalar",
    "expr_program",
    "expr_signals",
    "get_label",
    "has_nan",
    "scalar_source",
]

#: Opcodes of an expression program: push a number, push a signal, negate, binary op.
NUM, SIG, NEG, BIN = range(4)
Program = tuple[tuple[int, object], ...]

_UFUNC = {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide}
#: Programs longer than this are evaluated by :func:`eval_scalar` instead of inlined: CPython
#: refuses source nested more than 200 parentheses deep.
MAX_INLINE = 48


def get_label(labels: Mapping[str, object], name: str) -> np.ndarray:
    """Return ``labels[name]`` as an array, or raise a :class:`LabelError` listing the labels.

    Args:
        labels: mapping from label name to an ``(N,)`` array (or scalar).
        name: the atom or signal the formula reads.
    """
    try:
        value = labels[name]
    except KeyError:
        raise missing_label(labels, name) from None
    return value if type(value) is np.ndarray else np.asarray(value)


def missing_label(labels: Mapping[str, object], name: str) -> LabelError:
    """The error for a label the formula needs and ``labels`` lacks (lists those given)."""
    known = ", ".join(sorted(labels)) or "(none)"
    return LabelError(
        f"no label {name!r} among the labels given; the formula needs it. Labels given: {known}"
    )


def nan_error(name: str, where: str = "") -> LtlsafeError:
    """The error for a NaN signal value (the one rule: NaN in a signal is bad input)."""
    at = f" at {where}" if where else ""
    return LtlsafeError(
        f"signal {name!r} is NaN{at}: NaN in a signal is bad input (comparisons with NaN "
        "have no truth value a monitor could report); replace it by a number or drop the step"
    )


def has_nan(values: np.ndarray) -> bool:
    """Whether a float array holds a NaN (integer and bool arrays never do)."""
    if values.dtype.kind not in "fc":
        return False
    if values.size <= 4096 and values.dtype.kind == "f":
        # A dot product is NaN iff some element is (squares are >= 0, so no inf - inf); it is
        # one BLAS call, about 3x cheaper than isnan().any() on small batches.
        total = values.dot(values) if values.ndim <= 1 else np.vdot(values, values)
        return math.isnan(total)
    return bool(np.isnan(values).any())


def check_signal(values: np.ndarray, name: str) -> np.ndarray:
    """``values`` as float64, or :func:`nan_error` if one of them is NaN."""
    out = values.astype(np.float64, copy=False)
    if has_nan(out):
        raise nan_error(name)
    return out


def expr_program(expr: Expr) -> Program:
    """The expression as a postfix program, built without recursion.

    Each instruction is ``(NUM, value)``, ``(SIG, name)``, ``(NEG, None)`` or ``(BIN, op)``
    with ``op`` one of ``+ - * /``.
    """
    prog: list[tuple[int, object]] = []
    stack: list[tuple[Expr, bool]] = [(expr, False)]
    while stack:
        e, expanded = stack.pop()
        if isinstance(e, Num):
            prog.append((NUM, float(e.value)))
        elif isinstance(e, Signal):
            prog.append((SIG, e.name))
        elif isinstance(e, Neg):
            if expanded:
                prog.append((NEG, None))
            else:
                stack += [(e, True), (e.operand, False)]
        elif isinstance(e, Arith):
            if e.op not in _UFUNC:
                raise LtlsafeError(f"unknown arithmetic operator {e.op!r}; allowed: + - * /")
            if expanded:
                prog.append((BIN, e.op))
            else:
                stack += [(e, True), (e.right, False), (e.left, False)]
        else:
            raise LtlsafeError(f"not an arithmetic expression: {e!r}")
    return tuple(prog)


def expr_signals(expr: Expr) -> set[str]:
    """Names of the numeric signals an expression reads."""
    return {str(arg) for op, arg in expr_program(expr) if op == SIG}


def compile_expr(expr: Expr) -> ExprFn:
    """Compile an arithmetic expression into a function ``labels -> float64 array``.

    Args:
        expr: the expression (numbers, signals, ``-e``, ``+ - * /``).

    Returns:
        A function evaluating the expression elementwise; constants broadcast.
    """
    prog = expr_program(expr)
    if len(prog) == 1:  # the common leaves get a closure of their own (hot path)
        op, arg = prog[0]
        if op == NUM:
            value = np.asarray(np.float64(arg))  # type: ignore[arg-type]
            return lambda labels: value
        name = str(arg)
        return lambda labels: get_label(labels, name).astype(np.float64, copy=False)
    code: list[tuple[int, object]] = []
    for op, arg in prog:
        if op == NUM:
            arg = np.float64(arg)  # type: ignore[arg-type]
        elif op == BIN:
            arg = _UFUNC[str(arg)]
        code.append((op, arg))

    def run(labels: Labels) -> np.ndarray:
        stack: list[np.ndarray] = []
        for op, arg in code:
            if op == SIG:
                stack.append(get_label(labels, arg).astype(np.float64, copy=False))  # type: ignore[arg-type]
            elif op == NUM:
                stack.append(np.asarray(arg))
            elif op == NEG:
                stack[-1] = np.negative(stack[-1])
            else:
                right = stack.pop()
                stack[-1] = arg(stack[-1], right)  # type: ignore[operator]
        return stack[0]

    return run


# --------------------------------------------------------------------------- plain Python


def _div(a: float, b: float) -> float:
    """IEEE-754 division on Python floats (numpy's result where Python raises)."""
    try:
        return a / b
    except ZeroDivisionError:
        if a != a or a == 0.0:
            return math.nan
        return math.copysign(math.inf, a) * math.copysign(1.0, b)


_PY_OPS: dict[str, Callable[[float, float], float]] = {
    "+": operator.add,
    "-": operator.sub,
    "*": operator.mul,
    "/": _div,
}


def eval_scalar(prog: Program, values: Mapping[str, float]) -> float:
    """Evaluate a program on Python floats (``values``: signal name → float)."""
    stack: list[float] = []
    for op, arg in prog:
        if op == SIG:
            stack.append(values[arg])  # type: ignore[index]
        elif op == NUM:
            stack.append(arg)  # type: ignore[arg-type]
        elif op == NEG:
            stack[-1] = -stack[-1]
        else:
            right = stack.pop()
            stack[-1] = _PY_OPS[arg](stack[-1], right)  # type: ignore[index]
    return stack[0]


def scalar_source(
    prog: Program, var: Mapping[str, str], constant: Callable[[float], str]
) -> str | None:
    """Python source evaluating a program on float variables, or None when too long.

    Args:
        prog: the program.
        var: signal name → the variable holding its float value.
        constant: registers a number and returns the name it is bound to (no float repr in
            generated code: ``inf`` and ``nan`` have none).

    Returns:
        An expression using ``_div(a, b)`` for division (IEEE results, as numpy).
    """
    if len(prog) > MAX_INLINE:
        return None
    stack: list[str] = []
    for op, arg in prog:
        if op == SIG:
            stack.append(var[str(arg)])
        elif op == NUM:
            stack.append(constant(float(arg)))  # type: ignore[arg-type]
        elif op == NEG:
            stack[-1] = f"(-{stack[-1]})"
        else:
            right = stack.pop()
            left = stack[-1]
            stack[-1] = f"_div({left}, {right})" if arg == "/" else f"({left} {arg} {right})"
    return stack[0]


# --------------------------------------------------------------------------- predicates

_COMPARE = {
    "<": np.less,
    "<=": np.less_equal,
    ">": np.greater,
    ">=": np.greater_equal,
    "==": np.equal,
    "!=": np.not_equal,
}


@dataclass(frozen=True)
class CompiledPredicate:
    """A numeric predicate ready to evaluate on batches of labels.

    Attributes:
        predicate: the source predicate.
        signals: the signal names it reads, sorted.
        left, right: the two sides as postfix programs (:func:`expr_program`).
    """

    predicate: Predicate
    signals: tuple[str, ...]
    left: Program
    right: Program
    _left: ExprFn
    _right: ExprFn
    _arith: bool
    _fast: tuple[Callable[..., np.ndarray], str, np.ndarray, bool] | None = None

    def _sides(self, labels: Labels) -> tuple[np.ndarray, np.ndarray]:
        return self._left(labels), self._right(labels)

    def truth(self, labels: Labels) -> np.ndarray:
        """Boolean value of the predicate per environment (bool array)."""
        compare = _COMPARE[self.predicate.op]
        if not self._arith:  # a plain comparison cannot warn: skip errstate (hot path)
            out = compare(self._left(labels), self._right(labels))
            return out if type(out) is np.ndarray else np.asarray(out, dtype=bool)
        with np.errstate(all="ignore"):
            a, b = self._sides(labels)
            return np.asarray(compare(a, b), dtype=bool)

    def truth_of_floats(self, signals: Mapping[str, np.ndarray]) -> np.ndarray:
        """:meth:`truth` when every signal is already a float64 array (the monitor's step).

        ``signal OP number`` (the common predicate) is one comparison, nothing else.
        """
        fast = self._fast
        if fast is None:
            return self.truth(signals)
        compare, name, value, left = fast
        out: np.ndarray = compare(signals[name], value) if left else compare(value, signals[name])
        return out

    def margin(self, labels: Labels) -> np.ndarray:
        """Signed robustness margin per environment (float64; positive = satisfied)."""
        op = self.predicate.op
        with np.errstate(all="ignore"):
            a, b = self._sides(labels)
            if op in (">=", ">"):
                m = a - b
            elif op in ("<=", "<"):
                m = b - a
            elif op == "==":
                m = -np.abs(a - b)
            else:
                m = np.abs(a - b)
        return np.asarray(m, dtype=np.float64)

    def margin_scalar(self, values: Mapping[str, float]) -> float:
        """The margin on Python floats (signal name → float), as :meth:`margin` computes it."""
        a, b = eval_scalar(self.left, values), eval_scalar(self.right, values)
        op = self.predicate.op
        if op in (">=", ">"):
            return a - b
        if op in ("<=", "<"):
            return b - a
        return -abs(a - b) if op == "==" else abs(a - b)


def compile_predicate(predicate: Predicate) -> CompiledPredicate:
    """Compile a predicate; raise :class:`LtlsafeError` for an unknown comparison."""
    if predicate.op not in _COMPARE:
        raise LtlsafeError(f"unknown comparison {predicate.op!r}; allowed: {' '.join(_COMPARE)}")
    left, right = expr_program(predicate.left), expr_program(predicate.right)
    signals = tuple(sorted({str(a) for op, a in left + right if op == SIG}))
    arith = len(left) > 1 or len(right) > 1
    fast = None
    if not arith and {left[0][0], right[0][0]} == {SIG, NUM}:
        sig_left = left[0][0] == SIG
        name, number = (left, right) if sig_left else (right, left)
        value = np.asarray(np.float64(number[0][1]))  # type: ignore[arg-type]
        fast = (_COMPARE[predicate.op], str(name[0][1]), value, sig_left)
    return CompiledPredicate(
        predicate,
        signals,
        left,
        right,
        compile_expr(predicate.left),
        compile_expr(predicate.right),
        arith,
        fast,
    )


def signal_names(predicates: Sequence[CompiledPredicate]) -> tuple[str, ...]:
    """The sorted signal names read by some of ``predicates``."""
    return tuple(sorted({s for p in predicates for s in p.signals}))
