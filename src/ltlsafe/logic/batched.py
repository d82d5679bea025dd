"""The batched monitor step over tables widened to every letter bit: few numpy calls per step.

On the batches RL trains with (N = 16 … 1024) a monitor step is a dozen numpy calls on small
arrays, so its cost is the calls' fixed overhead, not the arithmetic. This stepper is laid
out to make few and cheap calls (each choice measured on small batches):

* Every automaton's table is widened from its own letters to all the monitor's letter bits
  and all tables are concatenated, so one letter code per environment serves every
  automaton and one ``take`` steps them all: ``index = ((q + base_k) << G) | code``.
* The ``(n, K)`` state is processed as ``K`` rows of ``n``: numpy's inner loops then run
  along ``n``, not along ``K`` (4x fewer inner-loop calls for ``n = 64``, ``K = 2``); the new
  state is returned as the transpose of such a row-major array, which keeps the next step's
  rows contiguous.
* Indices are intp and 1-D (``take`` converts any other index type first, and a 2-D index
  costs more); constants are arrays of the batch's shape, cached per ``n`` (a Python scalar
  operand costs a conversion on every call); the letter code is summed in uint8 (bool arrays
  view as uint8 for free).
* Per-automaton cost and verdict code are packed into one integer, ``cost * M + code``, so
  the sum over automata is one add per automaton, and the sum is looked up in two small
  tables (summed verdict code → verdict, → cost) instead of being split with shifts.

:class:`ltlsafe.logic.monitor.Monitor` uses this stepper when the widened tables stay small
(:func:`fits`) and its own per-automaton path otherwise.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ltlsafe.logic.predicates import CompiledPredicate, has_nan, nan_error

__all__ = ["GlobalStepper", "fits", "generate_step"]

BatchStep = Callable[[Any, Mapping[str, Any]], tuple[np.ndarray, np.ndarray, np.ndarray]]

MAX_LETTERS = 12
MAX_ENTRIES = 1 << 22
#: Largest packed sum for which the sum → (verdict, cost) tables are built.
MAX_SUM_TABLE = 1 << 16


def fits(n_letters: int, n_states: Sequence[int]) -> bool:
    """Whether the widened tables of a monitor stay small enough for :class:`GlobalStepper`."""
    return n_letters <= MAX_LETTERS and sum(n_states) << n_letters <= MAX_ENTRIES


class GlobalStepper:
    """One monitor's widened tables and its batched step (see the module docstring).

    Args:
        n_letters: ``G``, the monitor's letter bits (global letters).
        delta: per automaton, its ``(n_states, 2**L_k)`` transitions.
        out: per automaton, the cost of each transition.
        positions: per automaton, the global letter of each local bit.
        codes: per automaton, each state's verdict code.
        vlut: summed verdict code → verdict (int8).
        pack_bits: ``M = 2**pack_bits`` exceeds every summed verdict code.
    """

    def __init__(
        self,
        n_letters: int,
        delta: Sequence[np.ndarray],
        out: Sequence[np.ndarray],
        positions: Sequence[Sequence[int]],
        codes: Sequence[np.ndarray],
        vlut: np.ndarray,
        pack_bits: int,
    ) -> None:
        g = self.g = n_letters
        self.k = len(delta)
        pack = 1 << pack_bits
        every = np.arange(1 << g)
        deltas, packed, base = [], [], 0
        self._base: list[int] = []
        for d0, o0, pos, c in zip(delta, out, positions, codes):
            local = np.zeros(1 << g, dtype=np.intp)
            for j, p in enumerate(pos):
                local |= ((every >> p) & 1) << j
            d = d0[:, local]
            deltas.append(d.reshape(-1))
            packed.append((o0[:, local].astype(np.int64) * pack + c[d]).reshape(-1))
            self._base.append(base << g)
            base += d0.shape[0]
        self.delta = np.concatenate(deltas).astype(np.int32)
        self.packed = np.concatenate(packed).astype(np.intp)
        top = int(self.packed.max(initial=0)) * self.k + 1
        self._sum_tables = top <= MAX_SUM_TABLE
        vlut = np.concatenate([vlut, np.zeros(max(0, pack - vlut.size), dtype=vlut.dtype)])
        if self.k == 1 or self._sum_tables:
            sums = np.arange(top if self.k > 1 else int(self.packed.max(initial=0)) + 1)
            self.verdict_of = vlut.take(sums & (pack - 1))
            self.cost_of = (sums >> pack_bits).astype(np.int32)
        if self.k == 1:  # one automaton: its verdict and cost per transition directly
            self.verdict = self.verdict_of.take(self.packed)
            self.cost = self.cost_of.take(self.packed)
        self._pack_bits = pack_bits
        self._vlut = vlut
        self._consts: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._dims = (2,) * g

    def _constants(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``(K, n)`` arrays of the shift ``G`` and of each automaton's table offset."""
        hit = self._consts.get(n)
        if hit is None:
            shift = np.full((self.k, n) if self.k > 1 else n, self.g, dtype=np.intp)
            base = np.repeat(np.asarray(self._base, dtype=np.intp)[:, None], n, axis=1)
            hit = self._consts[n] = (shift, base)
            if len(self._consts) > 64:  # many batch sizes (evaluation tails): keep it bounded
                self._consts.pop(next(iter(self._consts)))
        return hit

    def code(self, bits: Sequence[np.ndarray]) -> np.ndarray:
        """The letter code ``sum_g bits[g] << g`` per environment (intp ``(n,)``)."""
        if len(bits) == 1:
            return bits[0].astype(np.intp)
        # One C call for all bits (bit 0 is the last, least significant, index).
        return np.ravel_multi_index(self._reversed(bits), self._dims)

    @staticmethod
    def _reversed(bits: Sequence[np.ndarray]) -> tuple[np.ndarray, ...]:
        return tuple(bits[::-1])

    def step(
        self, state: np.ndarray, bits: Sequence[np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(new_state, verdict, violations)`` of every environment, as ``Monitor.step``."""
        n = state.shape[0]
        shift, base = self._constants(n)
        if self.k == 1:
            idx = state.reshape(-1).astype(np.intp)
            if bits:
                idx <<= shift
                idx += self.code(bits)
            return self.delta.take(idx).reshape(n, 1), self.verdict.take(idx), self.cost.take(idx)
        idx = state.T.astype(np.intp, order="C")
        if bits:
            idx <<= shift
            idx += self.code(bits)
        idx += base
        flat = idx.reshape(-1)
        packed = self.packed.take(flat).reshape(self.k, n)
        total = packed[0] + packed[1]
        for k in range(2, self.k):
            total += packed[k]
        if self._sum_tables:
            verdict, cost = self.verdict_of.take(total), self.cost_of.take(total)
        else:
            verdict = np.asarray(self._vlut.take(total & ((1 << self._pack_bits) - 1)))
            cost = (total >> self._pack_bits).astype(np.int32)
        # The transpose of a (K, n) row-major array: shape (n, K), rows contiguous.
        return self.delta.take(flat).reshape(self.k, n).T, verdict, cost


def generate_step(
    stepper: GlobalStepper,
    atom_names: Sequence[str | None],
    preds: Mapping[int, CompiledPredicate],
    slow: BatchStep,
) -> BatchStep:
    """A ``Monitor.step`` specialised to one monitor: the common case in straight-line code.

    The common case is a ``(n, K)`` state with ``n >= 2`` and labels that are ``(n,)`` numpy
    arrays, bool for atoms and float64 for signals (what the batched cores produce). The
    generated function checks exactly that, reads each label once, evaluates ``signal OP
    number`` predicates inline and steps :class:`GlobalStepper`'s tables; anything else
    (other dtypes, scalars to broadcast, a missing label, one environment) goes to ``slow``,
    the general step, which gives the same results or the same errors. Saves about a third
    of a step on batches of 64 (the Python between the numpy calls).
    """
    ns: dict[str, Any] = {
        "_slow": slow,
        "_nd": np.ndarray,
        "_B": np.dtype(bool),
        "_F": np.dtype(np.float64),
        "_intp": np.intp,
        "_i32": np.int32,
        "_isnan": math.isnan,
        "_anynan": has_nan,
        "_nan": nan_error,
        "_rmi": np.ravel_multi_index,
        "_dims": (2,) * stepper.g,
        "_cache": stepper._consts,
        "_consts": stepper._constants,
        "_delta": stepper.delta,
        "_packed": stepper.packed,
    }
    atoms = sorted({a for a in atom_names if a is not None})
    signals = sorted({x for p in preds.values() for x in p.signals})
    var = {a: f"v{i}" for i, a in enumerate(atoms)} | {x: f"s{i}" for i, x in enumerate(signals)}
    body: list[str] = []
    if atoms or signals:
        body = ["    try:"]
        body += [f"        {var[a]} = labels[{a!r}]" for a in atoms]
        body += [f"        {var[x]} = labels[{x!r}]" for x in signals if x not in atoms]
        body += ["    except KeyError:", "        return _slow(state, labels)"]
    body += [
        "    if type(state) is not _nd or state.ndim != 2:",
        "        return _slow(state, labels)",
    ]
    body += ["    n, k = state.shape", "    shape = (n,)"]
    conds = [f"k != {stepper.k}", "n < 2"]
    for a in atoms:
        conds.append(f"type({var[a]}) is not _nd or {var[a]}.dtype is not _B")
        conds.append(f"{var[a]}.shape != shape")
    for x in signals:
        if x in atoms:  # both an atom and a signal: the general step converts it
            conds.append("True")
            continue
        conds.append(f"type({var[x]}) is not _nd or {var[x]}.dtype is not _F")
        conds.append(f"{var[x]}.shape != shape")
    body.append("    if (" + "\n            or ".join(conds) + "):")
    body.append("        return _slow(state, labels)")
    for x in signals:  # the one rule: NaN in a signal is bad input
        v = var[x]
        body.append(f"    if (_anynan({v}) if n > 4096 else _isnan({v}.dot({v}))):")
        body.append(f"        raise _nan({x!r})")
    letters = _letter_lines(atom_names, preds, var, ns, body)
    if len(letters) == 1:
        body.append(f"    code = {letters[0]}.astype(_intp)")
    elif letters:
        body.append(f"    code = _rmi(({', '.join(reversed(letters))},), _dims)")
    body += ["    cc = _cache.get(n)", "    if cc is None:", "        cc = _consts(n)"]
    body += _table_lines(stepper, bool(letters), ns)
    code = "def step(state, labels):\n" + "\n".join(body) + "\n"
    exec(compile(code, "<ltlsafe.logic.batched>", "exec"), ns)  # noqa: S102
    fn: BatchStep = ns["step"]
    return fn


def _letter_lines(
    atom_names: Sequence[str | None],
    preds: Mapping[int, CompiledPredicate],
    var: Mapping[str, str],
    ns: dict[str, Any],
    body: list[str],
) -> list[str]:
    """Lines computing each predicate letter; returns every letter's bool-array variable."""
    letters: list[str] = []
    for j, name in enumerate(atom_names):
        if name is not None:
            letters.append(var[name])
            continue
        p = preds[j]
        fast = p._fast
        if fast is not None:
            compare, sig, value, left = fast
            ns[f"_cmp{j}"], ns[f"_c{j}"] = compare, value
            a, b = (var[sig], f"_c{j}") if left else (f"_c{j}", var[sig])
            body.append(f"    b{j} = _cmp{j}({a}, {b})")
        else:
            ns[f"_p{j}"] = p
            mapping = "{" + ", ".join(f"{x!r}: {var[x]}" for x in p.signals) + "}"
            body.append(f"    b{j} = _p{j}.truth_of_floats({mapping})")
        letters.append(f"b{j}")
    return letters


def _table_lines(stepper: GlobalStepper, has_code: bool, ns: dict[str, Any]) -> list[str]:
    """Lines stepping the widened tables (see :meth:`GlobalStepper.step`)."""
    k = stepper.k
    if k == 1:
        ns["_verd"], ns["_cost"] = stepper.verdict, stepper.cost
        lines = ["    idx = state.reshape(-1).astype(_intp)"]
        if has_code:
            lines += ["    idx <<= cc[0]", "    idx += code"]
        lines.append("    return _delta.take(idx).reshape(n, 1), _verd.take(idx), _cost.take(idx)")
        return lines
    lines = ["    idx = state.T.astype(_intp, order='C')"]
    if has_code:
        lines += ["    idx <<= cc[0]", "    idx += code"]
    lines += ["    idx += cc[1]", "    flat = idx.reshape(-1)"]
    lines += [f"    pk = _packed.take(flat).reshape({k}, n)", "    tot = pk[0] + pk[1]"]
    lines += [f"    tot += pk[{i}]" for i in range(2, k)]
    if stepper._sum_tables:
        ns["_vof"], ns["_cof"] = stepper.verdict_of, stepper.cost_of
        result = "_vof.take(tot), _cof.take(tot)"
    else:
        ns["_vlut"] = stepper._vlut
        mask, bits = (1 << stepper._pack_bits) - 1, stepper._pack_bits
        result = f"_vlut.take(tot & {mask}), (tot >> {bits}).astype(_i32)"
    lines.append(f"    return _delta.take(flat).reshape({k}, n).T, {result}")
    return lines
