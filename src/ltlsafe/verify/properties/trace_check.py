"""Properties evaluated on recorded episodes, one value per episode (no DTMC).

The semantics is the trajectory DTMC's (:mod:`ltlsafe.verify.build.from_trajectories`) with
every step its own state. An episode of ``L`` steps is the path of ``L + 1`` positions
``p_0 p_1 … p_L p_L …``: position ``t`` is the state after ``t`` steps. ``p_0`` is the
start (``"init"``, no other label); ``p_t`` for ``t ≥ 1`` carries the labels step ``t - 1``
produced (``violated`` from the monitor verdict after it); ``p_L`` is the absorbing end
state, ``done`` when the episode terminated and ``cut`` when it was truncated, with the
last step's labels, repeated forever. Rewards are earned when a position is left: step
``t``'s recorded quantities on ``p_t``, nothing on ``p_L``. So

* ``P=? [F φ]`` → 1 if some position satisfies φ; ``F<=k`` looks at positions ≤ k;
  ``G``, ``U``, ``X`` likewise;
* ``R{"r"}=? [F φ]`` → the reward of the positions before the first φ-position (``inf``
  when φ never holds); ``R{"r"}=? [C<=k]`` → the reward of the first ``k`` steps.

The mean over episodes is then the Monte Carlo estimate of the property (over the exact
trajectory DTMC it *is* the model-checked value): the ``mc`` column of ``verify.json``,
and what statistical model checking and the validation of abstractions compare against.
Rewards are ``steps`` (1 per step), ``cost`` and the environment's reward structures (its
profile's ``rewards``: name → recorded column). Vectorised over positions: one pass per
state formula, reductions per episode.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ltlsafe.errors import LtlsafeError
from ltlsafe.rundir.trajectories import episode_starts, trajectory_columns
from ltlsafe.stats import Estimate, mean_ci, proportion_ci
from ltlsafe.verify.build.from_trajectories import step_labels
from ltlsafe.verify.properties.parser import (
    Not,
    ProbQuery,
    Property,
    RewardQuery,
    StateFormula,
    evaluate_state_formula,
    parse_property,
    resolve,
)

_NEVER = np.iinfo(np.int64).max


@dataclass(frozen=True)
class Episodes:
    """Recorded episodes as the position arrays property evaluation needs.

    An episode of ``L`` steps has ``L + 1`` positions (see the module docstring); the
    arrays below run over the positions of all episodes, episode after episode.

    Attributes:
        starts: (E,) first position of each episode.
        lengths: (E,) steps per episode (its end position).
        t: (P,) position of each entry within its episode, 0 … L.
        episode: (P,) episode index (0 … E-1) of each position.
        labels: DTMC label name → (P,) bool per position (``done``/``cut`` on the ends).
        rewards: reward name → (P,) float per position (0 on the ends).
    """

    starts: np.ndarray
    lengths: np.ndarray
    t: np.ndarray
    episode: np.ndarray
    labels: dict[str, np.ndarray]
    rewards: dict[str, np.ndarray]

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

    Raises:
        LabelError: recorded label names collide with each other or with the chain's own
            (:func:`ltlsafe.verify.build.from_trajectories.step_labels`).
    """
    groups = trajectory_columns(df)
    row_starts = episode_starts(df)
    n = len(df)
    n_eps = len(row_starts)
    lengths = np.diff(np.r_[row_starts, n])
    row_episode = np.repeat(np.arange(n_eps), lengths)
    # Row r of episode e leaves position r + e and enters r + e + 1.
    left = np.arange(n) + row_episode
    entered = left + 1
    starts = row_starts + np.arange(n_eps)
    ends = starts + lengths
    size = n + n_eps
    episode = np.repeat(np.arange(n_eps), lengths + 1)
    t = np.arange(size) - np.repeat(starts, lengths + 1)
    names, matrix = step_labels(df, groups, row_starts, safety_labels)
    labels: dict[str, np.ndarray] = {}
    for j, name in enumerate(names):
        at = np.zeros(size, dtype=bool)
        at[entered] = matrix[:, j]
        labels[name] = at
    terminated = df["terminated"].to_numpy(dtype=bool)[np.r_[row_starts[1:] - 1, n - 1]]
    labels["done"] = np.zeros(size, dtype=bool)
    labels["done"][ends[terminated]] = True
    labels["cut"] = np.zeros(size, dtype=bool)
    labels["cut"][ends[~terminated]] = True
    row_rewards = {"steps": np.ones(n), "cost": df["cost"].to_numpy(dtype=np.float64)}
    for name, column in (rewards or {}).items():
        if column in df.columns:
            row_rewards[name] = df[column].to_numpy().astype(np.float64)
    position_rewards = {}
    for name, values in row_rewards.items():
        at_position = np.zeros(size)
        at_position[left] = values
        position_rewards[name] = at_position
    return Episodes(starts, lengths, t, episode, labels, position_rewards)


def episode_values(episodes: Episodes, prop: Property | str) -> np.ndarray:
    """The value of ``prop`` on each episode: (E,) floats (0/1 for probabilities).

    Raises:
        LabelError: the property reads a label the episodes do not have.
        PropertyError: an unknown reward structure or an unparsable property.
    """
    resolved = resolve(prop, list(episodes.labels), list(episodes.rewards))
    if isinstance(resolved, RewardQuery):
        return _reward_values(episodes, resolved)
    return _probability_values(episodes, resolved).astype(np.float64)


def _mask(episodes: Episodes, formula: StateFormula) -> np.ndarray:
    """(P,) where the state formula holds on each position (``"init"``: the starts)."""
    return evaluate_state_formula(formula, episodes.labels, (episodes.t == 0).astype(float))


def _first(episodes: Episodes, formula: StateFormula) -> np.ndarray:
    """(E,) the first position where ``formula`` holds (never: huge). The end position
    repeats forever, so a formula that fails there and before never holds."""
    pos = np.where(_mask(episodes, formula), episodes.t, _NEVER)
    return np.minimum.reduceat(pos, episodes.starts)


def _probability_values(episodes: Episodes, prop: ProbQuery) -> np.ndarray:
    bound = _NEVER - 1 if prop.bound is None else prop.bound  # "never" is beyond any bound
    if prop.op == "X":
        holds = _mask(episodes, prop.right)
        return holds[episodes.starts + np.minimum(prop.nexts, episodes.lengths)]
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
    per_position = episodes.rewards[prop.reward]
    if prop.op == "C":
        upto = np.full(episodes.n_episodes, int(prop.bound or 0))
    else:
        assert prop.target is not None  # internal: F has a target
        upto = _first(episodes, prop.target)
    keep = episodes.t < upto[episodes.episode]
    totals = np.bincount(
        episodes.episode, weights=np.where(keep, per_position, 0.0), minlength=episodes.n_episodes
    )
    return np.where(upto == _NEVER, np.inf, totals)


def episode_samples(
    frames: Sequence[pd.DataFrame],
    properties: Mapping[str, str],
    *,
    rewards: Mapping[str, str],
    safety_labels: Sequence[str],
) -> dict[str, np.ndarray]:
    """Each property's value on every episode of ``frames`` (one array per property);
    a property that does not resolve on them is left out."""
    values: dict[str, list[np.ndarray]] = {name: [] for name in properties}
    for frame in frames:
        episodes = episodes_of(frame, rewards, safety_labels)
        for name in list(values):
            try:
                values[name].append(episode_values(episodes, properties[name]))
            except LtlsafeError:
                values.pop(name)  # it does not resolve on these episodes
    return {name: np.concatenate(parts) for name, parts in values.items() if parts}


def estimate(sample: np.ndarray, prop: str, confidence: float = 0.95) -> Estimate | None:
    """The Monte Carlo estimate of ``prop`` from its per-episode values: a Wilson interval
    for a probability, Student t for an expectation; ``None`` when a value is infinite (a
    reward target some episode never reached) or there is none."""
    if not sample.size or np.isinf(sample).any():
        return None
    if isinstance(parse_property(prop), ProbQuery):
        return proportion_ci(int(sample.sum()), sample.size, confidence)
    return mean_ci(sample, confidence)


def observed_estimates(
    frames: Sequence[pd.DataFrame],
    properties: Mapping[str, str],
    *,
    rewards: Mapping[str, str],
    safety_labels: Sequence[str],
    confidence: float = 0.95,
) -> dict[str, Estimate]:
    """Monte Carlo estimate of each property over the episodes of ``frames``
    (:func:`episode_samples`, then :func:`estimate`; properties without one are left out)."""
    samples = episode_samples(frames, properties, rewards=rewards, safety_labels=safety_labels)
    out: dict[str, Estimate] = {}
    for name, sample in samples.items():
        est = estimate(sample, properties[name], confidence)
        if est is not None:
            out[name] = est
    return out
