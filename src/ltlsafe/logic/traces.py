"""Recorded traces through the monitor: letters per step, then states and costs per step.

A recorded trace is a sequence of mappings name → bool | number (``Monitor.run`` and
``Monitor.check``). Its letters are computed column by column with numpy, then each
automaton's transitions are followed in a plain loop over Python lists.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ltlsafe.errors import LtlsafeError
from ltlsafe.logic.predicates import nan_error
from ltlsafe.logic.semantics import Trace, label_value

__all__ = ["trace_letters", "trace_states"]


def trace_letters(m: Any, trace: Trace) -> list[np.ndarray]:
    """Per global letter of monitor ``m``, its truth at every step of a trace (bool ``(T,)``).

    ``m`` is a :class:`ltlsafe.logic.Monitor` (not imported: the monitor imports this module).
    """
    steps = len(trace)
    atoms = {x for x in m._atom_names if x is not None}
    bools: dict[str, np.ndarray] = {}
    nums: dict[str, np.ndarray] = {}
    for name in m.atoms:
        col = [label_value(s, name, trace, i) for i, s in enumerate(trace)]
        try:
            if name in atoms:
                bools[name] = np.array([bool(v) for v in col], dtype=bool)
            if name in m._signals:
                nums[name] = np.array(col, dtype=np.float64)
        except (TypeError, ValueError):
            raise LtlsafeError(
                f"label {name!r} has a value that is not a bool or number: {col[:5]!r}"
            ) from None
        if name in nums and np.isnan(nums[name]).any():
            raise nan_error(name, f"step {int(np.flatnonzero(np.isnan(nums[name]))[0])}")
    bits: list[np.ndarray] = []
    for j, atom in enumerate(m._atom_names):
        if atom is not None:
            bits.append(bools[atom])
        else:
            bits.append(np.broadcast_to(m._preds[j].truth(nums), (steps,)))
    return bits


def trace_states(m: Any, trace: Trace) -> tuple[np.ndarray, np.ndarray]:
    """The state after each step of a trace ``(T, n_automata)`` and each step's cost."""
    steps = len(trace)
    if steps == 0:
        raise LtlsafeError("cannot check an empty trace: no verdict is defined on it")
    bits = trace_letters(m, trace)
    states = np.empty((steps, m.n_automata), dtype=np.int32)
    costs = np.zeros(steps, dtype=np.int32)
    for k, t in enumerate(m._tables):
        letters = m._letter(t, bits) if t.positions else np.zeros(steps, dtype=np.intp)
        delta = t.auto.delta.tolist()
        out = t.auto.out.tolist()
        q = t.initial
        col = np.empty(steps, dtype=np.int32)
        cost = np.empty(steps, dtype=np.int32)
        for i, letter in enumerate(letters.tolist()):
            cost[i] = out[q][letter]
            q = delta[q][letter]
            col[i] = q
        states[:, k] = col
        costs += cost
    return states, costs
