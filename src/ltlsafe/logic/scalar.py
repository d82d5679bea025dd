"""The single-environment monitor step in plain Python: no numpy call per step.

One environment pays Python call overhead whatever it does; ten numpy calls on arrays of one
element cost microseconds, a handful of list lookups a few hundred nanoseconds. So for
``N = 1`` (:meth:`ltlsafe.logic.Monitor.step_one`, what the single-environment
``LTLConstraint`` wrapper and ``ltlsafe check`` run) the monitor generates, once per compiled
formula, a Python function that reads the labels, evaluates the predicates on Python floats
and looks the transition up in flat lists indexed by ``state * n_letters + letter``. Each
list entry is a shared tuple: for one automaton ``((new_state,), verdict, cost)`` — the step's
whole result, so a step allocates nothing — and for several ``(new_state, cost, code)`` with
the verdict codes summed and looked up as in the batched step (pending 0, satisfied 1,
violated ``K + 1``). Python floats are IEEE-754 doubles like numpy's float64, so predicates
give the batched step's truth values bit for bit (division goes through an IEEE helper,
where Python would raise on a zero divisor).

The state is a tuple of ints, one per automaton (immutable, so the step is pure). Monitors
with more than :data:`MAX_STRAIGHT` automata get a loop instead of straight-line code (the
generated source stays small).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ltlsafe.errors import LtlsafeError
from ltlsafe.logic.predicates import (
    CompiledPredicate,
    _div,
    eval_scalar,
    missing_label,
    nan_error,
    scalar_source,
)

__all__ = ["MAX_STRAIGHT", "ScalarParts", "StepFn", "build_step", "fmin"]

#: Up to this many automata, the step is straight-line generated code.
MAX_STRAIGHT = 32

StepFn = Callable[[tuple[int, ...], Mapping[str, Any]], tuple[tuple[int, ...], int, int]]


@dataclass(frozen=True)
class ScalarParts:
    """What the generated step needs from a monitor (plain data, no monitor import).

    Attributes:
        atom_names: per global letter, its atom name, or None for a predicate.
        preds: global letter index → compiled predicate.
        positions: per automaton, the global letter of each local bit.
        delta: per automaton, ``(n_states, n_letters)`` transitions.
        out: per automaton, the cost of each transition.
        vcode: per automaton, each state's verdict code (pending 0, satisfied 1, violated K+1).
        verdicts: per automaton, each state's verdict (0, 1, 2).
        vlut: summed code → combined verdict.
    """

    atom_names: Sequence[str | None]
    preds: Mapping[int, CompiledPredicate]
    positions: Sequence[Sequence[int]]
    delta: Sequence[np.ndarray]
    out: Sequence[np.ndarray]
    vcode: Sequence[Sequence[int]]
    verdicts: Sequence[np.ndarray]
    vlut: Sequence[int]


class _Source:
    """Accumulates generated lines and the namespace they refer to."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.namespace: dict[str, Any] = {"_div": _div}

    def bind(self, prefix: str, value: Any) -> str:
        name = f"{prefix}{len(self.namespace)}"
        self.namespace[name] = value
        return name


def _prologue(parts: ScalarParts, src: _Source) -> list[str]:
    """Lines reading the labels into locals; returns each global letter's expression."""
    atoms = sorted({a for a in parts.atom_names if a is not None})
    signals = sorted({s for p in parts.preds.values() for s in p.signals})
    atom_var = {a: f"a{i}" for i, a in enumerate(atoms)}
    sig_var = {s: f"s{i}" for i, s in enumerate(signals)}
    needed = tuple(atoms) + tuple(s for s in signals if s not in atom_var)
    src.namespace["_missing"] = lambda labels: _missing(labels, needed)
    src.namespace["_bad"] = lambda labels: _bad_value(labels, signals)
    src.namespace["_nan"] = nan_error
    body = src.lines
    if atoms or signals:
        body.append("    try:")
        body += [f"        {atom_var[a]} = labels[{a!r}]" for a in atoms]
        body += [f"        {sig_var[s]} = float(labels[{s!r}])" for s in signals]
        body.append("    except KeyError:")
        body.append("        raise _missing(labels) from None")
        body.append("    except (TypeError, ValueError):")
        body.append("        raise _bad(labels) from None")
    for s in signals:  # the one rule: NaN in a signal is bad input
        v = sig_var[s]
        body.append(f"    if {v} != {v}:")
        body.append(f"        raise _nan({s!r})")
    letter: list[str] = []
    for j, name in enumerate(parts.atom_names):
        if name is not None:
            letter.append(atom_var[name])
            continue
        p = parts.preds[j]

        def const(value: float) -> str:
            return src.bind("_c", value)

        left = scalar_source(p.left, sig_var, const)
        right = scalar_source(p.right, sig_var, const)
        if left is None or right is None:  # very long arithmetic: a loop, not inline code
            fn = src.bind("_e", eval_scalar)
            lp, rp = src.bind("_pl", p.left), src.bind("_pr", p.right)
            vals = "{" + ", ".join(f"{s!r}: {sig_var[s]}" for s in p.signals) + "}"
            left, right = f"{fn}({lp}, {vals})", f"{fn}({rp}, {vals})"
        body.append(f"    p{j} = {left} {p.predicate.op} {right}")
        letter.append(f"p{j}")
    return letter


def _letter(positions: Sequence[int], letter: list[str]) -> str:
    terms = [f"({1 << j} if {letter[g]} else 0)" for j, g in enumerate(positions)]
    return " + ".join(terms) if terms else "0"


def _index(q: str, positions: Sequence[int], n_letters: int, letter: list[str]) -> str:
    if n_letters == 1:
        return q
    return f"{q} * {n_letters} + ({_letter(positions, letter)})"


def _tables(parts: ScalarParts) -> list[list[tuple[Any, ...]]]:
    """Flat transition lists of shared tuples (see the module docstring)."""
    k_count = len(parts.delta)
    tables = []
    for k in range(k_count):
        delta = parts.delta[k].reshape(-1).tolist()
        out = parts.out[k].reshape(-1).tolist()
        shared: dict[tuple[int, int], tuple[Any, ...]] = {}
        row: list[tuple[Any, ...]] = []
        verdicts = parts.verdicts[k].tolist()
        codes = parts.vcode[k]
        for q, c in zip(delta, out):
            entry = shared.get((q, c))
            if entry is None:
                if k_count == 1:
                    entry = ((q,), int(verdicts[q]), c)
                else:
                    entry = (q, c, codes[q])
                shared[(q, c)] = entry
            row.append(entry)
        tables.append(row)
    return tables


def build_step(parts: ScalarParts) -> StepFn:
    """Generate the plain-Python step ``(state, labels) -> (state, verdict, violations)``."""
    src = _Source()
    letter = _prologue(parts, src)
    tables = _tables(parts)
    k_count = len(tables)
    n_letters = [d.shape[1] for d in parts.delta]
    body = src.lines
    if k_count == 1:
        t = src.bind("_T", tables[0])
        body.append(
            f"    return {t}[{_index('state[0]', parts.positions[0], n_letters[0], letter)}]"
        )
    elif k_count <= MAX_STRAIGHT:
        qs = ", ".join(f"q{k}" for k in range(k_count))
        body.append(f"    {qs}, = state")
        for k in range(k_count):
            t = src.bind("_T", tables[k])
            idx = _index(f"q{k}", parts.positions[k], n_letters[k], letter)
            body.append(f"    r{k} = {t}[{idx}]")
        vl = src.bind("_V", list(parts.vlut))
        new = ", ".join(f"r{k}[0]" for k in range(k_count))
        codes = " + ".join(f"r{k}[2]" for k in range(k_count))
        costs = " + ".join(f"r{k}[1]" for k in range(k_count))
        body.append(f"    return ({new}), {vl}[{codes}], {costs}")
    else:
        body.append(f"    return _loop(state, ({', '.join(letter)},))")
        src.namespace["_loop"] = _looping(parts, tables, n_letters)
    code = "def step_one(state, labels):\n" + "\n".join(body) + "\n"
    exec(compile(code, "<ltlsafe.logic.scalar>", "exec"), src.namespace)  # noqa: S102
    fn: StepFn = src.namespace["step_one"]
    return fn


def _looping(
    parts: ScalarParts, tables: list[list[tuple[Any, ...]]], n_letters: list[int]
) -> Callable[[tuple[int, ...], tuple[Any, ...]], tuple[tuple[int, ...], int, int]]:
    """The automata loop for monitors with many automata (generated code would be huge)."""
    plan = [(t, tuple(enumerate(p)), n) for t, p, n in zip(tables, parts.positions, n_letters)]
    vlut = list(parts.vlut)

    def loop(state: tuple[int, ...], bits: tuple[Any, ...]) -> tuple[tuple[int, ...], int, int]:
        new: list[int] = []
        cost = vsum = 0
        for q, (table, pos, n) in zip(state, plan):
            x = 0
            for j, g in pos:
                if bits[g]:
                    x |= 1 << j
            nq, c, v = table[q * n + x]
            new.append(nq)
            cost += c
            vsum += v
        return tuple(new), vlut[vsum], cost

    return loop


def _missing(labels: Mapping[str, Any], needed: Sequence[str]) -> LtlsafeError:
    for name in needed:
        if name not in labels:
            return missing_label(labels, name)
    return LtlsafeError("a label lookup failed")  # a mapping whose lookups are inconsistent


def _bad_value(labels: Mapping[str, Any], signals: Sequence[str]) -> LtlsafeError:
    for name in signals:
        try:
            float(labels[name])
        except (TypeError, ValueError):
            return LtlsafeError(f"signal {name!r} is {labels[name]!r}; it needs a number")
    return LtlsafeError("a signal value is not a number")


def fmin(a: float, b: float) -> float:
    """``np.minimum`` on Python floats: NaN if either is NaN."""
    if a != a or b != b:
        return math.nan
    return a if a <= b else b
