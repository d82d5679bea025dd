"""The tests that decide a claim: one-sided, on per-seed values, α = 0.05, with an effect CI.

A "sample" here is one trained model (a seed of a config), never an evaluation episode:
seeds are what vary between independent training runs, so they are what a claim about
training must be tested against.

* :func:`stratified_permutation` — "mode A gives a lower (higher) value than mode B": the
  difference of means per config (stratum), averaged over configs; the p-value permutes the
  mode labels within each config (all assignments when there are few, else 20,000 draws),
  so config effects (more timesteps, fewer steps) cannot masquerade as a mode effect. The
  effect's 95 % CI is a stratified bootstrap (runs resampled within config and mode).
* :func:`welch` — one config against another: a one-sided Welch t-test and the Welch CI of
  the difference of means (:func:`scipy.stats.ttest_ind`).
* :func:`against_bound` — "the mean stays within a bound" (a cost limit): a one-sided
  one-sample t-test (:func:`scipy.stats.ttest_1samp`).
* :func:`spearman_trend` — "the value falls (rises) with timesteps": Spearman's ρ over the
  runs, a one-sided p-value by permuting the values over the runs
  (:func:`scipy.stats.permutation_test`, exact for few runs), a bootstrap CI of ρ
  (:func:`scipy.stats.bootstrap`).

The stratified permutation test and its stratified bootstrap are written here: SciPy's
resampling functions permute or resample one sample or pairs, not within strata.

Every function returns a :class:`TestResult` with both one-sided p-values, so a caller can
say "reproduced" (significant as claimed), "contradicted" (significant against) or
"inconclusive" (neither). All randomness is seeded: the same results give the same p-values.
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats as scipy_stats

#: Significance level of every claim.
ALPHA = 0.05
_PERMUTATIONS = 20_000
_BOOTSTRAP = 2_000


@dataclass(frozen=True)
class TestResult:
    """The outcome of one test.

    Attributes:
        test: What was computed, in words.
        statistic: The test statistic (a difference of means, t, or ρ).
        p_claimed: One-sided p-value in the claimed direction.
        p_against: One-sided p-value in the opposite direction.
        effect: The effect in the claim's terms (e.g. mean with − mean without).
        effect_ci: Its 95 % interval.
        n: Samples (trained models) used.
    """

    test: str
    statistic: float
    p_claimed: float
    p_against: float
    effect: float
    effect_ci: tuple[float, float]
    n: int

    def status(self, alpha: float = ALPHA) -> str:
        """``reproduced``, ``contradicted`` or ``inconclusive``."""
        if self.p_claimed < alpha:
            return "reproduced"
        if self.p_against < alpha:
            return "contradicted"
        return "inconclusive"


def _mean_difference(values: np.ndarray, labels: np.ndarray, strata: list[np.ndarray]) -> float:
    return float(
        np.mean([values[s][labels[s]].mean() - values[s][~labels[s]].mean() for s in strata])
    )


def stratified_permutation(
    a: Sequence[Sequence[float]], b: Sequence[Sequence[float]], *, lower: bool, seed: int = 0
) -> TestResult:
    """Is A lower (``lower=True``) or higher than B, config by config?

    Args:
        a: Per config (stratum), the values of the A runs (one per seed).
        b: Per config, the values of the B runs; configs where either side is empty are
            left out.
        lower: The claim is "A < B" (else "A > B").
        seed: Seed of the random permutations and of the bootstrap.
    """
    pairs = [
        (np.asarray(x, float), np.asarray(y, float))
        for x, y in zip(a, b)
        if len(x) and len(y) and np.isfinite(x).all() and np.isfinite(y).all()
    ]
    if not pairs:
        return _empty("stratified permutation test: no config with runs of both modes")
    values = np.concatenate([np.r_[x, y] for x, y in pairs])
    labels = np.concatenate(
        [np.r_[np.ones(len(x), bool), np.zeros(len(y), bool)] for x, y in pairs]
    )
    bounds = np.cumsum([0] + [len(x) + len(y) for x, y in pairs])
    strata = [np.arange(lo, hi) for lo, hi in zip(bounds[:-1], bounds[1:])]
    observed = _mean_difference(values, labels, strata)
    rng = np.random.default_rng(seed)
    sizes = [math.comb(len(x) + len(y), len(x)) for x, y in pairs]
    if math.prod(sizes) <= _PERMUTATIONS:
        stats_ = _all_assignments(values, labels, strata)
    else:  # random relabellings, all draws at once: argsort of uniforms is a permutation
        diffs = []
        for x, y in pairs:
            v = np.r_[x, y]
            order = np.argsort(rng.random((_PERMUTATIONS, len(v))), axis=1)
            picked = v[order]
            diffs.append(picked[:, : len(x)].mean(axis=1) - picked[:, len(x) :].mean(axis=1))
        stats_ = np.mean(diffs, axis=0)
    tol = 1e-12 * max(1.0, abs(observed))
    below = float(np.mean(stats_ <= observed + tol))
    above = float(np.mean(stats_ >= observed - tol))
    boot = np.mean(
        [
            x[rng.integers(0, len(x), (_BOOTSTRAP, len(x)))].mean(axis=1)
            - y[rng.integers(0, len(y), (_BOOTSTRAP, len(y)))].mean(axis=1)
            for x, y in pairs
        ],
        axis=0,
    )
    ci = (float(np.percentile(boot, 2.5)), float(np.percentile(boot, 97.5)))
    return TestResult(
        test=(
            f"stratified permutation test over {len(pairs)} configs (mode labels permuted "
            f"within each config), one-sided, α = {ALPHA}; effect = mean difference A − B, "
            "95 % CI by stratified bootstrap"
        ),
        statistic=observed,
        p_claimed=below if lower else above,
        p_against=above if lower else below,
        effect=observed,
        effect_ci=ci,
        n=len(values),
    )


def _all_assignments(
    values: np.ndarray, labels: np.ndarray, strata: list[np.ndarray]
) -> np.ndarray:
    """The statistic under every relabelling that keeps each stratum's group sizes."""
    per_stratum = []
    for s in strata:
        k = int(labels[s].sum())
        options = []
        for chosen in itertools.combinations(range(len(s)), k):
            mask = np.zeros(len(s), bool)
            mask[list(chosen)] = True
            options.append(values[s][mask].mean() - values[s][~mask].mean())
        per_stratum.append(np.asarray(options))
    grids = np.meshgrid(*per_stratum, indexing="ij")
    out: np.ndarray = np.mean(np.stack([g.ravel() for g in grids]), axis=0)
    return out


def welch(a: Sequence[float], b: Sequence[float], *, lower: bool) -> TestResult:
    """Is the mean of ``a`` lower (``lower=True``) or higher than the mean of ``b``?

    :func:`scipy.stats.ttest_ind` with ``equal_var=False`` (p-values and the Welch CI of
    the difference); when both sides are constant the answer is certain and says so.
    """
    x, y = np.asarray(a, float), np.asarray(b, float)
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    if len(x) < 2 or len(y) < 2:
        return _empty("one-sided Welch t-test: needs ≥ 2 runs on each side")
    diff = float(x.mean() - y.mean())
    if x.var() + y.var() == 0:  # scipy has no t here; the difference is exact
        p_less = 0.0 if diff < 0 else 1.0
        p_greater = 0.0 if diff > 0 else 1.0
        t, ci = (math.copysign(math.inf, diff) if diff else 0.0), (diff, diff)
    else:
        result = scipy_stats.ttest_ind(x, y, equal_var=False)
        t = float(result.statistic)
        p_less = float(scipy_stats.ttest_ind(x, y, equal_var=False, alternative="less").pvalue)
        p_greater = float(
            scipy_stats.ttest_ind(x, y, equal_var=False, alternative="greater").pvalue
        )
        low, high = result.confidence_interval(0.95)
        ci = (float(low), float(high))
    return TestResult(
        test=f"one-sided Welch t-test, α = {ALPHA}; effect = difference of means, Welch 95 % CI",
        statistic=float(t),
        p_claimed=p_less if lower else p_greater,
        p_against=p_greater if lower else p_less,
        effect=diff,
        effect_ci=(float(ci[0]), float(ci[1])),
        n=len(x) + len(y),
    )


def against_bound(values: Sequence[float], bound: float, *, lower: bool) -> TestResult:
    """Is the mean of ``values`` below (``lower=True``) or above ``bound``?

    :func:`scipy.stats.ttest_1samp` against ``bound`` (a cost limit), one-sided both ways;
    the effect is the mean minus the bound with its Student-t 95 % CI. Constant values
    decide it exactly, as in :func:`welch`.
    """
    x = np.asarray(values, float)
    x = x[np.isfinite(x)]
    if len(x) < 2:
        return _empty("one-sample t-test against the bound: needs ≥ 2 runs")
    diff = float(x.mean() - bound)
    if x.var() == 0:
        p_less = 0.0 if diff < 0 else 1.0
        p_greater = 0.0 if diff > 0 else 1.0
        t, ci = (math.copysign(math.inf, diff) if diff else 0.0), (diff, diff)
    else:
        result = scipy_stats.ttest_1samp(x, bound)
        t = float(result.statistic)
        p_less = float(scipy_stats.ttest_1samp(x, bound, alternative="less").pvalue)
        p_greater = float(scipy_stats.ttest_1samp(x, bound, alternative="greater").pvalue)
        low, high = result.confidence_interval(0.95)
        ci = (float(low) - bound, float(high) - bound)
    return TestResult(
        test=f"one-sided one-sample t-test against the bound, α = {ALPHA}; effect = mean − "
        "bound, Student-t 95 % CI",
        statistic=float(t),
        p_claimed=p_less if lower else p_greater,
        p_against=p_greater if lower else p_less,
        effect=diff,
        effect_ci=(float(ci[0]), float(ci[1])),
        n=len(x),
    )


def spearman_trend(
    x: Sequence[float], y: Sequence[float], *, sign: int, seed: int = 0
) -> TestResult:
    """Does ``y`` fall (``sign=-1``) or rise (``sign=+1``) with ``x``? One point per run.

    The p-values are :func:`scipy.stats.permutation_test` over pairings (exact when the
    runs are few); the CI of ρ is the percentile interval of :func:`scipy.stats.bootstrap`
    over runs, leaving out resamples whose ranks are constant (they have no ρ).
    """
    xs, ys = np.asarray(x, float), np.asarray(y, float)
    keep = np.isfinite(xs) & np.isfinite(ys)
    xs, ys = xs[keep], ys[keep]
    if len(set(xs.tolist())) < 3 or len(ys) < 4 or np.ptp(ys) == 0:
        return _empty("Spearman trend test: needs ≥ 3 distinct timesteps and varying values")
    rho = float(scipy_stats.spearmanr(xs, ys).statistic)
    rx = scipy_stats.rankdata(xs)

    def rho_of(values: np.ndarray, axis: int = -1) -> np.ndarray:
        ranks = scipy_stats.rankdata(values, axis=axis)
        return _row_pearson(np.broadcast_to(rx, ranks.shape), ranks)

    def rho_of_pairs(a: np.ndarray, b: np.ndarray, axis: int = -1) -> np.ndarray:
        return _row_pearson(scipy_stats.rankdata(a, axis=axis), scipy_stats.rankdata(b, axis=axis))

    rng = np.random.default_rng(seed)
    p_rise, p_fall = (
        float(
            scipy_stats.permutation_test(
                (ys,),
                rho_of,
                permutation_type="pairings",
                vectorized=True,
                n_resamples=_PERMUTATIONS,
                alternative=side,
                rng=rng,
            ).pvalue
        )  # fmt: skip
        for side in ("greater", "less")
    )
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        # A resample with constant ranks has no ρ: expected, and left out below.
        warnings.simplefilter("ignore", scipy_stats.DegenerateDataWarning)
        boot = scipy_stats.bootstrap(
            (xs, ys), rho_of_pairs, paired=True, vectorized=True, n_resamples=_BOOTSTRAP,
            method="percentile", rng=rng,
        ).bootstrap_distribution  # fmt: skip
    boot = boot[np.isfinite(boot)]
    ci = (
        (float(np.percentile(boot, 2.5)), float(np.percentile(boot, 97.5)))
        if boot.size
        else (math.nan, math.nan)
    )
    return TestResult(
        test=(
            f"Spearman ρ(timesteps, value) over {len(xs)} runs, one-sided permutation p-value, "
            f"α = {ALPHA}; 95 % CI of ρ by bootstrap over runs"
        ),
        statistic=rho,
        p_claimed=p_rise if sign > 0 else p_fall,
        p_against=p_fall if sign > 0 else p_rise,
        effect=rho,
        effect_ci=ci,
        n=len(xs),
    )


def _row_pearson(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pearson's r of each row pair along the last axis (NaN for a constant row)."""
    a = a - a.mean(axis=-1, keepdims=True)
    b = b - b.mean(axis=-1, keepdims=True)
    denominator = np.sqrt((a * a).sum(axis=-1) * (b * b).sum(axis=-1))
    with np.errstate(invalid="ignore", divide="ignore"):
        out: np.ndarray = (a * b).sum(axis=-1) / denominator
    return out


def _empty(test: str) -> TestResult:
    return TestResult(test, math.nan, 1.0, 1.0, math.nan, (math.nan, math.nan), 0)
