"""Abstractions judged by how well their DTMC predicts fresh episodes of the same policy.

A trajectory DTMC is built from the evaluation episodes under each candidate abstraction
and checked; the same properties are then measured on ``N`` fresh episodes of the policy
(:mod:`ltlsafe.verify.sampling.fresh`, evaluated per episode by :mod:`ltlsafe.verify.properties.trace_check`),
with a 95 % confidence interval: Student t for expectations, Wilson for probabilities
(:mod:`ltlsafe.stats`). A prediction is *covered* when it lies in that interval.

Candidates: :data:`GENERIC_CANDIDATES` (the paper's ``exact`` mapping, ``labels``, and
``round`` / ``grid`` at several resolutions, with and without the action) and the
environment's named abstractions (its profile's ``abstractions``). ``round`` and ``grid``
cells are absolute sizes, which mean nothing on an observation whose dimensions have
different units; so when the observations are continuous
(:func:`~ltlsafe.verify.build.abstraction.continuous_observations`) and the environment
names no abstractions of its own, :data:`CONTINUOUS_CANDIDATES` join them: ``bins:N`` (every
dimension in ``N`` equal-width bins over its recorded range) at :data:`BIN_COUNTS`, with
and without the action, and without it ``+labels``; the pick is then the number of bins.
An environment that names its own (Serving Robots' ``cells*``) keeps its candidates and
results. Why it matters: on
continuous observations ``exact`` gives one state per recorded step, so the chain restates
the sample. By flow conservation every count-based abstraction reproduces the sample's
*expected totals* (:func:`~ltlsafe.verify.build.from_trajectories.build_dtmc_from_trajectories`);
the abstractions differ in probabilities (``P=? [G !φ]``, bounded reachability), where
merging states creates paths no recorded episode took.

Score of a candidate: the mean over properties of ``|predicted − observed| / h`` (``h`` the
interval's half-width, at least :data:`SCORE_FLOOR` of the value's scale), so a score ≤ 1
means "within the interval on average". The *validated best* is the lowest score among
candidates whose states are visited once in at most half the cases
(:data:`~ltlsafe.verify.build.from_trajectories.RESTATES_SAMPLE_FRACTION`); scores within
:data:`TIE_TOLERANCE` of it are ties, won by the finer chain; ``None`` when no candidate
generalises. How stable the pick is: the share of bootstrap resamples of the fresh
episodes in which the same candidate wins (``stability``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from ltlsafe.errors import LtlsafeError
from ltlsafe.rollout.facts import RunFacts
from ltlsafe.rundir import RunDir
from ltlsafe.stats import Estimate
from ltlsafe.verify.build.from_trajectories import (
    RESTATES_SAMPLE_FRACTION,
    build_dtmc_from_trajectories,
)
from ltlsafe.verify.properties.trace_check import episode_samples, estimate
from ltlsafe.verify.sampling.fresh import (
    VALIDATION_SEED_OFFSET,
    default_seed,
    fresh_batches,
)

#: Abstractions every environment is validated with: name → form (verify.abstraction).
GENERIC_CANDIDATES: dict[str, str] = {
    "exact": "exact",
    "labels": "labels",
    "round:1": "round:1",
    "round:0": "round:0",
    "round:0:obs": "round:0:obs",
    "grid:2": "grid:2",
    "grid:2:obs": "grid:2:obs",
    "grid:5:obs": "grid:5:obs",
}


#: The numbers of bins the ``bins`` candidates cut every dimension into.
BIN_COUNTS = (2, 3, 5, 8)
#: Scale-aware candidates for continuous observations: name → form (verify.abstraction).
CONTINUOUS_CANDIDATES: dict[str, str] = {
    name: name
    for n in BIN_COUNTS
    for name in (f"bins:{n}", f"bins:{n}:obs", f"bins:{n}:obs+labels")
}


def candidate_abstractions(
    named: Mapping[str, str] | None = None, *, continuous: bool = False
) -> dict[str, str]:
    """Name → abstraction form: the generic candidates, the ``bins`` ones when the
    observations are ``continuous`` and the environment names none of its own, then the
    environment's named ones."""
    scaled = CONTINUOUS_CANDIDATES if continuous and not named else {}
    return {**GENERIC_CANDIDATES, **scaled, **dict(named or {})}


#: A deviation below this fraction of max(1, |observed|) counts as the interval's scale in
#: the score: a quantity that never varies (battery 22 in every episode) has a zero-width
#: interval, and a prediction 10^-9 off it must not score 10^4.
SCORE_FLOOR = 1e-3
#: A prediction this close to the interval (relative to max(1, |observed|)) is covered: the
#: model checkers' own precision.
COVER_TOLERANCE = 1e-6
#: Scores closer than this to the lowest are ties, which go to the finer chain.
TIE_TOLERANCE = 0.05
#: Bootstrap resamples of the fresh episodes behind the pick's stability.
STABILITY_RESAMPLES = 200


def _scale(observed: float, half: float) -> float:
    return max(half, SCORE_FLOOR * max(1.0, abs(observed)))


def _covered(value: float, low: float, high: float, observed: float) -> bool:
    slack = COVER_TOLERANCE * max(1.0, abs(observed))
    return bool(low - slack <= value <= high + slack)


def _score(rows: Mapping[str, Mapping[str, Any]]) -> float:
    errors = []
    for row in rows.values():
        scale = _scale(row["observed"], (row["ci_high"] - row["ci_low"]) / 2)
        predicted = row["predicted"]
        errors.append(
            math.inf if math.isinf(predicted) else abs(predicted - row["observed"]) / scale
        )
    return float(np.mean(errors)) if errors else math.inf


def pick_best(scores: Mapping[str, float], states: Mapping[str, int]) -> str | None:
    """The lowest score, where scores within :data:`TIE_TOLERANCE` of it are ties that go
    to the chain with the most states (the finer one); ``None`` without candidates."""
    finite = {k: v for k, v in scores.items() if math.isfinite(v)}
    if not finite:
        return min(scores, key=lambda k: -states[k]) if scores else None
    low = min(finite.values())
    tied = [k for k, v in finite.items() if v <= low + TIE_TOLERANCE]
    return max(tied, key=lambda k: states[k])


def pick_stability(
    predictions: Mapping[str, Mapping[str, float]],
    samples: Mapping[str, np.ndarray],
    halves: Mapping[str, float],
    states: Mapping[str, int],
    best: str | None,
    *,
    resamples: int = STABILITY_RESAMPLES,
    seed: int = 0,
) -> dict[str, Any]:
    """How often :func:`pick_best` picks ``best`` when the fresh episodes are resampled
    (bootstrap; the observed means move, the interval half-widths stay those of the
    sample): ``{"resamples", "same_pick", "picks": {abstraction: fraction}}``."""
    props = [k for k in samples if all(k in p for p in predictions.values())]
    if best is None or not props or not predictions:
        return {"resamples": 0, "same_pick": None, "picks": {}}
    rng = np.random.default_rng(seed)
    n = len(samples[props[0]])
    index = rng.integers(0, n, size=(resamples, n))
    means = {k: samples[k][index].mean(axis=1) for k in props}
    scores = {}
    for name, predicted in predictions.items():
        errors = [
            np.abs(predicted[k] - means[k]) / _scale(float(samples[k].mean()), halves[k])
            for k in props
        ]
        scores[name] = np.mean(errors, axis=0)
    picks: dict[str, int] = {}
    for b in range(resamples):
        pick = pick_best({k: float(v[b]) for k, v in scores.items()}, states)
        if pick is not None:
            picks[pick] = picks.get(pick, 0) + 1
    return {
        "resamples": int(resamples),
        "same_pick": picks.get(best, 0) / resamples,
        "picks": {k: v / resamples for k, v in sorted(picks.items(), key=lambda kv: -kv[1])},
    }


def _candidate(
    built: Any, predicted: Mapping[str, float], observed: Mapping[str, Estimate]
) -> tuple[dict[str, Any], dict[str, Any]]:
    """One candidate's rows (per property: predicted, observed, interval, covered) and
    its chain's facts with the score."""
    rows = {}
    for key, value in predicted.items():
        est = observed[key]
        rows[key] = {
            "predicted": value,
            "observed": est.value,
            "ci_low": est.low,
            "ci_high": est.high,
            "covered": _covered(value, est.low, est.high, est.value),
        }
    chain = {
        "form": built.abstraction.name,
        "states": built.info["states"],
        "transitions": built.info["transitions"],
        "visited_once_fraction": built.info["visited_once_fraction"],
        "restates_sample": built.info["restates_sample"],
        "score": _score(rows),
        "covered": sum(r["covered"] for r in rows.values()),
    }
    return rows, chain


def validate_abstractions(
    df: pd.DataFrame,
    run: RunDir,
    metadata: Mapping[str, Any],
    properties: Mapping[str, str],
    *,
    episodes: int,
    seed: int,
    rewards: Mapping[str, str],
    safety_labels: Sequence[str],
    named: Mapping[str, str] | None = None,
    atoms: tuple[str, ...] | None = None,
    backend: str = "storm",
    confidence: float = 0.95,
    continuous: bool | None = None,
) -> dict[str, Any]:
    """The ``validation`` block of ``verify.json``.

    Args:
        df: the evaluation's trajectories (what every candidate DTMC is built from).
        run, metadata: the run directory and its evaluation metadata (the policy to rerun).
        properties: name → PRISM property (the checked ones).
        episodes, seed: the fresh episodes (episode ``j`` seeded ``seed + j``).
        rewards, safety_labels: the environment profile's reward columns and safety labels.
        named: the environment's named abstractions (name → form).
        atoms: the spec's atoms (for ``labels``).
        backend: the model checker of the predictions.
        confidence: level of the observed intervals.
        continuous: whether the observations are continuous (adds the ``bins``
            candidates, see the module docstring); ``None`` = decided from ``df``.

    Returns:
        ``{"episodes", "seed", "confidence", "backend", "rule", "best", "tied",
        "stability", "continuous_observations", "observed", "abstractions": {abstraction:
        {property: {predicted, observed, ci_low, ci_high, covered}}}, "chains":
        {abstraction: sizes, visited-once fraction, score}}``.
    """
    from ltlsafe.verify import check
    from ltlsafe.verify.build.abstraction import continuous_observations

    t0 = time.perf_counter()
    if continuous is None:
        continuous = continuous_observations(df)
    frames = list(fresh_batches(run, metadata, episodes, seed))
    samples = episode_samples(frames, properties, rewards=rewards, safety_labels=safety_labels)
    observed = {}
    for key, sample in samples.items():
        est = estimate(sample, properties[key], confidence)
        if est is not None:
            observed[key] = est
    table: dict[str, dict[str, Any]] = {}
    chains: dict[str, dict[str, Any]] = {}
    predictions: dict[str, dict[str, float]] = {}
    for name, form in candidate_abstractions(named, continuous=continuous).items():
        try:
            built = build_dtmc_from_trajectories(
                df, form, atoms=atoms, validate=False, rewards=rewards, safety_labels=safety_labels
            )
            names = [k for k in properties if k in observed]
            predicted = check(built.dtmc, [properties[k] for k in names], backend=backend)
        except LtlsafeError as exc:
            chains[name] = {"form": form, "error": str(exc).splitlines()[0]}
            continue
        table[name], chains[name] = _candidate(built, dict(zip(names, predicted)), observed)
        if chains[name]["visited_once_fraction"] < RESTATES_SAMPLE_FRACTION:
            predictions[name] = dict(zip(names, predicted))
    usable = {k: chains[k]["score"] for k in predictions}
    states = {k: int(c["states"]) for k, c in chains.items() if "states" in c}
    best = pick_best(usable, states)
    low = min(usable.values(), default=math.inf)
    halves = {k: (e.high - e.low) / 2 for k, e in observed.items()}
    return {
        "episodes": int(episodes),
        "seed": int(seed),
        "confidence": confidence,
        "backend": backend,
        "rule": "lowest mean |predicted - observed| / CI half-width (at least "
        f"{SCORE_FLOOR:g} x max(1, |observed|)) among abstractions whose states are visited "
        f"once in under {RESTATES_SAMPLE_FRACTION:.0%} of cases; scores within "
        f"{TIE_TOLERANCE:g} of the lowest are ties, won by the finer chain (more states)",
        "best": best,
        "tied": sorted(k for k, v in usable.items() if v <= low + TIE_TOLERANCE),
        "stability": pick_stability(
            predictions, {k: samples[k] for k in observed}, halves, states, best, seed=seed
        ),
        "continuous_observations": bool(continuous),
        "observed": {k: v.to_dict() for k, v in observed.items()},
        "abstractions": table,
        "chains": chains,
        "seconds": time.perf_counter() - t0,
    }


def validate_run(
    facts: RunFacts,
    properties: Mapping[str, str],
    episodes: int,
    seed: int | None = None,
    *,
    backend: str = "storm",
    atoms: tuple[str, ...] | None = None,
) -> dict[str, Any]:
    """:func:`validate_abstractions` for a run the verifier read (its profile's columns and
    named abstractions; the default seed is the evaluation's plus 2·10^6)."""
    profile = facts.profile
    return validate_abstractions(
        facts.trajectories,
        facts.run,
        facts.metadata,
        properties,
        episodes=episodes,
        seed=default_seed(facts.metadata, VALIDATION_SEED_OFFSET) if seed is None else seed,
        rewards=dict(profile.rewards) if profile else {},
        safety_labels=tuple(profile.safety_labels) if profile else (),
        named=dict(profile.abstractions) if profile else {},
        atoms=atoms,
        backend=backend,
    )
