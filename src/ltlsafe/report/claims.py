"""The paper's claims, each decided by a statistical test on our results (never hard-coded).

Each :class:`Claim` names the paper's statement and where it is made, and gets a status from
a one-sided test on *per-seed* values (one trained model is one sample;
:mod:`ltlsafe.report.statistics`), α = 0.05:

- ``reproduced`` — significant in the claimed direction;
- ``contradicted`` — significant against it;
- ``inconclusive`` — neither (too few seeds, a small effect, or missing data).

Comparisons of two modes ("with the constraint, fewer collisions") use a permutation test
stratified by config; trends over timesteps a Spearman permutation test over runs; "config
X is best" a Welch test of X against the runner-up. Every claim records its test, the
statistic, the p-value, the effect and its 95 % CI, and an evidence string with the per-
config numbers. With fewer than 5 seeds per config the claims are *indicative* (the field
says so): the tests hold, but have little power.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from ltlsafe.report.results import metric, paper_key
from ltlsafe.report.statistics import TestResult, spearman_trend, stratified_permutation, welch
from ltlsafe.report.tables import WITH, WITHOUT, _group, configs, fmt

STATUSES = ("reproduced", "contradicted", "inconclusive")
#: Seeds per config below which a claim is only indicative.
FULL_SEEDS = 5


@dataclass(frozen=True)
class Claim:
    """A paper claim and our verdict.

    Attributes:
        where: Where the paper makes it (``Table 2``, ``§4.1`` …).
        text: The claim in a sentence.
        status: One of :data:`STATUSES`.
        evidence: The numbers behind the status.
        result: The test that decided it.
        indicative: Fewer than :data:`FULL_SEEDS` seeds per config.
    """

    where: str
    text: str
    status: str
    evidence: str
    result: TestResult | None = None
    indicative: bool = False


def check_claims(df: pd.DataFrame, experiment: str) -> list[Claim]:
    """The claims that apply to the experiment, each with its computed status."""
    if experiment == "nuclear":
        return [
            _trend(
                df,
                "Table 4",
                "Battery consumption falls as training timesteps grow.",
                "battery",
                -1,
            ),
            _trend(
                df,
                "Table 4",
                "Radiation exposure falls as training timesteps grow.",
                "radiation",
                -1,
            ),
            _best(
                df,
                "§5",
                "The 100k-timestep, lr 0.001 model has the lowest battery consumption.",
                "battery",
                (100_000, 0.001),
                lowest=True,
            ),
            _best(
                df,
                "§5",
                "The 100k-timestep, lr 0.001 model has the lowest radiation exposure.",
                "radiation",
                (100_000, 0.001),
                lowest=True,
            ),
            _trend(
                df, "Table 3", "Mean evaluation reward grows with training timesteps.", "reward", +1
            ),
            _best(
                df,
                "§5 text",
                "The 100k-timestep, lr 0.0004 model has the highest mean reward.",
                "reward",
                (100_000, 0.0004),
                lowest=False,
            ),
            _compare(
                df,
                "§6",
                "Constrained models violate the safety spec less than unconstrained ones.",
                "violations",
                lower_is_claimed=True,
            ),
        ]
    return [
        _compare(
            df,
            "Table 2",
            "Models with the constraint collide less than without, in every config.",
            "collisions",
            lower_is_claimed=True,
        ),
        _compare(
            df,
            "Table 1",
            "Models with the constraint need fewer steps to complete the mission, in every config.",
            "steps_to_finish",
            lower_is_claimed=True,
        ),
        _compare(
            df,
            "§4.1",
            "Models with the constraint earn a higher mean evaluation reward, in every config.",
            "reward",
            lower_is_claimed=False,
        ),
        _std(df),
        _trend(
            df,
            "Table 2",
            "With the constraint, collisions fall as training timesteps grow.",
            "collisions",
            -1,
            mode=WITH,
        ),
        _best(
            df,
            "§4.1, §6",
            "The 80k-timestep, lr 0.0006 model with the constraint has the highest mean reward.",
            "reward",
            (80_000, 0.0006),
            lowest=False,
            mode=WITH,
        ),
    ]


def _runs(df: pd.DataFrame, ts: int, lr: float, mode: str, quantity: str) -> list[float]:
    """The per-seed values of a quantity (DTMC value when verified, else the MC mean)."""
    group = _group(df, ts, lr, mode)
    if quantity == "reward_std":
        values = pd.to_numeric(group.get("reward_std", pd.Series(dtype=float)), errors="coerce")
        return [float(v) for v in values if np.isfinite(v)]
    return [v for _, r in group.iterrows() if np.isfinite(v := metric(r, quantity))]


def _seeds_per_config(df: pd.DataFrame, mode: str) -> int:
    counts = [len(_group(df, ts, lr, mode)) for ts, lr in configs(df)]
    return min((c for c in counts if c), default=0)


def _claim(
    where: str,
    text: str,
    result: TestResult,
    evidence: str,
    df: pd.DataFrame,
    modes: tuple[str, ...],
) -> Claim:
    if result.n == 0:
        return Claim(where, text, "inconclusive", evidence or result.test, result)
    indicative = min(_seeds_per_config(df, m) for m in modes) < FULL_SEEDS
    status = result.status()
    summary = (
        f" Effect {fmt(result.effect)} [{fmt(result.effect_ci[0])}, {fmt(result.effect_ci[1])}], "
        f"p = {result.p_claimed:.3g} as claimed ({result.p_against:.3g} against), n = {result.n}."
    )
    return Claim(where, text, status, evidence + summary, result, indicative)


def _compare(
    df: pd.DataFrame, where: str, text: str, quantity: str, *, lower_is_claimed: bool
) -> Claim:
    with_, without, parts = [], [], []
    for ts, lr in configs(df):
        a, b = _runs(df, ts, lr, WITH, quantity), _runs(df, ts, lr, WITHOUT, quantity)
        if a and b:
            with_.append(a)
            without.append(b)
            parts.append(f"{ts:,}/{lr:g}: {fmt(np.mean(a))} vs {fmt(np.mean(b))}")
    result = stratified_permutation(with_, without, lower=lower_is_claimed)
    evidence = f"with vs without ({quantity}), mean over seeds: " + "; ".join(parts) + "."
    if not parts:
        evidence = f"no config has both a {WITH} and a {WITHOUT} run with {quantity}"
    return _claim(where, text, result, evidence, df, (WITH, WITHOUT))


def _std(df: pd.DataFrame) -> Claim:
    text = (
        "Models with the constraint have a lower reward standard deviation (60k and 80k configs)."
    )
    with_, without, parts = [], [], []
    for ts, lr in configs(df):
        pts, _ = paper_key(_group(df, ts, lr).iloc[0])
        if int(pts) < 60_000:
            continue
        a, b = _runs(df, ts, lr, WITH, "reward_std"), _runs(df, ts, lr, WITHOUT, "reward_std")
        if a and b:
            with_.append(a)
            without.append(b)
            parts.append(f"{ts:,}/{lr:g}: {fmt(np.mean(a))} vs {fmt(np.mean(b))}")
    result = stratified_permutation(with_, without, lower=True)
    evidence = "reward std with vs without: " + "; ".join(parts) + "."
    if not parts:
        evidence = "no 60k/80k config with both modes"
    return _claim("§4.1", text, result, evidence, df, (WITH, WITHOUT))


def _trend(
    df: pd.DataFrame, where: str, text: str, quantity: str, sign: int, mode: str = WITH
) -> Claim:
    xs, ys = [], []
    for ts, lr in configs(df):
        pts, _ = paper_key(_group(df, ts, lr).iloc[0])
        for v in _runs(df, ts, lr, mode, quantity):
            xs.append(float(pts))
            ys.append(v)
    result = spearman_trend(xs, ys, sign=sign)
    evidence = (
        f"mode {mode}, mean {quantity} per timesteps: {_by_timesteps(xs, ys)}."
        if xs
        else (f"no run of mode {mode} has {quantity}")
    )
    return _claim(where, text, result, evidence, df, (mode,))


def _best(
    df: pd.DataFrame,
    where: str,
    text: str,
    quantity: str,
    target: tuple[int, float],
    *,
    lowest: bool,
    mode: str = WITH,
) -> Claim:
    runs: dict[tuple[int, float], tuple[tuple[int, float], list[float]]] = {}
    for ts, lr in configs(df):
        values = _runs(df, ts, lr, mode, quantity)
        if values:
            pts, plr = paper_key(_group(df, ts, lr).iloc[0])
            runs[(int(pts), float(plr))] = ((ts, lr), values)
    key = next((k for k in runs if k[0] == target[0] and abs(k[1] - target[1]) < 1e-12), None)
    if key is None or len(runs) < 2:
        evidence = f"the config {target[0]:,}/{target[1]:g} was not run in mode {mode} (or has no {quantity}), or no other config was"
        return Claim(where, text, "inconclusive", evidence)
    means = {k: float(np.mean(v)) for k, (_, v) in runs.items()}
    others = sorted((k for k in runs if k != key), key=lambda k: means[k], reverse=not lowest)
    runner_up = others[0]
    result = welch(runs[key][1], runs[runner_up][1], lower=lowest)
    # "Best" is contradicted when any other config is significantly better than the target.
    against = max(welch(runs[key][1], runs[k][1], lower=lowest).p_against < 0.05 for k in others)
    word = "lowest" if lowest else "highest"
    ranked = sorted(means, key=means.get, reverse=not lowest)  # type: ignore[arg-type]
    evidence = (
        f"mode {mode}: the claimed config has {fmt(means[key])} (rank {ranked.index(key) + 1} of "
        f"{len(ranked)}); the {word} other is {runner_up[0]:,}/{runner_up[1]:g} with "
        f"{fmt(means[runner_up])}; tested against it."
    )
    claim = _claim(where, text, result, evidence, df, (mode,))
    if against and claim.status != "contradicted":
        claim = Claim(
            where,
            text,
            "contradicted",
            claim.evidence + " Another config is significantly better.",
            result,
            claim.indicative,
        )
    return claim


def _by_timesteps(xs: list[float], ys: list[float]) -> str:
    out = []
    for x in sorted(set(xs)):
        out.append(f"{int(x):,}: {fmt(np.mean([y for xx, y in zip(xs, ys) if xx == x]))}")
    return ", ".join(out)


def claims_table(claims: list[Claim]) -> list[dict[str, Any]]:
    """Claims as plain dicts (``claims.json``): status, test, statistic, p-value, effect, CI."""
    out = []
    for c in claims:
        r = c.result
        out.append(
            {
                "where": c.where,
                "claim": c.text,
                "status": c.status,
                "indicative": c.indicative,
                "test": r.test if r else "",
                "statistic": r.statistic if r else math.nan,
                "p_value": r.p_claimed if r else math.nan,
                "p_against": r.p_against if r else math.nan,
                "effect": r.effect if r else math.nan,
                "effect_ci": list(r.effect_ci) if r else [math.nan, math.nan],
                "n": r.n if r else 0,
                "evidence": c.evidence,
            }
        )
    return out
