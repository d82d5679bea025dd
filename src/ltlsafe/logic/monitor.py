"""The compiled, vectorised LTLf monitor: one numpy call advances N environments.

:func:`compile` turns a formula into a :class:`Monitor` holding one minimal DFA per top-level
conjunct (see :mod:`ltlsafe.logic.automaton`). The monitor itself is stateless: its state is
an ``int32`` array of shape ``(n, n_automata)`` that callers keep, so one monitor serves any
number of environments, online (training) and offline (:meth:`Monitor.check`).

Per step, for each automaton: pack the letter (bit ``j`` = truth of its ``j``-th atom or
predicate) from the label arrays, then ``q = delta[q, letter]`` and read the verdict and cost
tables. The combined verdict is VIOLATED if any automaton is doomed, SATISFIED if all are
certain, else PENDING. Costs (``violations``) are summed over automata; see the automaton
module for the exact definition (for ``G ψ``: one per step whose instance of ψ fails, so the
summed cost of ``G !collision`` is the number of collision steps).

Episode ends: feed the final step's labels (Gymnasium's autoreset hands the next episode's
first observation together with ``done``: step the monitor on the labels of the finishing
step *before* calling :meth:`Monitor.reset` for the new episode — the caller's business),
then call :meth:`Monitor.final` with ``truncated`` saying whether the episode was cut by a
time limit (a prefix: open obligations stay PENDING) or ended (a complete trace: LTLf
acceptance). An environment that has not been stepped since reset has no verdict (PENDING):
there is none on an empty trace.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence

import numpy as np

from ltlsafe.errors import LtlsafeError
from ltlsafe.logic.automaton import (
    DEFAULT_MAX_STATES,
    Automaton,
    Letter,
    compile_automata,
)
from ltlsafe.logic.batched import GlobalStepper, fits, generate_step
from ltlsafe.logic.predicates import (
    CompiledPredicate,
    check_signal,
    compile_predicate,
    get_label,
    missing_label,
    nan_error,
    signal_names,
)
from ltlsafe.logic.robustness import Robustness, RobustnessTracker
from ltlsafe.logic.scalar import ScalarParts, StepFn, build_step, fmin
from ltlsafe.logic.semantics import Trace
from ltlsafe.logic.syntax import (
    Atom,
    Const,
    Formula,
    Iff,
    Implies,
    Not,
    Predicate,
    Xor,
)
from ltlsafe.logic.traces import trace_states
from ltlsafe.logic.verdict import Run, Verdict

__all__ = ["Monitor", "Robustness", "RobustnessTracker", "Run", "Verdict", "compile"]


def _polarities(f: Formula, pos: bool, out: dict[Predicate, set[bool]]) -> None:
    """Record under which polarities (in negation normal form) each predicate occurs.

    Iterative, so very long conjunctions do not hit the recursion limit.
    """
    stack: list[tuple[Formula, bool]] = [(f, pos)]
    seen: set[tuple[int, bool]] = set()  # xor/iff visit each side twice: no 2**n walk
    while stack:
        g, p = stack.pop()
        if (id(g), p) in seen:
            continue
        seen.add((id(g), p))
        if isinstance(g, Predicate):
            out.setdefault(g, set()).add(p)
        elif isinstance(g, (Atom, Const)):
            continue
        elif isinstance(g, Not):
            stack.append((g.operand, not p))
        elif isinstance(g, Implies):
            stack += [(g.left, not p), (g.right, p)]
        elif isinstance(g, (Xor, Iff)):
            stack += [(g.left, p), (g.left, not p), (g.right, p), (g.right, not p)]
        elif hasattr(g, "left"):  # And, Or, Until, Release, WeakUntil, StrongRelease
            stack += [(g.left, p), (g.right, p)]  # type: ignore[union-attr]
        else:  # Next, Finally, Globally
            stack.append((g.operand, p))  # type: ignore[union-attr]


class _Table:
    """Flattened tables of one automaton, laid out for fast ``np.take``."""

    def __init__(self, auto: Automaton, positions: list[int]):
        self.auto = auto
        self.positions = positions  # global letter index of each local bit
        self.n_letters = auto.delta.shape[1]
        self.delta = np.ascontiguousarray(auto.delta.reshape(-1), dtype=np.int32)
        self.out = np.ascontiguousarray(auto.out.reshape(-1), dtype=np.int32)
        self.verdicts = auto.verdicts
        self.accepting_end = auto.accepting_end
        self.initial = auto.initial
        self.packed = np.zeros(0, dtype=np.int64)  # set by Monitor._build_fast_tables


class Monitor:
    """A compiled formula: vectorised DFA tables for N environments at once.

    Build one with :func:`compile`. All methods are pure: the state is the caller's array
    (or, for one environment, the caller's tuple: :meth:`step_one`).

    Attributes:
        formula: the formula monitored.
        automata: one :class:`~ltlsafe.logic.automaton.Automaton` per top-level conjunct.
        atoms: every label name the formula reads (Boolean atoms and numeric signals), sorted.
        n_automata: number of automata (columns of the state array).
        n_states: states per automaton.
    """

    def __init__(self, formula: Formula, automata: Sequence[Automaton]):
        if not automata:
            raise LtlsafeError("a monitor needs at least one automaton")
        self.formula = formula
        self.automata = tuple(automata)
        letters: list[Letter] = []
        index: dict[Letter, int] = {}
        for a in self.automata:
            for x in a.letters:
                if x not in index:
                    index[x] = len(letters)
                    letters.append(x)
        self._letters = tuple(letters)
        self._atom_names = [x.name if isinstance(x, Atom) else None for x in letters]
        self._preds: dict[int, CompiledPredicate] = {
            j: compile_predicate(x) for j, x in enumerate(letters) if isinstance(x, Predicate)
        }
        self._signals = signal_names(list(self._preds.values()))
        names = {x.name for x in letters if isinstance(x, Atom)} | set(self._signals)
        self.atoms: tuple[str, ...] = tuple(sorted(names))
        self._tables = [_Table(a, [index[x] for x in a.letters]) for a in self.automata]
        self.n_automata = len(self.automata)
        self.n_states: tuple[int, ...] = tuple(a.n_states for a in self.automata)
        self._initial = np.array([a.initial for a in self.automata], dtype=np.int32)
        self._initial_one: tuple[int, ...] = tuple(int(a.initial) for a in self.automata)
        self._build_fast_tables()
        pol: dict[Predicate, set[bool]] = {}
        _polarities(formula, True, pol)
        self._margin_preds = [
            (compile_predicate(p), 1.0 if True in s else -1.0) for p, s in pol.items()
        ]
        self._margin_signals = signal_names([p for p, _ in self._margin_preds])

    def __repr__(self) -> str:
        return f"Monitor({self.formula!r}, n_states={self.n_states})"

    def _build_fast_tables(self) -> None:
        """Precompute the tables :meth:`step` reads, so a step is a few numpy calls.

        Verdicts are combined by summing per-automaton codes (pending 0, satisfied 1,
        violated K+1, for K automata) and looking the sum up: VIOLATED if any automaton is
        doomed, SATISFIED if all are certain, else PENDING.
        """
        k_count = self.n_automata
        viol_code = k_count + 1
        codes = []
        for t in self._tables:
            v = t.verdicts.astype(np.int64)  # int8 would overflow for more than 126 automata
            codes.append(np.where(v == 2, viol_code, v))
        self._sbase = np.concatenate([[0], np.cumsum([c.size for c in codes])[:-1]]).astype(
            np.int64
        )
        self._vcode = np.concatenate(codes)
        self._vcode_list = [c.tolist() for c in codes]
        total = np.arange(k_count * viol_code + 1)
        lut = np.where(total >= viol_code, 2, np.where(total == k_count, 1, 0))
        self._vlut = lut.astype(np.int8)
        self._vlut_list: list[int] = self._vlut.tolist()
        # Per transition, cost and the verdict code of the target packed into one integer,
        # cost * M + code: packed values add up across automata, so one take per automaton
        # and one divmod at the end give both the summed cost and the summed verdict code.
        # A power of two, so the step splits the sum with a shift and a mask.
        self._pack_bits = (k_count * viol_code).bit_length()
        self._pack = 1 << self._pack_bits
        max_cost = sum(int(t.out.max(initial=0)) for t in self._tables)
        wide = (max_cost + 1) * self._pack >= 1 << 31
        self._packed_dtype = np.int64 if wide else np.int32
        for t, c in zip(self._tables, codes):
            t.packed = (t.out.astype(np.int64) * self._pack + c[t.delta]).astype(self._packed_dtype)
        self._global: GlobalStepper | None = None
        if fits(len(self._letters), self.n_states):
            self._global = GlobalStepper(
                len(self._letters),
                [t.auto.delta for t in self._tables],
                [t.auto.out for t in self._tables],
                [t.positions for t in self._tables],
                codes,
                self._vlut,
                self._pack_bits,
            )
        self._install_generated_step()

    def _install_generated_step(self) -> None:
        if self._global is not None:
            # Instance attribute: later calls of ``monitor.step`` run the generated code.
            self.__dict__["step"] = generate_step(
                self._global, self._atom_names, self._preds, self._step_general
            )

    def __getstate__(self) -> dict[str, object]:
        """The state to pickle: without the generated functions (rebuilt on load)."""
        state = dict(self.__dict__)
        for name in ("step", "step_one", "_step_fn"):
            state.pop(name, None)
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._install_generated_step()

    # ------------------------------------------------------------------ state and step
    def reset(self, n: int) -> np.ndarray:
        """Initial state for ``n`` environments: int32 array ``(n, n_automata)``."""
        if int(n) != n or n < 0:
            raise LtlsafeError(f"reset(n) needs a count n >= 0, got {n!r}")
        return np.tile(self._initial, (int(n), 1))

    def _bits(self, labels: Mapping[str, object], n: int) -> list[np.ndarray]:
        """Per global letter, its truth in every environment (bool ``(n,)``)."""
        # Each signal is read (and checked for NaN) once, however many predicates read it.
        sig = {s: check_signal(get_label(labels, s), s) for s in self._signals}
        bits: list[np.ndarray] = []
        shape = (n,)
        for j, name in enumerate(self._atom_names):
            if name is not None:
                arr = get_label(labels, name)
                if arr.dtype != np.bool_:
                    arr = arr.astype(bool)
            else:
                arr = self._preds[j].truth_of_floats(sig)
            if arr.shape != shape:
                if arr.ndim == 0 or arr.shape == (1,):
                    arr = np.broadcast_to(arr.reshape(()), shape)
                else:
                    what = name if name is not None else repr(self._letters[j])
                    raise LtlsafeError(
                        f"label {what} has shape {arr.shape}; the monitor state is for "
                        f"{n} environments, so it must have shape ({n},)"
                    )
            bits.append(arr)
        return bits

    def _letter(self, t: _Table, bits: list[np.ndarray]) -> np.ndarray:
        pos = t.positions
        if not pos:
            return np.zeros(bits[0].shape[0] if bits else 0, dtype=np.intp)
        letter = bits[pos[0]].astype(np.intp)
        for j in range(1, len(pos)):
            letter += bits[pos[j]].astype(np.intp) << j
        return letter

    def step(
        self, state: np.ndarray, labels: Mapping[str, object]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance every environment by one step.

        Args:
            state: ``(n, n_automata)`` int32, from :meth:`reset` or a previous step (not
                modified).
            labels: name → ``(n,)`` array (bool for atoms, numbers for signals); extra keys
                are ignored.

        Returns:
            ``(new_state, verdict, violations)``: the new state, the online verdict
            (int8 ``(n,)`` of :class:`Verdict` values) and the violations counted at this
            step (int32 ``(n,)``).

        Raises:
            LabelError: a label the formula reads is missing (the message lists those given).
            LtlsafeError: a signal is NaN (bad input, docs/logic.md), or a label's shape is
                not ``(n,)``.
        """
        return self._step_general(state, labels)

    def _step_general(
        self, state: np.ndarray, labels: Mapping[str, object]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`step` for any input (the generated fast step falls back to it)."""
        state = np.asarray(state)
        if state.ndim != 2 or state.shape[1] != self.n_automata:
            raise LtlsafeError(
                f"monitor state must have shape (n, {self.n_automata}), got {state.shape}"
            )
        n = state.shape[0]
        if n == 1:  # one environment: the plain-Python step beats ~10 numpy calls
            q, v, c = self.step_one(tuple(state[0].tolist()), self._labels_one(labels))
            return (
                np.array([q], dtype=np.int32),
                np.array([v], dtype=np.int8),
                np.array([c], dtype=np.int32),
            )
        bits = self._bits(labels, n)
        if self._global is not None:
            return self._global.step(state, bits)
        return self._step_local(state, [b.astype(np.intp) for b in bits])

    def _step_local(
        self, state: np.ndarray, bits: list[np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per automaton, its own letter from its own bits (many letters: no wide tables)."""
        n = state.shape[0]
        new = np.empty((n, self.n_automata), dtype=np.int32)
        packed: np.ndarray | None = None
        for k, t in enumerate(self._tables):
            idx = np.multiply(state[:, k], t.n_letters, dtype=np.intp)
            for j, g in enumerate(t.positions):
                idx += bits[g] << j if j else bits[g]
            new[:, k] = t.delta.take(idx)
            if packed is None:
                packed = t.packed.astype(np.int64).take(idx)
            else:
                packed += t.packed.take(idx)
        assert packed is not None  # a monitor has at least one automaton
        cost, vsum = np.divmod(packed, self._pack)
        return new, self._vlut.take(vsum), cost.astype(np.int32)

    def _labels_one(self, labels: Mapping[str, object]) -> dict[str, object]:
        """The labels of one environment as Python scalars (from ``(1,)`` arrays or scalars)."""
        out: dict[str, object] = {}
        for name in self.atoms:
            arr = get_label(labels, name)
            if arr.shape not in ((), (1,)):
                raise LtlsafeError(
                    f"label {name} has shape {arr.shape}; the monitor state is for 1 "
                    "environment, so it must have shape (1,)"
                )
            out[name] = arr.item()
        return out

    # ------------------------------------------------------------------ one environment
    def reset_one(self) -> tuple[int, ...]:
        """Initial state of one environment for :meth:`step_one`: a tuple, one int per automaton."""
        return self._initial_one

    def step_one(
        self, state: tuple[int, ...], labels: Mapping[str, object]
    ) -> tuple[tuple[int, ...], int, int]:
        """Advance one environment by one step, in plain Python (no numpy call).

        The same transition as :meth:`step` on a batch of one — same new state, verdict and
        violations — at a fraction of the cost (see :mod:`ltlsafe.logic.scalar`).

        Args:
            state: from :meth:`reset_one` or a previous :meth:`step_one` (a tuple: pure).
            labels: name → Python bool / number (numpy scalars work too); extra keys are
                ignored.

        Returns:
            ``(new_state, verdict, violations)`` with the verdict an int of :class:`Verdict`.

        Raises:
            LabelError: a label the formula reads is missing.
            LtlsafeError: a signal is NaN or not a number.
        """
        return self._scalar_step()(state, labels)

    def one_step_function(self) -> StepFn:
        """The function :meth:`step_one` runs (generated for this formula); calling it
        directly saves a method call per step, which a caller stepping one environment in
        a loop may want."""
        return self._scalar_step()

    def _scalar_step(self) -> StepFn:
        fn: StepFn | None = self.__dict__.get("_step_fn")
        if fn is None:
            parts = ScalarParts(
                atom_names=self._atom_names,
                preds=self._preds,
                positions=[t.positions for t in self._tables],
                delta=[t.auto.delta for t in self._tables],
                out=[t.auto.out for t in self._tables],
                vcode=self._vcode_list,
                verdicts=[t.verdicts for t in self._tables],
                vlut=self._vlut_list,
            )
            fn = build_step(parts)
            self.__dict__["_step_fn"] = fn
            # Later calls find the generated function itself: one Python call per step.
            self.__dict__["step_one"] = fn
        return fn

    def verdict_one(self, state: tuple[int, ...]) -> int:
        """Online verdict of one environment's state, as :meth:`step_one` returned it."""
        codes = self._vcode_list
        return self._vlut_list[sum(codes[k][q] for k, q in enumerate(state))]

    def final_one(self, state: tuple[int, ...], *, truncated: bool) -> int:
        """:meth:`final` for one environment (an int of :class:`Verdict`)."""
        if state[0] == self._initial_one[0]:
            return int(Verdict.PENDING)
        if truncated:
            return self.verdict_one(state)
        ok = all(t.accepting_end[q] for t, q in zip(self._tables, state))
        return int(Verdict.SATISFIED if ok else Verdict.VIOLATED)

    def final_violations_one(self, state: tuple[int, ...]) -> int:
        """:meth:`final_violations` for one environment."""
        return sum(int(t.auto.open_violations[q]) for t, q in zip(self._tables, state))

    def margin_one(self, labels: Mapping[str, object]) -> float:
        """:meth:`margin` for one environment's labels (Python scalars), as a float."""
        values: dict[str, float] = {}
        for name in self._margin_signals:
            try:
                v = float(labels[name])  # type: ignore[arg-type]
            except KeyError:
                raise missing_label(labels, name) from None
            if v != v:
                raise nan_error(name)
            values[name] = v
        result = float("inf")
        for i, (p, sign) in enumerate(self._margin_preds):
            m = p.margin_scalar(values) * sign
            result = m if i == 0 else fmin(result, m)
        return result

    def verdict(self, state: np.ndarray) -> np.ndarray:
        """Online verdict of a state (int8 ``(n,)``), as :meth:`step` returned it."""
        state = np.asarray(state)
        return self._vlut.take(self._vcode.take(state + self._sbase).sum(axis=1))

    def final(self, state: np.ndarray, *, truncated: bool | np.ndarray) -> np.ndarray:
        """End-of-episode verdict after the last step was fed.

        Args:
            state: ``(n, n_automata)`` state after the last step.
            truncated: True (or a bool ``(n,)`` array) for an episode cut by a time limit:
                the trace is a prefix and the online verdict is returned (PENDING unless
                already decided). False for a terminated episode: the trace is complete and
                the verdict is LTLf acceptance (SATISFIED or VIOLATED).

        Returns:
            int8 ``(n,)`` of :class:`Verdict` values; PENDING for an environment never
            stepped since reset (no verdict on an empty trace).
        """
        state = np.asarray(state)
        acc = np.ones(state.shape[0], dtype=bool)
        for k, t in enumerate(self._tables):
            acc &= t.accepting_end[state[:, k]]
        done = np.where(acc, np.int8(Verdict.SATISFIED), np.int8(Verdict.VIOLATED))
        trunc = np.broadcast_to(np.asarray(truncated, dtype=bool), done.shape)
        out = np.where(trunc, self.verdict(state), done).astype(np.int8)
        out[state[:, 0] == self._tables[0].initial] = Verdict.PENDING
        return out

    def final_violations(self, state: np.ndarray) -> np.ndarray:
        """Violations a *complete* trace ending now adds (open ``G ψ`` instances that fail).

        :meth:`step` counts an instance when it is decided online; an instance still open
        when a terminated episode ends (e.g. a request with its deadline past the end) is
        decided only then. Add this to the summed cost if you want those counted too.
        """
        state = np.asarray(state)
        total = np.zeros(state.shape[0], dtype=np.int32)
        for k, t in enumerate(self._tables):
            total += t.auto.open_violations[state[:, k]]
        return total

    # ------------------------------------------------------------------ robustness
    def margin(self, labels: Mapping[str, object]) -> np.ndarray:
        """Robustness margin of the current step, float64 ``(n,)`` (positive = satisfied).

        The minimum over the formula's numeric predicates of each one's signed margin (see
        :mod:`ltlsafe.logic.predicates`), oriented by its polarity in negation normal form:
        a predicate occurring only negated contributes the negated margin (a predicate
        occurring with both polarities contributes its positive margin). For a spec whose
        predicates sit under ``G`` this is the per-step robustness of the invariant; use
        :class:`RobustnessTracker` for the running min/max. ``+inf`` when the formula has no
        numeric predicate.

        Raises:
            LtlsafeError: a signal is NaN (bad input).
        """
        n = 1
        for v in labels.values():
            shape = np.shape(v)  # type: ignore[call-overload]
            n = shape[0] if shape else 1
            break
        if not self._margin_preds:
            return np.full(n, np.inf)
        sig = {s: check_signal(get_label(labels, s), s) for s in self._margin_signals}
        result: np.ndarray | None = None
        for p, sign in self._margin_preds:
            m = p.margin(sig) * sign
            result = m if result is None else np.minimum(result, m)
        assert result is not None
        if result.ndim == 0:  # predicates over constants only: one margin for every copy
            return np.full(n, float(result))
        return result.astype(np.float64, copy=False)

    # ------------------------------------------------------------------ recorded traces
    def run(self, trace: Trace, *, truncated: bool = False) -> Run:
        """Run a recorded trace step by step: per-step verdicts, violations, margins.

        Args:
            trace: non-empty sequence of mappings name → bool | number (extra keys ignored).
            truncated: whether the trace is a prefix (time-limit cut) rather than complete.

        Raises:
            LtlsafeError: the trace is empty, or a signal is NaN (the message names the step).
            LabelError: a step lacks a label the formula reads.
        """
        states, costs = trace_states(self, trace)
        steps = len(trace)
        verdicts = self.verdict(states)
        if self._margin_preds:
            num: dict[str, np.ndarray] = {}
            for name in self._margin_signals:
                num[name] = np.array([float(s[name]) for s in trace], dtype=np.float64)
            margins = np.broadcast_to(self.margin(num), (steps,)).copy()
        else:
            margins = np.full(steps, np.inf)
        final = Verdict(int(self.final(states[-1:], truncated=truncated)[0]))
        return Run(verdicts, costs, margins, final)

    def check(self, trace: Trace, *, truncated: bool = False) -> Verdict:
        """Verdict of a recorded episode.

        Args:
            trace: non-empty sequence of mappings name → bool | number (extra keys ignored).
            truncated: False (default): the trace is a complete episode and the verdict is
                LTLf acceptance (never PENDING). True: the trace is a prefix; the verdict is
                PENDING unless every continuation satisfies / violates.

        Raises:
            LtlsafeError: the trace is empty, or a signal is NaN (the message names the step).
            LabelError: a step lacks a label the formula reads (the message lists the labels
                the trace has).
        """
        states, _ = trace_states(self, trace)
        return Verdict(int(self.final(states[-1:], truncated=truncated)[0]))


@functools.lru_cache(maxsize=256)
def _compile_cached(formula: Formula, max_states: int, split: bool, counting: str) -> Monitor:
    autos = compile_automata(formula, max_states=max_states, split=split, counting=counting)
    return Monitor(formula, autos)


def compile(
    formula: str | Formula,
    *,
    max_states: int = DEFAULT_MAX_STATES,
    split: bool = True,
    counting: str = "instances",
) -> Monitor:
    """Compile a formula (text or AST) into a vectorised :class:`Monitor`.

    Args:
        formula: LTL text (parsed with :func:`ltlsafe.logic.parse`) or a formula AST.
        max_states: the largest automaton allowed per conjunct; a larger one raises
            :class:`~ltlsafe.errors.LtlsafeError` naming the size reached.
        split: one automaton per top-level conjunct (default) or one for the whole formula.
        counting: violation counting of ``G ψ`` conjuncts: ``"instances"`` (exact, the
            default), ``"restart"`` or ``"first"`` (see :mod:`ltlsafe.logic.automaton`);
            the cheaper modes give smaller automata (fewer ``n_states`` for product
            observations).

    Returns:
        The monitor (compiled monitors are cached per formula; they are immutable).

    Raises:
        LTLSyntaxError: the text does not parse.
        LtlsafeError: the automaton is too large or the formula reads too many atoms.
    """
    if isinstance(formula, str):
        from ltlsafe.logic.parser import parse  # the parser is another module's concern

        formula = parse(formula)
    try:
        hash(formula)
    except RecursionError:  # a very deep AST (thousands of nested clauses): skip the cache
        autos = compile_automata(formula, max_states=max_states, split=split, counting=counting)
        return Monitor(formula, autos)
    return _compile_cached(formula, int(max_states), bool(split), str(counting))
