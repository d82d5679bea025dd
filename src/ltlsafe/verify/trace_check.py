"""Properties evaluated on recorded episodes, one value per episode (no DTMC).

The semantics is the trajectory DTMC's (:mod:`ltlsafe.verify.from_trajectories`) with
every step its own state: an episode of ``L`` rows is the path ``r_0 … r_{L-1} E E …``,
where row ``r_i`` carries the labels its step produced and its per-step rewards, and ``E``
is the absorbing end state — ``done`` when the episode terminated, ``cut`` when it was
truncated — with no other label and zero rewards. ``"init"`` holds on ``r_0``. So

* ``P=? [F φ]`` → 1 if some ``r_i`` (or ``E``) satisfies φ; ``F<=k`` looks at positions ≤ k;
  ``G``, ``U``, ``X`` likewise;
* ``R{"r"}=? [F φ]`` → the reward of the rows before the first φ-position (``inf`` when φ
  never holds); ``R{"r"}=? [C<=k]`` → the reward of the first ``k`` rows.

The mean over episodes is then the Monte Carlo estimate of the property (over the exact
trajectory DTMC it *is* the model-checked value): what statistical model checking and the
validation of abstractions compare against. Rewards are ``steps`` (1 per row), ``cost`` and
the environment's reward structures (its profile's ``rewards``: name → recorded column).
Vectorised over rows: one pass per state formula, reductions per episode.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ltlsafe.logic.monitor import Verdict
from ltlsafe.rundir.trajectories import episode_starts, trajectory_columns
from ltlsafe.verify.from_trajectories import prism_label_name
from ltlsafe.verify.properties import (
    Not,
    ProbQuery,
    Property,
    RewardQuery,
    StateFormula,
    evaluate_state_formula,
    resolve,
)

_NEVER = np.iinfo(np.int64).max


@dataclass(frozen=True)
class Episodes:
    """Recorded episodes as the arrays property evaluation needs.

    Attributes:
        starts: (E,) first row of each episode.
        lengths: (E,) rows per episode.
        t: (n,) position of each row in its episode.
        episode: (n,) episode index (0 … E-1) of each row.
        labels: DTMC label name → (n,) bool per row (``violated`` from the verdict).
        rewards: reward name → (n,) float per row.
        end: ``done`` / ``cut`` → (E,) bool: how each episode ended.
    """

    starts: np.ndarray
    lengths: np.ndarray
    t: np.ndarray
    episode: np.ndarray
    labels: dict[str, np.ndarray]
    rewards: dict[str, np.ndarray]
    end: dict[str, np.ndarray]

    @property
    def n_episodes(self) -> int:
        """Number of episodes."""
        return len(self.starts)


def episodes_of(
    df: pd.DataFrame, rewards: Mapping[str, str] | None = None, safety_labels: Sequence[str] = ()
) -> Episodes:
    """The :class:`Episodes` of a trajectory table.

    Args:
        df: a trajectory table.
        rewards: reward name → recorded column (the profile's ``rewards``), besides ``steps``
            and ``cost``; columns the table lacks are skipped.
        safety_labels: labels that exist (all false) even when not recorded.
    """
    groups = trajectory_columns(df)
    starts = episode_starts(df)
    n = len(df)
    lengths = np.diff(np.r_[starts, n])
    episode = np.repeat(np.arange(len(starts)), lengths)
    t = np.arange(n) - np.repeat(starts, lengths)
    labels: dict[str, np.ndarray] = {}
    for column in groups.labels:
        if df[column].dtype.kind == "b":
            labels[prism_label_name(column[len("label:") :])] = df[column].to_numpy(dtype=bool)
    labels["violated"] = df["verdict"].to_numpy() == Verdict.VIOLATED
    for name in safety_labels:
        labels.setdefault(name, np.zeros(n, dtype=bool))
    row_rewards = {"steps": np.ones(n), "cost": df["cost"].to_numpy(dtype=np.float64)}
    for name, column in (rewards or {}).items():
        if column in df.columns:
            row_rewards[name] = df[column].to_numpy().astype(np.float64)
    last = np.r_[starts[1:] - 1, n - 1]
    terminated = df["terminated"].to_numpy(dtype=bool)[last]
    for name in ("done", "cut"):  # the end state owns these names
        labels.pop(name, None)
    end = {"done": terminated, "cut": ~terminated}
    return Episodes(starts, lengths, t, episode, labels, row_rewards, end)


def episode_values(episodes: Episodes, prop: Property | str) -> np.ndarray:
    """The value of ``prop`` on each episode: (E,) floats (0/1 for probabilities).

    Raises:
        LabelError: the property reads a label the episodes do not have.
        PropertyError: an unknown reward structure or an unparsable property.
    """
    names = [*episodes.labels, "done", "cut"]
    resolved = resolve(prop, names, list(episodes.rewards))
    if isinstance(resolved, RewardQuery):
        return _reward_values(episodes, resolved)
    return _probability_values(episodes, resolved).astype(np.float64)


def _masks(episodes: Episodes, formula: StateFormula) -> tuple[np.ndarray, np.ndarray]:
    """``(rows (n,), end (E,))``: where the state formula holds on the rows and on ``E``."""
    zeros = np.zeros(len(episodes.t), dtype=bool)
    rows = evaluate_state_formula(
        formula, {**episodes.labels, "done": zeros, "cut": zeros}, (episodes.t == 0).astype(float)
    )
    n_eps = episodes.n_episodes
    end_labels = {name: np.zeros(n_eps, dtype=bool) for name in episodes.labels}
    end_labels.update(episodes.end)
    end = evaluate_state_formula(formula, end_labels, np.zeros(n_eps))
    return rows, end


def _first(episodes: Episodes, formula: StateFormula) -> np.ndarray:
    """(E,) the first position where ``formula`` holds (``L`` for ``E``; never: huge)."""
    rows, end = _masks(episodes, formula)
    pos = np.where(rows, episodes.t, _NEVER)
    first = np.minimum.reduceat(pos, episodes.starts) if len(pos) else pos
    return np.where(first < _NEVER, first, np.where(end, episodes.lengths, _NEVER))


def _probability_values(episodes: Episodes, prop: ProbQuery) -> np.ndarray:
    bound = _NEVER - 1 if prop.bound is None else prop.bound  # "never" is beyond any bound
    if prop.op == "X":
        rows, end = _masks(episodes, prop.right)
        k = prop.nexts
        inside = episodes.lengths > k
        at = np.where(inside, episodes.starts + k, 0)
        return np.where(inside, rows[at], end)
    if prop.op == "G":
        return ~(_first(episodes, Not(prop.right)) <= bound)
    target = _first(episodes, prop.right)
    if prop.op == "F":
        return target <= bound
    assert prop.left is not None  # internal: U has a left side
    leave = _first(episodes, Not(prop.left))
    return (target <= bound) & (leave >= target)


def _reward_values(episodes: Episodes, prop: RewardQuery) -> np.ndarray:
    assert prop.reward is not None  # internal: resolve() names it
    per_row = episodes.rewards[prop.reward]
    if prop.op == "C":
        upto = np.full(episodes.n_episodes, int(prop.bound or 0))
    else:
        assert prop.target is not None  # internal: F has a target
        upto = _first(episodes, prop.target)
    keep = episodes.t < upto[episodes.episode]
    totals = np.bincount(
        episodes.episode, weights=np.where(keep, per_row, 0.0), minlength=episodes.n_episodes
    )
    return np.where(upto == _NEVER, np.inf, totals)
