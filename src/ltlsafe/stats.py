"""Confidence intervals: the statistics every layer above reports (evaluation, verification, report).

* :func:`mean_ci` — a sample mean with a Student-t interval (steps, collisions, battery, …);
* :func:`proportion_ci` / :func:`wilson_interval` — a proportion with a Wilson score interval
  (good coverage also near 0 and 1: P(no collision), completion);
* :func:`describe_mean` / :func:`describe_rate` — the JSON form of both in ``eval/summary.json``.

Interval-DTMC bounds, which need a model checker, live in :mod:`ltlsafe.verify.check.intervals`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats as scipy_stats

from ltlsafe.errors import LtlsafeError


@dataclass(frozen=True)
class Estimate:
    """A point estimate with a two-sided confidence interval.

    Attributes:
        value: the estimate (sample mean or proportion).
        low: lower end of the interval.
        high: upper end of the interval.
        n: number of samples (episodes).
        method: ``"student-t"`` or ``"wilson"``.
        confidence: the confidence level, e.g. 0.95.
    """

    value: float
    low: float
    high: float
    n: int
    method: str
    confidence: float = 0.95

    def contains(self, x: float) -> bool:
        """Whether ``x`` lies in ``[low, high]``."""
        return self.low <= x <= self.high

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "value": self.value,
            "low": self.low,
            "high": self.high,
            "n": self.n,
            "method": self.method,
            "confidence": self.confidence,
        }


def check_confidence(confidence: float) -> None:
    """Raise :class:`LtlsafeError` unless ``confidence`` lies in (0, 1)."""
    if not 0.0 < confidence < 1.0:
        raise LtlsafeError(f"confidence must be in (0, 1), got {confidence!r}")


def mean_ci(samples: Sequence[float] | np.ndarray, confidence: float = 0.95) -> Estimate:
    """Sample mean with a Student-t confidence interval.

    With zero variance the interval is the point itself; with a single sample it is
    infinite (no variance estimate exists). When every sample is non-negative (counts,
    battery, steps) the lower end is clipped at 0.

    Raises:
        LtlsafeError: no samples, or a confidence outside (0, 1).
    """
    check_confidence(confidence)
    x = np.asarray(samples, dtype=np.float64).reshape(-1)
    if x.size == 0:
        raise LtlsafeError("mean_ci needs at least one sample")
    mean = float(x.mean())
    if x.size == 1:
        return Estimate(mean, -math.inf, math.inf, 1, "student-t", confidence)
    sem = float(x.std(ddof=1)) / math.sqrt(x.size)
    half = float(scipy_stats.t.ppf(0.5 + confidence / 2, df=x.size - 1)) * sem
    low = mean - half
    if (x >= 0).all():  # a mean of non-negative totals cannot be negative: clip the interval
        low = max(low, 0.0)
    return Estimate(mean, low, mean + half, int(x.size), "student-t", confidence)


def wilson_interval(
    successes: np.ndarray, n: np.ndarray, z: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised Wilson score interval ``(low, high)`` for ``successes`` out of ``n``."""
    k = np.asarray(successes, dtype=np.float64)
    m = np.asarray(n, dtype=np.float64)
    z = np.asarray(z, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = k / m
        z2 = z * z
        denom = 1.0 + z2 / m
        centre = (p + z2 / (2 * m)) / denom
        half = z * np.sqrt(p * (1 - p) / m + z2 / (4 * m * m)) / denom
    low = np.clip(centre - half, 0.0, 1.0)
    high = np.clip(centre + half, 0.0, 1.0)
    # Exact ends: no successes means the low end is 0, all successes the high end is 1.
    low = np.where(k <= 0, 0.0, low)
    high = np.where(k >= m, 1.0, high)
    return low, high


def proportion_ci(successes: int, n: int, confidence: float = 0.95) -> Estimate:
    """A proportion with a Wilson score interval (good coverage also near 0 and 1).

    Raises:
        LtlsafeError: ``n < 1``, ``successes`` outside ``0 … n``, or a bad confidence.
    """
    check_confidence(confidence)
    if n < 1 or not 0 <= successes <= n:
        raise LtlsafeError(
            f"proportion_ci needs 0 <= successes <= n and n >= 1, got {successes}/{n}"
        )
    z = float(scipy_stats.norm.ppf(0.5 + confidence / 2))
    low, high = wilson_interval(np.array(successes), np.array(n), z)
    return Estimate(successes / n, float(low), float(high), int(n), "wilson", confidence)


def describe_mean(values: Sequence[float] | np.ndarray, confidence: float = 0.95) -> dict[str, Any]:
    """Mean, std, variance, min, max and a Student-t CI of the mean (``summary.json`` form)."""
    x = np.asarray(values, dtype=np.float64)
    est = mean_ci(x, confidence)
    std = float(x.std(ddof=1)) if x.size > 1 else 0.0
    return {
        "n": int(x.size),
        "mean": est.value,
        "std": std,
        "variance": std**2,
        "min": float(x.min()),
        "max": float(x.max()),
        "ci95": [est.low, est.high],
    }


def describe_rate(successes: int, n: int, confidence: float = 0.95) -> dict[str, Any]:
    """A proportion with its Wilson score interval (``summary.json`` form)."""
    est = proportion_ci(int(successes), int(n), confidence)
    return {
        "n": int(n),
        "successes": int(successes),
        "rate": est.value,
        "ci95": [est.low, est.high],
    }
