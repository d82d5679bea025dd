"""Build a DTMC from recorded trajectories under a state abstraction (the paper's step 4).

Every recorded step (row) is mapped to an abstract state by an abstraction
(:mod:`ltlsafe.verify.abstraction`); the DTMC's transition probabilities are the normalised
counts of consecutive abstract states. Two absorbing states are appended after the ``K``
abstract states: ``done`` (index ``K``), entered after an episode's last step when the
episode *terminated*, and ``cut`` (index ``K + 1``), entered when it was *truncated* (or
ended without either flag, e.g. an evaluation stopped early). The initial distribution is
the empirical distribution of the episodes' first states.

Rewards (state rewards, earned when a state is left) are the *mean* of the recorded
per-step quantity over the visits of the abstract state; absorbing states earn 0:
``steps`` (1 per abstract state), ``cost`` (the ``cost`` column: monitor violations), and
the environment's reward structures (its profile's ``rewards``: name → recorded column,
e.g. ``battery`` → ``battery_used``, ``collisions`` → ``label:collision`` as 0/1).

Why the mean: under the empirical chain the expected number of visits to state ``s`` is
exactly ``N_s / E`` (``N_s`` visits recorded in ``E`` episodes; see
:func:`build_dtmc_from_trajectories`), so the expected total of a reward equals
``Σ_s N_s/E · mean_s = (sum over all steps) / E`` — the sample mean of the episode totals.

Labels: ``done``, ``cut``; every recorded Boolean ``label:<name>`` (by the label rule; a
*safety* label — the profile's ``safety_labels`` — when *any* of its visits had it, the only
rule under which ``P=? [G !"collision"]`` cannot hide a recorded collision, and present
even when never recorded); ``violated`` when the monitor verdict after any visit was
``VIOLATED``. Numeric labels (``min_dist``, …) are not DTMC labels. Label names that are
not PRISM identifiers are rewritten (invalid characters → ``_``).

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

from ltlsafe.errors import LtlsafeError
from ltlsafe.logic.monitor import Verdict
from ltlsafe.rundir.trajectories import (
    TrajectoryColumns,
    episode_starts,
    trajectory_columns,
    validate_trajectories,
)
from ltlsafe.verify.abstraction import Abstraction, AbstractKeys, KeyFunction, parse_abstraction
from ltlsafe.verify.dtmc import DTMC, PRISM_KEYWORDS

LABEL_RULES = ("any", "majority", "all")


@dataclass
class TrajectoryDTMC:
    """A DTMC built from trajectories, with what is needed to read it back.

    Attributes:
        dtmc: the chain; states ``0 … K-1`` are abstract states, ``K`` is ``done``,
            ``K+1`` is ``cut``.
        keys: the abstract state of every row and each state's representative key.
        abstraction: the abstraction used.
        episodes: number of episodes.
        steps: number of recorded steps.
        visits: (K+2,) visits per state (absorbing states: number of episodes ending there).
        build_seconds: wall time of the construction (abstraction included).
        info: JSON-ready facts (sizes, timings, label rule).
    """

    dtmc: DTMC
    keys: AbstractKeys
    abstraction: Abstraction
    episodes: int
    steps: int
    visits: np.ndarray
    build_seconds: float
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def done_state(self) -> int:
        """Index of the absorbing ``done`` state."""
        return self.keys.n_keys

    @property
    def cut_state(self) -> int:
        """Index of the absorbing ``cut`` state."""
        return self.keys.n_keys + 1

    def state_table(self) -> pd.DataFrame:
        """One row per DTMC state: its key columns (first visit), visits and absorbing name.

        Rows ``K`` and ``K+1`` are ``done`` and ``cut`` (key columns missing there).
        """
        reps = self.keys.representatives
        tail = pd.DataFrame(index=pd.RangeIndex(2))
        table = pd.concat([reps, tail], ignore_index=True)
        table["visits"] = self.visits
        table["state"] = ["abstract"] * self.keys.n_keys + ["done", "cut"]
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


def _state_means(
    codes: np.ndarray, values: np.ndarray, visits: np.ndarray, out: np.ndarray
) -> None:
    """Write each state's mean of ``values`` over its visits into ``out`` (visits >= 1)."""
    if values.dtype.kind == "b":  # a 0/1 reward (collisions): count the true steps only
        sums = np.bincount(codes[values], minlength=len(visits))
    else:
        sums = np.bincount(codes, weights=values, minlength=len(visits))
    np.divide(sums, visits, out=out)


def _state_flags(codes: np.ndarray, flags: np.ndarray, visits: np.ndarray, rule: str) -> np.ndarray:
    hits = np.bincount(codes[np.asarray(flags, dtype=bool)], minlength=len(visits))
    if rule == "any":
        return hits > 0
    if rule == "all":
        return (hits == visits) & (visits > 0)
    return hits * 2 > visits  # majority: strictly more than half of the visits


def build_dtmc_from_trajectories(
    df: pd.DataFrame,
    abstraction: str | KeyFunction | Abstraction = "exact",
    *,
    atoms: tuple[str, ...] | None = None,
    label_rule: str = "any",
    validate: bool = True,
    rewards: Mapping[str, str] | None = None,
    safety_labels: Sequence[str] = (),
) -> TrajectoryDTMC:
    """Build the empirical DTMC of ``df`` under ``abstraction``.

    The transition matrix is the maximum-likelihood estimate ``P(s, s') = n(s, s') / N_s``
    from the counts ``n`` of consecutive abstract states (kept as ``dtmc.counts``).

    Flow conservation (why expected totals equal sample means, for *any* abstraction): let
    ``N_s`` be the visits to ``s``, ``I_s`` the episodes starting in ``s`` and ``E`` the
    number of episodes. Every visit has exactly one successor (the next step, or
    ``done``/``cut``), so ``N_s = Σ_s' n(s, s')``, and every visit is either an episode start
    or entered from a predecessor, so ``N_s' = I_s' + Σ_s n(s, s')``. Hence ``v_s = N_s / E``
    solves the expected-visits equation ``v = μ + Pᵀ v`` (``μ = I / E``) on the non-absorbing
    states; the solution is unique because every state reaches ``done``/``cut`` (its recorded
    episode does), so absorption is almost sure. Thus ``R{"steps"}=? [F "done" | "cut"]`` is
    ``Σ_s N_s / E`` = the mean episode length, and likewise for every reward. Abstractions
    differ in *probabilities* (``P=? [F<=k "done"]``, ``P=? [G !"collision"]``), where merging
    states creates paths no episode took.

    Args:
        df: a trajectory table (see :mod:`ltlsafe.rundir.trajectories`).
        abstraction: ``"exact"``, ``"round:D"``, ``"grid:CELL[@DIMS]"``, ``"labels"``, a
            callable ``df -> keys`` or an :class:`Abstraction`.
        atoms: the spec's atoms, for the ``labels`` abstraction.
        label_rule: when an abstract state carries a recorded label: ``"any"`` visit
            (default), ``"majority"`` of visits, or ``"all"`` visits. Safety labels and
            ``violated`` always use ``"any"``.
        validate: check the schema first (skip only for tables already validated).
        rewards: reward structure name → recorded column averaged per state (the
            environment profile's ``rewards``), besides ``steps`` and ``cost``; columns the
            table lacks are skipped.
        safety_labels: labels that use the ``"any"`` rule and exist even when unrecorded.

    Returns:
        The DTMC and how it was built.

    Raises:
        LtlsafeError: the table breaks the schema, is empty, the abstraction does not fit,
            or a reward column has negative values (Storm needs non-negative rewards).
    """
    start_time = time.perf_counter()
    if label_rule not in LABEL_RULES:
        raise LtlsafeError(f"label_rule must be one of {LABEL_RULES}, got {label_rule!r}")
    groups = validate_trajectories(df) if validate else trajectory_columns(df)
    if len(df) == 0:
        raise LtlsafeError("cannot build a DTMC from empty trajectories (no rows)")
    abst = parse_abstraction(abstraction, atoms=atoms)
    keys = abst.keys(df)
    codes = keys.codes
    k = keys.n_keys
    starts = episode_starts(df)
    terminated_last = df["terminated"].to_numpy(dtype=bool)[np.r_[starts[1:] - 1, len(df) - 1]]
    transitions, counts, visits = _transitions(codes, k, starts, terminated_last)

    first_states, first_counts = np.unique(codes[starts], return_counts=True)
    initial = np.zeros(k + 2)
    initial[first_states] = first_counts / len(starts)
    columns = {"cost": "cost", **(rewards or {})}
    state_rewards = _state_rewards(df, codes, visits, k, columns)
    labels = _state_labels(df, groups, codes, visits, k, label_rule, tuple(safety_labels))

    # state_keys stay off the DTMC: building 10^6 key records costs more than the chain;
    # TrajectoryDTMC.state_table() reads states back on demand.
    # Valid by construction, so the O(nnz) re-validation is skipped (shapes and names are
    # still checked): the matrix is canonical (sum_duplicates sorts; the self-loops of done
    # and cut are the only entries of the last two rows); every row is non-empty (each
    # abstract state was visited, so it has a counted successor) with positive finite
    # entries counts/visits summing to 1 up to rounding (a row's counts sum to its visits:
    # every visit has exactly one successor); initial = episode-start counts / episodes;
    # reward means of non-negative columns with a finite total (checked in _state_rewards)
    # are finite and non-negative. tests/verify/test_from_trajectories.py runs the full
    # validation on built chains to keep this honest.
    dtmc = DTMC._from_trusted_parts(transitions, initial, labels, state_rewards, counts=counts)
    seconds = time.perf_counter() - start_time
    info = {
        "abstraction": abst.name,
        "states": k + 2,
        "abstract_states": k,
        "transitions": dtmc.n_transitions,
        "episodes": len(starts),
        "steps": len(df),
        "label_rule": label_rule,
        "build_seconds": seconds,
        **degeneracy(visits[:k], len(df)),
    }
    renamed = renamed_labels(df, groups)
    if renamed:
        info["renamed_labels"] = renamed
    return TrajectoryDTMC(dtmc, keys, abst, len(starts), len(df), visits, seconds, info)


#: Above this fraction of states visited once, a chain restates its sample (the report says so).
RESTATES_SAMPLE_FRACTION = 0.5


def degeneracy(visits: np.ndarray, steps: int) -> dict[str, Any]:
    """How far a trajectory chain generalises: ``recorded_steps``, ``visited_once`` (states
    seen on one recorded step only), ``visited_once_fraction`` of the abstract states, and
    ``restates_sample`` (that fraction is over :data:`RESTATES_SAMPLE_FRACTION`).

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


def _transitions(
    codes: np.ndarray, k: int, starts: np.ndarray, terminated_last: np.ndarray
) -> tuple[sp.csr_array, sp.csr_array, np.ndarray]:
    """``(probabilities, counts, visits)`` over the ``k`` abstract states plus done and cut."""
    done, cut = k, k + 1
    n_states = k + 2
    n_rows = len(codes)
    last = np.r_[starts[1:] - 1, n_rows - 1]  # each episode's last row
    # Successor of each row: the next row's state, or done/cut after an episode's last row.
    succ = np.empty(n_rows, dtype=np.int64)
    succ[:-1] = codes[1:]
    succ[last] = np.where(terminated_last, done, cut)

    # Transition counts, summed by scipy (COO -> CSR is a counting sort by row, then the
    # few duplicates per row are summed: no Python loop, no global sort).
    counts = sp.coo_array(
        (np.ones(n_rows, dtype=np.float64), (codes, succ)), shape=(n_states, n_states)
    ).tocsr()
    counts.sum_duplicates()  # also sorts the indices: canonical format
    visits = np.zeros(n_states, dtype=np.float64)
    visits[:k] = np.bincount(codes, minlength=k)
    visits[done] = float(np.count_nonzero(terminated_last))
    visits[cut] = float(len(starts) - visits[done])
    # Probabilities = counts / visits (every visit has exactly one counted successor, so a
    # row's counts sum to its visits); the two empty rows (done, cut) get their self-loops
    # spliced into the CSR arrays directly (cheaper than a sparse addition).
    degree = np.diff(counts.indptr)
    data = np.empty(counts.nnz + 2)
    np.divide(counts.data, np.repeat(visits, degree), out=data[:-2])
    data[-2:] = 1.0
    indices = np.empty(counts.nnz + 2, dtype=counts.indices.dtype)
    indices[:-2] = counts.indices
    indices[-2:] = (done, cut)
    indptr = np.r_[counts.indptr[: k + 1], counts.indptr[k] + 1, counts.indptr[k] + 2]
    transitions = sp.csr_array((data, indices, indptr), shape=(n_states, n_states))
    transitions.has_canonical_format = True  # sorted, unique by construction (see above)
    return transitions, counts, visits


def _state_rewards(
    df: pd.DataFrame, codes: np.ndarray, visits: np.ndarray, k: int, columns: Mapping[str, str]
) -> dict[str, np.ndarray]:
    """``steps`` and each recorded column's per-state mean (0 on the absorbing states)."""
    rewards: dict[str, np.ndarray] = {}
    steps = np.empty(k + 2)
    steps[:k] = 1.0
    steps[k:] = 0.0
    rewards["steps"] = steps
    for name, column in columns.items():
        if column not in df.columns:
            continue
        raw = df[column].to_numpy()
        # np.empty + explicit zeros for the absorbing states: _state_means fills the rest.
        r = np.empty(k + 2)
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
    df: pd.DataFrame,
    groups: TrajectoryColumns,
    codes: np.ndarray,
    visits: np.ndarray,
    k: int,
    label_rule: str,
    safety_labels: tuple[str, ...],
) -> dict[str, np.ndarray]:
    """Recorded Boolean labels per state, ``violated``, ``done``/``cut`` and the safety labels."""
    n_states = k + 2
    labels: dict[str, np.ndarray] = {}
    for column in groups.labels:
        if df[column].dtype.kind != "b":
            continue  # numeric signals are not DTMC labels
        name = prism_label_name(column[len("label:") :])
        if name in ("done", "cut"):
            continue  # the absorbing states own these names
        rule = "any" if name in safety_labels else label_rule
        mask = np.zeros(n_states, dtype=bool)
        mask[:k] = _state_flags(codes, df[column].to_numpy(), visits[:k], rule)
        labels[name] = mask
    violated = np.zeros(n_states, dtype=bool)
    verdicts = df["verdict"].to_numpy() == Verdict.VIOLATED
    violated[:k] = _state_flags(codes, verdicts, visits[:k], "any")
    labels["violated"] = violated
    labels["done"] = np.zeros(n_states, dtype=bool)
    labels["done"][k] = True
    labels["cut"] = np.zeros(n_states, dtype=bool)
    labels["cut"][k + 1] = True
    for name in safety_labels:
        labels.setdefault(name, np.zeros(n_states, dtype=bool))
    return labels
