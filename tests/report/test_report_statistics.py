"""The claim tests: exact permutation p-values, Welch against scipy, trends, and claim statuses."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from ltlsafe.report.claims import check_claims, claims_table
from ltlsafe.report.statistics import spearman_trend, stratified_permutation, welch


def test_exact_permutation_p_value_of_a_complete_separation() -> None:
    # One config, 3 vs 3 runs, A all below B: 1 of the C(6,3) = 20 labellings is as extreme.
    result = stratified_permutation([[1.0, 2.0, 3.0]], [[4.0, 5.0, 6.0]], lower=True)
    assert result.p_claimed == pytest.approx(1 / 20)
    assert result.p_against == pytest.approx(1.0)
    assert (
        result.effect == pytest.approx(-3.0) and result.status() == "inconclusive"
    )  # 0.05 !< 0.05
    four = stratified_permutation([[1.0, 2, 3, 4]], [[5.0, 6, 7, 8]], lower=True)
    assert four.p_claimed == pytest.approx(1 / 70) and four.status() == "reproduced"
    assert stratified_permutation([[5.0, 6, 7, 8]], [[1.0, 2, 3, 4]], lower=True).status() == (
        "contradicted"
    )


def test_strata_keep_config_effects_out() -> None:
    # Config levels differ by 100, the mode effect is -1 in each: stratified sees it.
    rng = np.random.default_rng(0)
    a = [list(base - 1 + rng.normal(0, 0.1, 5)) for base in (0.0, 100.0, 200.0)]
    b = [list(base + rng.normal(0, 0.1, 5)) for base in (0.0, 100.0, 200.0)]
    result = stratified_permutation(a, b, lower=True)
    assert result.status() == "reproduced" and result.effect == pytest.approx(-1.0, abs=0.2)
    low, high = result.effect_ci
    assert low < -0.8 and high < 0 and result.n == 30


def test_welch_matches_scipy() -> None:
    a, b = [1.0, 2.0, 3.5, 2.2], [2.5, 3.1, 4.0, 3.7, 3.3]
    ours = welch(a, b, lower=True)
    theirs = stats.ttest_ind(a, b, equal_var=False, alternative="less")
    assert ours.p_claimed == pytest.approx(theirs.pvalue) and ours.statistic == pytest.approx(
        theirs.statistic
    )
    assert math.isnan(welch([1.0], [2.0, 3.0], lower=True).effect)


def test_spearman_trend_direction() -> None:
    x = [10, 10, 20, 20, 30, 30, 40, 40]
    falling = [9.0, 8.5, 7.0, 7.2, 5.0, 5.5, 3.0, 2.0]
    result = spearman_trend(x, falling, sign=-1)
    assert result.statistic < -0.9 and result.status() == "reproduced"
    assert spearman_trend(x, falling, sign=+1).status() == "contradicted"


def _results(effect: float, seeds: int = 5, noise: float = 0.2) -> pd.DataFrame:
    """A serving results table: 3 configs × {penalty, none} × seeds; collisions differ by effect."""
    rng = np.random.default_rng(1)
    rows = []
    for ts, lr in ((40_000, 0.001), (60_000, 0.0008), (80_000, 0.0006)):
        for mode in ("penalty", "none"):
            for seed in range(seeds):
                value = 1.0 + (effect if mode == "penalty" else 0.0) + rng.normal(0, noise)
                rows.append(
                    {
                        "run_id": f"{ts}-{mode}-{seed}",
                        "status": "ok",
                        "mode": mode,
                        "total_timesteps": ts,
                        "learning_rate": lr,
                        "seed": seed,
                        "collisions_mean": value,
                        "reward_mean": 5.0,
                        "reward_std": 1.0,
                        "steps_to_finish_mean": 30.0,
                    }
                )
    return pd.DataFrame(rows)


@pytest.mark.parametrize(
    ("effect", "status"), [(-1.0, "reproduced"), (1.0, "contradicted"), (0.0, "inconclusive")]
)
def test_collision_claim_status_follows_the_test(effect: float, status: str) -> None:
    claims = check_claims(_results(effect), "serving")
    collisions = next(c for c in claims if "collide less" in c.text)
    assert collisions.status == status and not collisions.indicative
    row = next(r for r in claims_table(claims) if "collide less" in r["claim"])
    assert row["p_value"] == collisions.result.p_claimed  # type: ignore[union-attr]
    assert len(row["effect_ci"]) == 2 and "permutation" in row["test"]


def test_few_seeds_are_indicative() -> None:
    claims = check_claims(_results(-1.0, seeds=2), "serving")
    assert all(c.indicative for c in claims if c.result is not None and c.result.n)
