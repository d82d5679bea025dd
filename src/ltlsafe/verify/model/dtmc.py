"""The DTMC type every checker takes, and its validation.

A :class:`DTMC` is a row-stochastic sparse matrix, an initial distribution, Boolean labels
and non-negative *state* rewards (earned when a state is left, the PRISM/Storm convention for
``R=? [F φ]`` and ``R=? [C<=k]``). It is validated on construction because stormpy checks
neither that rows sum to one (stormpy #337) nor that rewards are non-negative (stormpy #30),
and a silently wrong chain gives silently wrong probabilities.

PRISM files (explicit ``.tra``/``.lab``/``.srew`` and PRISM-language ``.pm``/``.props``) are
read and written by :mod:`ltlsafe.verify.model.prism_io`.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import scipy.sparse as sp

from ltlsafe.errors import LtlsafeError

ROW_SUM_TOLERANCE = 1e-9
"""How far a row (and the initial distribution) may sum away from 1."""

RESERVED_LABELS = ("init", "deadlock")
"""PRISM defines these itself; a DTMC's own labels may not use them."""

#: PRISM's reserved words (the token list of PRISM 4.10's parser). PRISM refuses them as
#: label and reward names even when quoted (``label "F"`` is a syntax error), in its
#: explicit ``.lab`` files and in the PRISM language, so a DTMC refuses them too.
_KEYWORD_TEXT = (
    "A bool clock const ctmc C double dtmc E endinit endinvariant endmodule "
    "endobservables endrewards endsystem false formula filter func F global G init "
    "invariant I int label maxmax maxmin max mdp minmax minmin min module X "
    "nondeterministic observable observables Pmaxmax Pmaxmin Pmax Pminmax Pminmin Pmin P "
    "pomdp popta probabilistic prob pta rate rewards Rmaxmax Rmaxmin Rmax Rminmax Rminmin "
    "Rmin R S stochastic system true U W"
)
PRISM_KEYWORDS = frozenset(_KEYWORD_TEXT.split())

_NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


class DTMCError(LtlsafeError, ValueError):
    """A DTMC (or a file describing one) is malformed; the message names the state or line."""


def _check_name(kind: str, name: str) -> None:
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise DTMCError(
            f"invalid {kind} name {name!r}: use a PRISM identifier "
            "(a letter or _ followed by letters, digits, _)"
        )
    if kind == "label" and name in RESERVED_LABELS:
        raise DTMCError(
            f"label name {name!r} is reserved by PRISM ({', '.join(RESERVED_LABELS)}); "
            "the initial states are given by `initial`"
        )
    if name in PRISM_KEYWORDS:
        raise DTMCError(
            f"{kind} name {name!r} is a PRISM keyword, which PRISM refuses as a name even "
            f"quoted; rename it (e.g. {kind}_{name})"
        )


class DTMC:
    """A validated discrete-time Markov chain with labels and state rewards.

    Args:
        transitions: ``(n, n)`` row-stochastic matrix (any scipy sparse or dense array;
            stored as a canonical ``csr_array`` of float64, duplicate entries summed,
            explicit zeros dropped).
        initial: ``(n,)`` initial distribution (non-negative, sums to 1).
        labels: label name → ``(n,)`` bool array (PRISM identifiers; not ``init``).
        rewards: reward-structure name → ``(n,)`` state rewards, finite and non-negative.
        state_keys: optional per-state description (length ``n``) for reading states back,
            e.g. the abstract observation a state stands for.
        counts: optional ``(n, n)`` sparse matrix of observed transition counts (kept for
            confidence bounds from trajectory-built chains).

    Raises:
        DTMCError: naming the offending state, row, label or reward.
    """

    __slots__ = ("transitions", "initial", "labels", "rewards", "state_keys", "counts")

    def __init__(
        self,
        transitions: Any,
        initial: Any,
        labels: Mapping[str, Any] | None = None,
        rewards: Mapping[str, Any] | None = None,
        state_keys: Sequence[Any] | np.ndarray | None = None,
        counts: Any = None,
    ) -> None:
        matrix = sp.csr_array(transitions, dtype=np.float64)
        if matrix.ndim != 2 or matrix.shape[0] != matrix.shape[1]:
            raise DTMCError(f"transitions must be a square (n, n) matrix, got shape {matrix.shape}")
        matrix.sum_duplicates()
        matrix.eliminate_zeros()
        matrix.sort_indices()
        n = matrix.shape[0]
        if n == 0:
            raise DTMCError("a DTMC needs at least one state (transitions has shape (0, 0))")
        self.transitions: sp.csr_array = matrix
        self.initial: np.ndarray = np.asarray(initial, dtype=np.float64).reshape(-1)
        self.labels: dict[str, np.ndarray] = {
            name: np.asarray(values, dtype=bool).reshape(-1)
            for name, values in (labels or {}).items()
        }
        self.rewards: dict[str, np.ndarray] = {
            name: np.asarray(values, dtype=np.float64).reshape(-1)
            for name, values in (rewards or {}).items()
        }
        self.state_keys = state_keys
        self.counts: sp.csr_array | None = (
            None if counts is None else sp.csr_array(counts, dtype=np.float64)
        )
        self._validate()

    @classmethod
    def _from_trusted_parts(
        cls,
        transitions: sp.csr_array,
        initial: np.ndarray,
        labels: dict[str, np.ndarray],
        rewards: dict[str, np.ndarray],
        *,
        counts: sp.csr_array | None = None,
    ) -> DTMC:
        """Internal constructor for builders whose output is valid *by construction*.

        Skips the O(nnz) numeric checks and the canonicalisation (the matrix is taken as
        is); the shape and name checks still run. Only for callers that guarantee, by how
        they build the parts (see :func:`ltlsafe.verify.build.from_trajectories.
        build_dtmc_from_trajectories`, whose tests also run the full validation on its
        output):

        * ``transitions`` is a canonical float64 ``csr_array`` (sorted indices, no
          duplicates, no explicit zeros);
        * every row has a successor, its entries are finite and positive and sum to 1
          within ``ROW_SUM_TOLERANCE`` (e.g. counts divided by their row total);
        * ``initial`` is a float64 ``(n,)`` distribution; labels are bool and rewards
          float64 ``(n,)`` arrays, rewards finite and non-negative.
        """
        self = cls.__new__(cls)
        self.transitions = transitions
        self.initial = initial
        self.labels = labels
        self.rewards = rewards
        self.state_keys = None
        self.counts = counts
        self._validate(numeric=False)
        return self

    # ------------------------------------------------------------------ validation
    def _validate(self, *, numeric: bool = True) -> None:
        n = self.n_states
        if numeric:
            self._validate_numbers()
        if self.initial.shape != (n,):
            raise DTMCError(f"initial must have shape ({n},), got {self.initial.shape}")
        if numeric:
            self._validate_initial()
        for name, values in self.labels.items():
            _check_name("label", name)
            if values.shape != (n,):
                raise DTMCError(f"label {name!r} has shape {values.shape}, expected ({n},)")
        for name, values in self.rewards.items():
            _check_name("reward", name)
            if values.shape != (n,):
                raise DTMCError(f"reward {name!r} has shape {values.shape}, expected ({n},)")
            if not numeric:
                continue
            bad_r = np.flatnonzero(~np.isfinite(values) | (values < 0))
            if bad_r.size:
                state = int(bad_r[0])
                raise DTMCError(
                    f"reward {name!r} of state {state} is {float(values[state])!r}; state rewards "
                    "must be finite and non-negative (Storm and PRISM require it)"
                )
        if self.state_keys is not None and len(self.state_keys) != n:
            raise DTMCError(f"state_keys has length {len(self.state_keys)}, expected {n}")
        if self.counts is not None and self.counts.shape != (n, n):
            raise DTMCError(f"counts has shape {self.counts.shape}, expected ({n}, {n})")

    def _validate_numbers(self) -> None:
        data = self.transitions.data
        if not np.all(np.isfinite(data)):
            row = int(
                np.searchsorted(
                    self.transitions.indptr, np.flatnonzero(~np.isfinite(data))[0], "right"
                )
                - 1
            )
            raise DTMCError(f"row {row} (state {row}) has a non-finite transition probability")
        if np.any(data < 0):
            k = int(np.flatnonzero(data < 0)[0])
            row = int(np.searchsorted(self.transitions.indptr, k, "right") - 1)
            col = int(self.transitions.indices[k])
            raise DTMCError(
                f"row {row} (state {row}) has a negative transition probability "
                f"{float(data[k])!r} to state {col}"
            )
        empty = np.flatnonzero(np.diff(self.transitions.indptr) == 0)
        if empty.size:
            raise DTMCError(
                f"state {int(empty[0])} has no successor ({empty.size} such state(s)); "
                "give absorbing states a self-loop with probability 1"
            )
        # Every row is non-empty (checked above), so reduceat over the row starts is the row
        # sums, without scipy's sparse-reduction overhead.
        sums = np.add.reduceat(data, self.transitions.indptr[:-1])
        bad = np.flatnonzero(np.abs(sums - 1.0) > ROW_SUM_TOLERANCE)
        if bad.size:
            row = int(bad[0])
            raise DTMCError(
                f"row {row} (state {row}) sums to {float(sums[row])!r}, not 1 within "
                f"{ROW_SUM_TOLERANCE:g} ({bad.size} bad row(s))"
            )

    def _validate_initial(self) -> None:
        if not np.all(np.isfinite(self.initial)) or np.any(self.initial < 0):
            state = int(np.flatnonzero(~(np.isfinite(self.initial) & (self.initial >= 0)))[0])
            raise DTMCError(
                f"initial distribution has an invalid probability {float(self.initial[state])!r} "
                f"at state {state} (must be finite and >= 0)"
            )
        total = float(self.initial.sum())
        if abs(total - 1.0) > ROW_SUM_TOLERANCE:
            raise DTMCError(f"initial distribution sums to {total!r}, not 1")

    # ------------------------------------------------------------------ basic facts
    @property
    def n_states(self) -> int:
        """Number of states."""
        return int(self.transitions.shape[0])

    @property
    def n_transitions(self) -> int:
        """Number of non-zero transition probabilities."""
        return int(self.transitions.nnz)

    @property
    def initial_states(self) -> np.ndarray:
        """Indices of the states with positive initial probability (int64, sorted)."""
        return np.flatnonzero(self.initial > 0)

    def reachable(self) -> np.ndarray:
        """Bool mask of the states reachable from the initial states."""
        seen = np.zeros(self.n_states, dtype=bool)
        frontier = self.initial_states
        seen[frontier] = True
        indptr, indices = self.transitions.indptr, self.transitions.indices
        while frontier.size:
            # Vectorised BFS layer: gather every successor of the frontier at once.
            starts, ends = indptr[frontier], indptr[frontier + 1]
            lengths = ends - starts
            offsets = np.repeat(starts - np.cumsum(lengths) + lengths, lengths)
            succ = indices[np.arange(int(lengths.sum())) + offsets]
            succ = np.unique(succ)
            frontier = succ[~seen[succ]]
            seen[frontier] = True
        return seen

    def restrict_reachable(self) -> DTMC:
        """The sub-chain of states reachable from the initial ones, renumbered in order.

        Returns ``self`` when every state is reachable.
        """
        keep = self.reachable()
        if keep.all():
            return self
        return self.restrict(np.flatnonzero(keep))

    def restrict(self, states: np.ndarray) -> DTMC:
        """The sub-chain on ``states`` (closed under successors; renumbered in given order)."""
        states = np.asarray(states, dtype=np.int64)
        sub = self.transitions[states][:, states]
        keys = self.state_keys
        if keys is not None:
            keys = keys[states] if isinstance(keys, np.ndarray) else [keys[i] for i in states]
        counts = None if self.counts is None else self.counts[states][:, states]
        return DTMC(
            sub,
            self.initial[states],
            {k: v[states] for k, v in self.labels.items()},
            {k: v[states] for k, v in self.rewards.items()},
            state_keys=keys,
            counts=counts,
        )

    def with_start_state(self) -> DTMC:
        """A copy with a fresh state 0 that moves to each state with its initial probability.

        Makes any initial distribution a single initial state (PRISM's files need one).
        State 0 has no labels and zero rewards, so ``R=? [F φ]`` and unbounded ``P=? [F φ]``
        (φ false at the start) are unchanged, but step-bounded properties shift by one step.
        """
        n = self.n_states
        top = sp.csr_array(self.initial.reshape(1, -1))
        matrix = sp.block_array([[sp.csr_array((1, 1)), top], [None, self.transitions]])
        keys = self.state_keys
        if keys is not None:
            keys = [None, *list(keys)]
        counts = None
        if self.counts is not None:
            counts = sp.block_array(
                [[sp.csr_array((1, 1)), None], [None, self.counts]], format="csr"
            )
        initial = np.zeros(n + 1)
        initial[0] = 1.0
        return DTMC(
            matrix,
            initial,
            {k: np.concatenate([[False], v]) for k, v in self.labels.items()},
            {k: np.concatenate([[0.0], v]) for k, v in self.rewards.items()},
            state_keys=keys,
            counts=counts,
        )

    def summary(self) -> dict[str, Any]:
        """JSON-ready facts: sizes, initial states, states per label, reward names."""
        return {
            "states": self.n_states,
            "transitions": self.n_transitions,
            "initial_states": int(self.initial_states.size),
            "reachable_states": int(self.reachable().sum()),
            "labels": {name: int(v.sum()) for name, v in self.labels.items()},
            "rewards": sorted(self.rewards),
        }

    def __repr__(self) -> str:
        return (
            f"DTMC(states={self.n_states}, transitions={self.n_transitions}, "
            f"labels={sorted(self.labels)}, rewards={sorted(self.rewards)})"
        )

    def equals(self, other: DTMC, *, atol: float = 0.0) -> bool:
        """Same matrix, initial distribution, labels and rewards (within ``atol``)."""
        if self.n_states != other.n_states or set(self.labels) != set(other.labels):
            return False
        if set(self.rewards) != set(other.rewards):
            return False
        diff = abs(self.transitions - other.transitions)
        if diff.nnz and float(diff.max()) > atol:
            return False
        if not np.allclose(self.initial, other.initial, rtol=0, atol=atol):
            return False
        if any(not np.array_equal(v, other.labels[k]) for k, v in self.labels.items()):
            return False
        return all(
            np.allclose(v, other.rewards[k], rtol=0, atol=atol) for k, v in self.rewards.items()
        )
