"""Abstractions judged by how well their DTMC predicts fresh episodes of the same policy.

A trajectory DTMC is built from the evaluation episodes under each candidate abstraction
and checked; the same properties are then measured on ``N`` fresh episodes of the policy
(:mod:`ltlsafe.verify.fresh`, evaluated per episode by :mod:`ltlsafe.verify.trace_check`),
with a 95 % confidence interval: Student t for expectations, Wilson for probabilities
(:mod:`ltlsafe.stats`). A prediction is *covered* when it lies in that interval.

Candidates: :data:`GENERIC_CANDIDATES` (the paper's ``exact`` mapping, ``labels``, and
``round`` / ``grid`` at several resolutions, with and without the action) and the
environment's named abstractions (its profile's ``abstractions``). Why it matters: on
continuous observations ``exact`` gives one state per recorded step, so the chain restates
the sample. By flow conservation every count-based abstraction reproduces the sample's
*expected totals* (:func:`~ltlsafe.verify.from_trajectories.build_dtmc_from_trajectories`);
the abstractions differ in probabilities (``P=? [G !φ]``, bounded reachability), where
merging states creates paths no recorded episode took.

Score of a candidate: the mean over properties of ``|predicted − observed| / h`` (``h`` the
interval's half-width), so a score ≤ 1 means "within the interval on average". The
*validated best* is the lowest score among candidates whose states are visited once in
at most half the cases (:data:`~ltlsafe.verify.from_trajectories.RESTATES_SAMPLE_FRACTION`);
``None`` when no candidate generalises.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from ltlsafe.errors import LtlsafeError
from ltlsafe.rundir import RunDir
from ltlsafe.stats import Estimate, mean_ci, proportion_ci
from ltlsafe.verify.fresh import VALIDATION_SEED_OFFSET, RunFacts, default_seed, fresh_batches
from ltlsafe.verify.from_trajectories import (
    RESTATES_SAMPLE_FRACTION,
    build_dtmc_from_trajectories,
)
from ltlsafe.verify.properties import ProbQuery, parse_property
from ltlsafe.verify.trace_check import episode_values, episodes_of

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


def candidate_abstractions(named: Mapping[str, str] | None = None) -> dict[str, str]:
    """Name → abstraction form: the generic candidates, then an environment's named ones."""
    return {**GENERIC_CANDIDATES, **dict(named or {})}


def observed_estimates(
    frames: Sequence[pd.DataFrame],
    properties: Mapping[str, str],
    *,
    rewards: Mapping[str, str],
    safety_labels: Sequence[str],
    confidence: float = 0.95,
) -> dict[str, Estimate]:
    """Monte Carlo estimate of each property over the episodes of ``frames``.

    Probabilities get a Wilson interval, expectations a Student-t one; a property that is
    infinite on some episode (a target never reached) or does not resolve is left out.
    """
    values: dict[str, list[np.ndarray]] = {name: [] for name in properties}
    for frame in frames:
        episodes = episodes_of(frame, rewards, safety_labels)
        for name, text in properties.items():
            try:
                values[name].append(episode_values(episodes, text))
            except LtlsafeError:
                values.pop(name)
                continue
    out: dict[str, Estimate] = {}
    for name, parts in values.items():
        sample = np.concatenate(parts) if parts else np.zeros(0)
        if not sample.size or np.isinf(sample).any():
            continue
        if isinstance(parse_property(properties[name]), ProbQuery):
            out[name] = proportion_ci(int(sample.sum()), sample.size, confidence)
        else:
            out[name] = mean_ci(sample, confidence)
    return out


def _score(rows: Mapping[str, Mapping[str, Any]]) -> float:
    errors = []
    for row in rows.values():
        half = (row["ci_high"] - row["ci_low"]) / 2
        scale = max(half, 1e-9 * max(1.0, abs(row["observed"])))
        predicted = row["predicted"]
        errors.append(
            math.inf if math.isinf(predicted) else abs(predicted - row["observed"]) / scale
        )
    return float(np.mean(errors)) if errors else math.inf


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

    Returns:
        ``{"episodes", "seed", "confidence", "backend", "rule", "best", "observed",
        "abstractions": {abstraction: {property: {predicted, observed, ci_low, ci_high,
        covered}}}, "chains": {abstraction: sizes, visited-once fraction, score}}``.
    """
    from ltlsafe.verify import check

    t0 = time.perf_counter()
    frames = list(fresh_batches(run, metadata, episodes, seed))
    observed = observed_estimates(
        frames, properties, confidence=confidence, rewards=rewards, safety_labels=safety_labels
    )
    table: dict[str, dict[str, Any]] = {}
    chains: dict[str, dict[str, Any]] = {}
    for name, form in candidate_abstractions(named).items():
        try:
            built = build_dtmc_from_trajectories(
                df,
                form,
                atoms=atoms,
                validate=False,
                rewards=rewards,
                safety_labels=safety_labels,
            )
            names = [k for k in properties if k in observed]
            predicted = check(built.dtmc, [properties[k] for k in names], backend=backend)
        except LtlsafeError as exc:
            chains[name] = {"form": form, "error": str(exc).splitlines()[0]}
            continue
        rows = {}
        for key, value in zip(names, predicted):
            est = observed[key]
            rows[key] = {
                "predicted": value,
                "observed": est.value,
                "ci_low": est.low,
                "ci_high": est.high,
                "covered": bool(est.low <= value <= est.high),
            }
        table[name] = rows
        chains[name] = {
            "form": built.abstraction.name,
            "states": built.info["states"],
            "transitions": built.info["transitions"],
            "visited_once_fraction": built.info["visited_once_fraction"],
            "restates_sample": built.info["restates_sample"],
            "score": _score(rows),
            "covered": sum(r["covered"] for r in rows.values()),
        }
    usable = {
        k: c["score"]
        for k, c in chains.items()
        if "score" in c and c["visited_once_fraction"] < RESTATES_SAMPLE_FRACTION
    }
    return {
        "episodes": int(episodes),
        "seed": int(seed),
        "confidence": confidence,
        "backend": backend,
        "rule": "lowest mean |predicted - observed| / CI half-width among abstractions whose "
        f"states are visited once in under {RESTATES_SAMPLE_FRACTION:.0%} of cases",
        # Ties (often: every count-based chain has the sample's totals) go to the finer chain.
        "best": min(usable, key=lambda k: (round(usable[k], 6), -chains[k]["states"]))
        if usable
        else None,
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
