"""Build a DTMC from recorded trajectories under a state abstraction (the paper's step 4).

Every recorded step (row) is mapped to an abstract state by an abstraction
(:mod:`ltlsafe.verify.build.abstraction`): the state the agent is in *before* the step. The
DTMC's transition probabilities are the normalised counts of consecutive states.

Labels belong to the state a step *enters*. A step's labels (``label:<name>``, and
``violated`` from the monitor verdict) are the outcome of the step, which on a stochastic
environment is random given the state it left: put on the state left, a label seen on one
visit would mark every visit (one slip into lava marks the bridge). So every DTMC state is
an abstract state *together with the Boolean labels of the step that entered it*; the
first state of an episode is entered by no step, carries no label, and is its own state
(``"init"``, PRISM's label of the initial states, marks exactly these: they are never
re-entered). All visits of a state then share its labels, and a count chain reproduces
the sample's label frequencies: a label that ends the episode is reached with exactly the
fraction of episodes that recorded it, under any abstraction.

An episode's last step enters an absorbing *end state*: ``done`` when the episode
terminated, ``cut`` when it was truncated (or ended without either flag, e.g. an
evaluation stopped early), together with that step's labels. States ``0 … K-1`` are the
non-absorbing states, ``K`` is ``done`` and ``K+1`` is ``cut`` entered without a label, and
``K+2 …`` are the end states entered with labels. Position ``t`` of a path is the state
after ``t`` steps; an episode of ``L`` steps reaches its end state at position ``L``
(``P=? [F<=k "done"]`` is "terminated within ``k`` steps").

Rewards (state rewards, earned when a state is left) are the *mean* of the recorded
per-step quantity over the visits of the state; end states earn 0: ``steps`` (1 per
state), ``cost`` (the ``cost`` column: monitor violations), and the environment's reward
structures (its profile's ``rewards``: name → recorded column, e.g. ``battery`` →
``battery_used``, ``collisions`` → ``label:collision`` as 0/1).

Why the mean: under the empirical chain the expected number of visits to state ``s`` is
exactly ``N_s / E`` (``N_s`` visits recorded in ``E`` episodes; see
:func:`build_dtmc_from_trajectories`), so the expected total of a reward equals
``Σ_s N_s/E · mean_s = (sum over all steps) / E`` — the sample mean of the episode totals.

The chain's own labels are ``done``, ``cut`` and ``violated``; a recorded label of one of
these names must mean the same (``done`` true exactly on the last step of terminated
episodes, …) or the build is refused, since a property would otherwise read the chain's
label where the user meant theirs. Numeric labels (``min_dist``, …) are not DTMC labels.
Label names that are not PRISM identifiers are rewritten (invalid characters → ``_``); two
recorded names that rewrite to one are refused.

The whole construction is vectorised: no Python loop per step.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
import scipy.sparse as sp

from ltlsafe.errors import LabelError, LtlsafeError
from ltlsafe.logic.monitor import Verdict
from ltlsafe.rundir.trajectories import (
    TrajectoryColumns,
    episode_starts,
    trajectory_columns,
    validate_trajectories,
)
from ltlsafe.verify.build.abstraction import (
    Abstraction,
    AbstractKeys,
    KeyFunction,
    parse_abstraction,
)
from ltlsafe.verify.build.rowkeys import factorize_rows
from ltlsafe.verify.model.dtmc import DTMC, PRISM_KEYWORDS

#: The trajectory chain's own label names (a recorded label may only use one if it means
#: the same; see :func:`step_labels`).
CHAIN_LABELS = ("done", "cut", "violated")


@dataclass
class TrajectoryDTMC:
    """A DTMC built from trajectories, with what is needed to read it back.

    Attributes:
        dtmc: the chain; states ``0 … K-1`` are (abstract state, entering labels) pairs,
            ``K`` is ``done`` and ``K+1`` is ``cut`` (entered without a label), ``K+2 …``
            the end states entered with labels.
        keys: the DTMC state of every row (the state the row's step leaves) and each
            state's representative key (its abstract key columns, ``start`` and the
            ``entered:<label>`` columns).
        abstraction: the abstraction used.
        episodes: number of episodes.
        steps: number of recorded steps.
        visits: (n_states,) visits per state (end states: episodes ending there).
        build_seconds: wall time of the construction (abstraction included).
        end_labels: ``(n_end, m)`` Boolean labels of each end state (rows in state order
            from ``K``), over :attr:`label_names`.
        label_names: the DTMC label names of the recorded Boolean labels (``violated`` last).
        info: JSON-ready facts (sizes, timings).
    """

    dtmc: DTMC
    keys: AbstractKeys
    abstraction: Abstraction
    episodes: int
    steps: int
    visits: np.ndarray
    build_seconds: float
    end_labels: np.ndarray = field(default_factory=lambda: np.zeros((2, 0), dtype=bool))
    label_names: tuple[str, ...] = ()
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def done_state(self) -> int:
        """Index of the absorbing ``done`` state entered without a label."""
        return self.keys.n_keys

    @property
    def cut_state(self) -> int:
        """Index of the absorbing ``cut`` state entered without a label."""
        return self.keys.n_keys + 1

    def state_table(self) -> pd.DataFrame:
        """One row per DTMC state: its key columns (first visit), visits and kind.

        Rows from ``K`` on are the end states (``done``/``cut``; key columns missing there,
        their ``entered:<label>`` columns filled).
        """
        reps = self.keys.representatives
        n_end = self.dtmc.n_states - self.keys.n_keys
        tail = pd.DataFrame(
            {f"entered:{name}": self.end_labels[:, j] for j, name in enumerate(self.label_names)},
            index=pd.RangeIndex(n_end),
        )
        table = pd.concat([reps, tail], ignore_index=True)
        table["visits"] = self.visits
        ends = np.where(self.dtmc.labels["done"][self.keys.n_keys :], "done", "cut")
        table["state"] = ["abstract"] * self.keys.n_keys + list(ends)
        return table


def prism_label_name(name: str) -> str:
    """A PRISM identifier for a recorded label name.

    Invalid characters become ``_``; ``init``, ``deadlock`` and PRISM's keywords (``F``,
    ``max``, …, which PRISM refuses as names even quoted) get the prefix ``label_``.
    """
    out = re.sub(r"[^A-Za-z0-9_]", "_", name)
    if not out or not (out[0].isalpha() or out[0] == "_"):
        out = "_" + out
    if out in ("init", "deadlock") or out in PRISM_KEYWORDS:
        out = "label_" + out
    return out


def renamed_labels(df: pd.DataFrame, groups: TrajectoryColumns) -> dict[str, str]:
    """Recorded Boolean label → its DTMC name, for the labels whose name had to change."""
    out = {}
    for column in groups.labels:
        name = column[len("label:") :]
        if df[column].dtype.kind == "b" and prism_label_name(name) != name:
            out[name] = prism_label_name(name)
    return out


def _chain_label_rows(df: pd.DataFrame, starts: np.ndarray) -> dict[str, np.ndarray]:
    """Per row, where the chain's own labels hold on the state the row's step enters."""
    n = len(df)
    last = np.zeros(n, dtype=bool)
    last[np.r_[starts[1:] - 1, n - 1]] = True
    terminated = df["terminated"].to_numpy(dtype=bool) & last
    return {
        "done": terminated,
        "cut": last & ~terminated,
        "violated": df["verdict"].to_numpy() == Verdict.VIOLATED,
    }


def step_labels(
    df: pd.DataFrame,
    groups: TrajectoryColumns,
    starts: np.ndarray,
    safety_labels: Sequence[str] = (),
) -> tuple[tuple[str, ...], np.ndarray]:
    """The Boolean labels each step produced, under their DTMC names.

    Returns:
        ``(names, matrix)``: the recorded Boolean labels (renamed to PRISM identifiers),
        the safety labels that were not recorded (all false), then ``violated`` (the
        monitor verdict after the step); ``matrix`` is ``(n_rows, len(names))`` bool.

    Raises:
        LabelError: two recorded labels share a DTMC name, or a recorded label named
            ``done``, ``cut`` or ``violated`` does not mean what the chain's own label means
            (``done``: the step ended a terminated episode; ``cut``: it ended a truncated one;
            ``violated``: the monitor verdict after it is VIOLATED).
    """
    own = _chain_label_rows(df, starts)
    names: list[str] = []
    columns: list[np.ndarray] = []
    source: dict[str, str] = {}
    for column in groups.labels:
        if df[column].dtype.kind != "b":
            continue  # numeric signals are not DTMC labels
        recorded = column[len("label:") :]
        name = prism_label_name(recorded)
        if name in source:
            raise LabelError(
                f"labels {source[name]!r} and {recorded!r} both become the DTMC label "
                f"{name!r} (label names must be PRISM identifiers); rename one of them"
            )
        source[name] = recorded
        values = df[column].to_numpy(dtype=bool)
        if name in own:
            if np.array_equal(values, own[name]):
                continue  # the environment's label is the chain's own (Nuclear's done)
            raise LabelError(
                f"label {recorded!r} collides with the trajectory DTMC's own label {name!r} "
                f"({_OWN_MEANING[name]}), and the recorded one differs from it on "
                f"{int(np.count_nonzero(values != own[name]))} of {len(values)} steps; "
                f"rename it in the labelling (reserved: {', '.join(CHAIN_LABELS)})"
            )
        names.append(name)
        columns.append(values)
    for name in safety_labels:
        if name not in source and name not in own:
            names.append(name)
            columns.append(np.zeros(len(df), dtype=bool))
    names.append("violated")
    columns.append(own["violated"])
    return tuple(names), np.column_stack(columns)


_OWN_MEANING = {
    "done": "the step that ends a terminated episode",
    "cut": "the step that ends a truncated episode",
    "violated": "the monitor's verdict after the step is VIOLATED",
}


def _state_means(
    codes: np.ndarray, values: np.ndarray, visits: np.ndarray, out: np.ndarray
) -> None:
    """Write each state's mean of ``values`` over its visits into ``out`` (visits >= 1)."""
    if values.dtype.kind == "b":  # a 0/1 reward (collisions): count the true steps only
        sums = np.bincount(codes[values], minlength=len(visits))
    else:
        sums = np.bincount(codes, weights=values, minlength=len(visits))
    np.divide(sums, visits, out=out)


def entering_valuation(matrix: np.ndarray, starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(start, entered)``: per row, whether it starts an episode, and the labels of the
    step that entered its state (the previous row's; none on a start row)."""
    entered = np.zeros_like(matrix)
    entered[1:] = matrix[:-1]
    entered[starts] = False
    start = np.zeros(len(matrix), dtype=bool)
    start[starts] = True
    return start, entered


def build_dtmc_from_trajectories(
    df: pd.DataFrame,
    abstraction: str | KeyFunction | Abstraction = "exact",
    *,
    atoms: tuple[str, ...] | None = None,
    validate: bool = True,
    rewards: Mapping[str, str] | None = None,
    safety_labels: Sequence[str] = (),
) -> TrajectoryDTMC:
    """Build the empirical DTMC of ``df`` under ``abstraction``.

    The transition matrix is the maximum-likelihood estimate ``P(s, s') = n(s, s') / N_s``
    from the counts ``n`` of consecutive states (kept as ``dtmc.counts``).

    Flow conservation (why expected totals equal sample means, for *any* abstraction): let
    ``N_s`` be the visits to ``s``, ``I_s`` the episodes starting in ``s`` and ``E`` the
    number of episodes. Every visit has exactly one successor (the next step, or an end
    state), so ``N_s = Σ_s' n(s, s')``, and every visit is either an episode start or
    entered from a predecessor, so ``N_s' = I_s' + Σ_s n(s, s')``. Hence ``v_s = N_s / E``
    solves the expected-visits equation ``v = μ + Pᵀ v`` (``μ = I / E``) on the non-absorbing
    states; the solution is unique because every state reaches an end state (its recorded
    episode does), so absorption is almost sure. Thus ``R{"steps"}=? [F "done" | "cut"]`` is
    ``Σ_s N_s / E`` = the mean episode length, and likewise for every reward. The same
    argument applied to the end states gives their exact frequencies: ``P=? [F "done"]``,
    and ``P=? [F "a"]`` for a label ``a`` that ends the episode, are the sample's fractions
    under every abstraction. Abstractions differ in other probabilities (``P=? [F<=k
    "done"]``, ``P=? [G !"collision"]`` when collisions do not end the episode), where
    merging states creates paths no episode took.

    Args:
        df: a trajectory table (see :mod:`ltlsafe.rundir.trajectories`).
        abstraction: ``"exact"``, ``"round:D"``, ``"grid:CELL[@DIMS]"``, ``"labels"``, a
            callable ``df -> keys`` or an :class:`Abstraction`.
        atoms: the spec's atoms, for the ``labels`` abstraction.
        validate: check the schema first (skip only for tables already validated).
        rewards: reward structure name → recorded column averaged per state (the
            environment profile's ``rewards``), besides ``steps`` and ``cost``; columns the
            table lacks are skipped.
        safety_labels: labels that exist (all false) even when not recorded.

    Returns:
        The DTMC and how it was built.

    Raises:
        LtlsafeError: the table breaks the schema, is empty, the abstraction does not fit,
            or a reward column has negative values (Storm needs non-negative rewards).
        LabelError: recorded label names collide (see :func:`step_labels`).
    """
    start_time = time.perf_counter()
    groups = validate_trajectories(df) if validate else trajectory_columns(df)
    if len(df) == 0:
        raise LtlsafeError("cannot build a DTMC from empty trajectories (no rows)")
    abst = parse_abstraction(abstraction, atoms=atoms)
    base = abst.keys(df)
    starts = episode_starts(df)
    names, matrix = step_labels(df, groups, starts, tuple(safety_labels))
    start, entered = entering_valuation(matrix, starts)
    # One DTMC state per (abstract state, start flag, entering labels): every visit of a
    # state then has the same labels, and the initial states are never re-entered.
    codes, first = factorize_rows([base.codes, start, entered])
    key_columns = {"start": start, **{f"entered:{n}": entered[:, j] for j, n in enumerate(names)}}
    keys = base.refined(codes, first, key_columns)
    k = keys.n_keys
    last = np.r_[starts[1:] - 1, len(df) - 1]
    terminated_last = df["terminated"].to_numpy(dtype=bool)[last]
    end_state, end_labels = _end_states(k, terminated_last, matrix[last])
    transitions, counts, visits = _transitions(codes, k, starts, end_state, len(end_labels))

    first_states, first_counts = np.unique(codes[starts], return_counts=True)
    n_states = transitions.shape[0]
    initial = np.zeros(n_states)
    initial[first_states] = first_counts / len(starts)
    columns = {"cost": "cost", **(rewards or {})}
    state_rewards = _state_rewards(df, codes, visits, k, n_states, columns)
    labels = _state_labels(names, entered[first], end_labels, terminated_last, end_state, k)

    # No state_keys (state_table() reads states back on demand), and no O(nnz)
    # re-validation: valid by construction (see _transitions and _state_rewards; the tests
    # run the full validation on built chains to keep this honest).
    dtmc = DTMC._from_trusted_parts(transitions, initial, labels, state_rewards, counts=counts)
    seconds = time.perf_counter() - start_time
    info = {
        "abstraction": abst.name,
        "states": n_states,
        "abstract_states": base.n_keys,
        "end_states": len(end_labels),
        "transitions": dtmc.n_transitions,
        "episodes": len(starts),
        "steps": len(df),
        "labels": "entered: a state carries the labels of the step that entered it",
        "build_seconds": seconds,
        **degeneracy(visits[:k], len(df)),
    }
    renamed = renamed_labels(df, groups)
    if renamed:
        info["renamed_labels"] = renamed
    return TrajectoryDTMC(
        dtmc, keys, abst, len(starts), len(df), visits, seconds, end_labels, names, info
    )


#: Above this fraction of states visited once, a chain restates its sample (the report says so).
RESTATES_SAMPLE_FRACTION = 0.5


def degeneracy(visits: np.ndarray, steps: int) -> dict[str, Any]:
    """How far a trajectory chain generalises: ``recorded_steps``, ``visited_once`` (states
    seen on one recorded step only), ``visited_once_fraction`` of the non-absorbing
    states, and ``restates_sample`` (that fraction is over :data:`RESTATES_SAMPLE_FRACTION`).

    A chain whose states are mostly seen once has, from most states, one recorded successor:
    its model-checked values are the sample's own averages, whatever the policy would do on
    fresh episodes (the paper's mapping on continuous observations does this).
    """
    once = int(np.count_nonzero(visits == 1))
    fraction = once / len(visits) if len(visits) else 0.0
    return {
        "recorded_steps": int(steps),
        "visited_once": once,
        "visited_once_fraction": fraction,
        "restates_sample": bool(fraction > RESTATES_SAMPLE_FRACTION),
    }


def _end_states(
    k: int, terminated: np.ndarray, last_labels: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(end_state (E,), end_labels (n_end, m))``: each episode's end state, and the labels
    of every end state (``done`` and ``cut`` entered without a label first, at ``k``, ``k+1``)."""
    end_state = np.where(terminated, k, k + 1).astype(np.int64)
    end_labels = np.zeros((2, last_labels.shape[1]), dtype=bool)
    labelled = last_labels.any(axis=1)
    if labelled.any():
        extra, first = factorize_rows([terminated[labelled], last_labels[labelled]])
        end_state[labelled] = k + 2 + extra
        rows = np.flatnonzero(labelled)[first]
        end_labels = np.concatenate([end_labels, last_labels[rows]])
    return end_state, end_labels


def _transitions(
    codes: np.ndarray, k: int, starts: np.ndarray, end_state: np.ndarray, n_end: int
) -> tuple[sp.csr_array, sp.csr_array, np.ndarray]:
    """``(probabilities, counts, visits)`` over the ``k`` states plus the ``n_end`` end states.

    Valid by construction: the matrix is canonical (sum_duplicates sorts; the self-loops of
    the end states are the only entries of their rows); every row is non-empty (each
    non-absorbing state was visited, so it has a counted successor) with positive finite
    entries counts/visits summing to 1 up to rounding (a row's counts sum to its visits:
    every visit has exactly one successor).
    """
    n_states = k + n_end
    n_rows = len(codes)
    last = np.r_[starts[1:] - 1, n_rows - 1]  # each episode's last row
    # Successor of each row: the next row's state, or the episode's end state.
    succ = np.empty(n_rows, dtype=np.int64)
    succ[:-1] = codes[1:]
    succ[last] = end_state

    # Transition counts, summed by scipy (COO -> CSR is a counting sort by row, then the
    # few duplicates per row are summed: no Python loop, no global sort).
    counts = sp.coo_array(
        (np.ones(n_rows, dtype=np.float64), (codes, succ)), shape=(n_states, n_states)
    ).tocsr()
    counts.sum_duplicates()  # also sorts the indices: canonical format
    visits = np.zeros(n_states, dtype=np.float64)
    visits[:k] = np.bincount(codes, minlength=k)
    visits[k:] = np.bincount(end_state - k, minlength=n_end)
    # Probabilities = counts / visits (every visit has exactly one counted successor, so a
    # row's counts sum to its visits); the empty rows of the end states get their
    # self-loops spliced into the CSR arrays directly (cheaper than a sparse addition).
    degree = np.diff(counts.indptr)
    data = np.empty(counts.nnz + n_end)
    np.divide(counts.data, np.repeat(visits, degree), out=data[: counts.nnz])
    data[counts.nnz :] = 1.0
    indices = np.empty(counts.nnz + n_end, dtype=counts.indices.dtype)
    indices[: counts.nnz] = counts.indices
    indices[counts.nnz :] = np.arange(k, n_states)
    indptr = np.r_[counts.indptr[: k + 1], counts.indptr[k] + np.arange(1, n_end + 1)]
    transitions = sp.csr_array((data, indices, indptr), shape=(n_states, n_states))
    transitions.has_canonical_format = True  # sorted, unique by construction (see above)
    return transitions, counts, visits


def _state_rewards(
    df: pd.DataFrame,
    codes: np.ndarray,
    visits: np.ndarray,
    k: int,
    n_states: int,
    columns: Mapping[str, str],
) -> dict[str, np.ndarray]:
    """``steps`` and each recorded column's per-state mean (0 on the end states)."""
    rewards: dict[str, np.ndarray] = {}
    steps = np.zeros(n_states)
    steps[:k] = 1.0
    rewards["steps"] = steps
    for name, column in columns.items():
        if column not in df.columns:
            continue
        raw = df[column].to_numpy()
        # np.empty + explicit zeros for the end states: _state_means fills the rest.
        r = np.empty(n_states)
        r[k:] = 0.0
        if raw.dtype.kind == "b":
            _state_means(codes, raw, visits[:k], r[:k])
            rewards[name] = r
            continue
        # Floats are checked and summed in their own width (bincount converts per element).
        values = raw if raw.dtype.kind == "f" else raw.astype(np.float64)
        # min is NaN when any value is NaN, so one pass (no temporary) covers both checks.
        if not float(values.min()) >= 0:
            if np.isnan(values).any():
                raise LtlsafeError(f"reward column {column!r} (reward {name!r}) has missing values")
            raise LtlsafeError(
                f"reward column {column!r} (reward {name!r}) has negative values; DTMC state "
                "rewards must be non-negative (Storm and PRISM require it)"
            )
        # Non-negative values with a finite total have finite per-state sums, hence finite
        # means: this one sum is what lets the DTMC skip re-checking its rewards.
        if not math.isfinite(float(values.sum(dtype=np.float64))):
            raise LtlsafeError(
                f"reward column {column!r} (reward {name!r}) has infinite values (or values "
                "whose total overflows); DTMC state rewards must be finite"
            )
        _state_means(codes, values, visits[:k], r[:k])
        rewards[name] = r
    return rewards


def _state_labels(
    names: Sequence[str],
    state_entered: np.ndarray,
    end_labels: np.ndarray,
    terminated: np.ndarray,
    end_state: np.ndarray,
    k: int,
) -> dict[str, np.ndarray]:
    """Each state's labels: those of the step that entered it; ``done``/``cut`` on the end
    states (``state_entered``: ``(k, m)`` the entering labels of the non-absorbing states)."""
    all_labels = np.concatenate([state_entered, end_labels])
    labels = {name: all_labels[:, j].copy() for j, name in enumerate(names)}
    n_states = len(all_labels)
    done = np.zeros(n_states, dtype=bool)
    done[k] = True
    done[end_state[terminated]] = True
    labels["done"] = done
    cut = np.zeros(n_states, dtype=bool)
    cut[k:] = True
    cut &= ~done
    labels["cut"] = cut
    return labels
