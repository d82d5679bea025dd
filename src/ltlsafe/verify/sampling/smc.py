"""Statistical model checking of a run's policy on fresh episodes, with stated guarantees.

``ltlsafe verify RUN --smc --epsilon ε --delta δ`` runs fresh episodes of the policy
(:mod:`ltlsafe.verify.sampling.fresh`, batched) and evaluates every property on each episode
(:mod:`ltlsafe.verify.properties.trace_check`). Two kinds of question:

**Estimates** (``P=? […]``, ``R{…}=? […]``). The sample size is the Okamoto
(Chernoff–Hoeffding) bound ``n = ⌈ln(2/δ) / (2ε²)⌉``: for i.i.d. values in ``[0, B]``,
``P(|mean − E| > ε·B) ≤ 2·exp(−2nε²) ≤ δ``. A probability has ``B = 1``, so the estimate is
within ε of the true probability with confidence 1 − δ. An expectation is *bounded* when
each step's reward is at most ``b`` (1 for ``steps`` and for a 0/1 label; for a recorded
extra, the environment's ``step_bounds``) and an episode has at most ``H`` steps (the step
limit; ``k`` for ``C<=k``): ``B = b·H``, and the same ``n`` gives the additive guarantee
``ε·B`` (reported as ``epsilon_abs``). An expectation without such a bound, or one that is
infinite on some episode (``R=? [F φ]`` with φ never reached), is skipped with the reason.
Each guarantee holds per property (not jointly: use δ/m for m properties at once).

**Threshold tests** (``P>=θ [ψ]``, also ``>``, ``<=``, ``<``). Wald's sequential probability
ratio test of ``H0: p ≥ θ + w`` against ``H1: p ≤ θ − w`` (an indifference region of
half-width ``w``, default ``min(ε, θ/2, (1−θ)/2)``) with error probabilities
``α = β = δ``: episodes are consumed in order, the log-likelihood ratio updated per episode,
and the test stops at the first crossing of ``ln(β/(1−α))`` (``p ≥ θ`` accepted) or
``ln((1−β)/α)`` (rejected); ``undecided`` when ``max_episodes`` run out first. Episodes run
in batches, so a test may have run more episodes than it used (both are reported).

The result is the ``smc`` block of ``verify.json`` (:func:`run_smc`).
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ltlsafe.errors import ConfigError
from ltlsafe.rollout.facts import RunFacts
from ltlsafe.rundir import RunDir
from ltlsafe.verify.properties.parser import ProbQuery, RewardQuery, parse_property
from ltlsafe.verify.properties.trace_check import episode_values, episodes_of
from ltlsafe.verify.sampling.fresh import (
    BATCH,
    SMC_SEED_OFFSET,
    default_seed,
    fresh_batches,
)

_THRESHOLD = re.compile(r"^\s*P\s*(>=|>|<=|<)\s*([0-9]*\.?[0-9]+(?:[eE][-+]?\d+)?)\s*\[(.*)\]\s*$")


@dataclass(frozen=True)
class SmcOptions:
    """What ``verify --smc`` asks for.

    Attributes:
        epsilon: the estimates' half-width (for an expectation: as a fraction of its range).
        delta: the probability that an estimate misses by more (and the SPRT's α and β).
        tests: threshold queries for the SPRT (``P>=0.99 [G !"collision"]``).
        seed: seed of the fresh episodes (default: the evaluation's plus 4·10^6).
        indifference: the SPRT's half-width (default ``min(ε, θ/2, (1−θ)/2)``).
        max_episodes: the SPRT's cap (default twice the Okamoto sample size).
    """

    epsilon: float = 0.01
    delta: float = 0.05
    tests: tuple[str, ...] = ()
    seed: int | None = None
    indifference: float | None = None
    max_episodes: int | None = None

    def __post_init__(self) -> None:
        okamoto_episodes(self.epsilon, self.delta)  # raises on a bad epsilon or delta
        for text in self.tests:
            if parse_threshold(text) is None:
                raise ConfigError(f"--smc-test {text!r}: expected P>=θ [ψ] (or >, <=, <)")
        if self.indifference is not None and not 0 < self.indifference < 0.5:
            raise ConfigError(f"--indifference: must be in (0, 0.5), got {self.indifference}")
        if self.max_episodes is not None and self.max_episodes < 1:
            raise ConfigError(f"max_episodes: must be >= 1, got {self.max_episodes}")


def okamoto_episodes(epsilon: float, delta: float) -> int:
    """``⌈ln(2/δ) / (2ε²)⌉``: episodes for an (ε, δ) estimate of a value in [0, 1].

    Raises:
        ConfigError: ε or δ outside (0, 1).
    """
    if not (0 < epsilon < 1):
        raise ConfigError(f"epsilon: must be in (0, 1), got {epsilon}")
    if not (0 < delta < 1):
        raise ConfigError(f"delta: must be in (0, 1), got {delta}")
    return math.ceil(math.log(2 / delta) / (2 * epsilon**2))


@dataclass(frozen=True)
class ThresholdQuery:
    """``P op θ [ψ]``: the path formula as ``P=? [ψ]``, the comparison and the threshold."""

    estimate: str
    op: str
    threshold: float


def parse_threshold(text: str) -> ThresholdQuery | None:
    """The threshold query in ``text`` (``P>=0.99 [G !"collision"]``), or ``None``.

    Raises:
        PropertyError: the path formula is unparsable; ConfigError: θ outside (0, 1).
    """
    match = _THRESHOLD.match(text)
    if not match:
        return None
    theta = float(match.group(2))
    if not 0 < theta < 1:
        raise ConfigError(f"threshold query {text!r}: θ must be in (0, 1), got {theta}")
    estimate = f"P=? [{match.group(3)}]"
    parse_property(estimate)
    return ThresholdQuery(estimate, match.group(1), theta)


@dataclass
class _Sprt:
    """Wald's SPRT of ``p ≥ θ + w`` (H0) against ``p ≤ θ − w`` (H1), fed in order."""

    query: ThresholdQuery
    width: float
    alpha: float
    beta: float
    llr: float = 0.0
    used: int = 0
    successes: int = 0
    decision: str | None = None  # "h0" | "h1"

    def feed(self, outcomes: np.ndarray) -> None:
        """Consume outcomes (0/1) in order until a boundary is crossed."""
        if self.decision is not None or not len(outcomes):
            return
        p0, p1 = self.query.threshold + self.width, self.query.threshold - self.width
        steps = np.where(outcomes > 0, math.log(p1 / p0), math.log((1 - p1) / (1 - p0)))
        path = self.llr + np.cumsum(steps)
        low, high = math.log(self.beta / (1 - self.alpha)), math.log((1 - self.beta) / self.alpha)
        crossed = np.flatnonzero((path <= low) | (path >= high))
        stop = int(crossed[0]) + 1 if crossed.size else len(outcomes)
        self.used += stop
        self.successes += int(np.count_nonzero(outcomes[:stop]))
        self.llr = float(path[stop - 1])
        if crossed.size:
            self.decision = "h0" if path[stop - 1] <= low else "h1"

    def result(self, text: str) -> dict[str, Any]:
        """The test's entry of the ``smc`` block."""
        at_least = self.query.op in (">=", ">")
        if self.decision is None:
            verdict = "undecided"
        else:
            holds = (self.decision == "h0") == at_least
            verdict = "holds" if holds else "fails"
        return {
            "text": text,
            "op": self.query.op,
            "threshold": self.query.threshold,
            "indifference": self.width,
            "alpha": self.alpha,
            "beta": self.beta,
            "verdict": verdict,
            "episodes_used": self.used,
            "estimate": self.successes / self.used if self.used else None,
            "log_likelihood_ratio": self.llr,
            "method": "Wald SPRT, H0: p >= θ+w vs H1: p <= θ-w",
        }


def _width(theta: float, epsilon: float, indifference: float | None) -> float:
    width = min(epsilon, theta / 2, (1 - theta) / 2) if indifference is None else indifference
    if not (width > 0 and theta - width > 0 and theta + width < 1):
        raise ConfigError(f"indifference: θ ± w must lie inside (0, 1); θ = {theta}, w = {width}")
    return float(width)


def _range(
    text: str, horizon: int, rewards: Mapping[str, str], step_bounds: Mapping[str, float]
) -> tuple[float | None, str]:
    """``(B, why)``: the bound on one episode's value, or ``None`` and the reason."""
    prop = parse_property(text)
    if isinstance(prop, ProbQuery):
        return 1.0, "probability"
    assert isinstance(prop, RewardQuery)  # internal: the two kinds
    steps = min(int(prop.bound or 0), horizon) if prop.op == "C" else horizon
    name = prop.reward or "steps"
    column = rewards.get(name)
    if name == "steps" or (column is not None and column.startswith("label:")):
        per_step: float | None = 1.0
    else:
        per_step = step_bounds.get(column or name)
    if per_step is None:
        return None, f"no per-step bound is known for reward {name!r} (profile step_bounds)"
    return float(per_step) * steps, f"at most {per_step:g} per step × {steps} steps"


def _sample(
    batches: Iterator[Any],
    columns: tuple[Mapping[str, str], Sequence[str]],
    wanted: Mapping[str, str],
    need: int,
    sprts: Mapping[str, _Sprt],
) -> tuple[dict[str, float], set[str], int]:
    """Consume fresh batches: per-property sums over the first ``need`` episodes, which are
    infinite somewhere, and how many episodes ran; the tests are fed in episode order."""
    sums = {k: 0.0 for k in wanted}
    infinite: set[str] = set()
    ran = 0
    for frame in batches:
        episodes = episodes_of(frame, *columns)
        for name, text in wanted.items():
            if ran < need:
                values = episode_values(episodes, text)[: need - ran]
                if np.isinf(values).any():
                    infinite.add(name)
                sums[name] += float(values.sum())
        for test in sprts.values():
            test.feed(episode_values(episodes, test.query.estimate))
        ran += episodes.n_episodes
        if ran >= need and all(t.decision is not None for t in sprts.values()):
            break
    return sums, infinite, ran


def run_smc(
    run: RunDir,
    metadata: Mapping[str, Any],
    *,
    estimates: Mapping[str, str],
    tests: Mapping[str, str] | None = None,
    horizon: int,
    rewards: Mapping[str, str],
    safety_labels: Sequence[str],
    step_bounds: Mapping[str, float],
    epsilon: float,
    delta: float,
    seed: int,
    indifference: float | None = None,
    max_episodes: int | None = None,
    batch: int = BATCH,
) -> dict[str, Any]:
    """Statistical model checking on fresh episodes; the ``smc`` block of ``verify.json``.

    Args:
        run: the run directory; metadata: its evaluation's trajectory metadata (the policy).
        estimates: name → ``P=?``/``R=?`` property to estimate with the (ε, δ) guarantee.
        tests: name → threshold query (``P>=0.99 [G !"collision"]``) for the SPRT.
        horizon: the step limit (an episode's most steps).
        rewards: reward name → recorded column (the profile's ``rewards``).
        safety_labels: labels that exist even when never recorded.
        step_bounds: recorded column → its largest value in one step.
        epsilon, delta: the guarantee; seed: fresh episode ``j`` is seeded ``seed + j``.
        indifference: the SPRT's half-width ``w`` (default ``min(ε, θ/2, (1−θ)/2)``).
        max_episodes: the SPRT's cap (default ``2·n``).
        batch: episodes per rollout.

    Raises:
        ConfigError: bad ε, δ, threshold or indifference; PropertyError: a bad property.
    """
    t0 = time.perf_counter()
    n = okamoto_episodes(epsilon, delta)
    cap = int(max_episodes or 2 * n)
    ranges = {k: _range(t, horizon, rewards, step_bounds) for k, t in estimates.items()}
    skipped = {k: why for k, (b, why) in ranges.items() if b is None}
    wanted = {k: t for k, t in estimates.items() if k not in skipped}
    sprts: dict[str, _Sprt] = {}
    tests = dict(tests or {})
    for name, text in tests.items():
        query = parse_threshold(text)
        if query is None:
            raise ConfigError(f"SMC test {text!r}: expected P>=θ [ψ] (or >, <=, <)")
        sprts[name] = _Sprt(query, _width(query.threshold, epsilon, indifference), delta, delta)
    need = n if wanted else 0
    sums, infinite, ran = _sample(
        fresh_batches(
            run,
            metadata,
            max(need, cap if sprts else 0),
            seed,
            # Estimates need n episodes; a test alone stops early, so it starts small.
            batch=min(batch, need) if need else min(batch, 256),
        ),
        (rewards, safety_labels),
        wanted,
        need,
        sprts,
    )
    out_estimates: dict[str, Any] = {}
    for name, text in wanted.items():
        if name in infinite:
            skipped[name] = "infinite on some episode (the target is not always reached)"
            continue
        bound, why = ranges[name]
        assert bound is not None  # internal: unbounded ones were skipped
        value = sums[name] / n
        out_estimates[name] = {
            "text": text,
            "value": value,
            "epsilon_abs": epsilon * bound,
            "range": [0.0, bound],
            "range_reason": why,
            "low": value - epsilon * bound,
            "high": value + epsilon * bound,
            "episodes": n,
        }
    return {
        "epsilon": epsilon,
        "delta": delta,
        "episodes_required": n,
        "episodes_run": ran,
        "seed": seed,
        "bound": "Okamoto (Chernoff-Hoeffding): n = ceil(ln(2/delta) / (2 epsilon^2)); "
        "P(|estimate - true| > epsilon * B) <= delta per property, B = range of one episode",
        "estimates": out_estimates,
        "skipped": skipped,
        "tests": {name: t.result(tests[name]) for name, t in sprts.items()},
        "seconds": time.perf_counter() - t0,
    }


def smc_for_run(
    facts: RunFacts, properties: Mapping[str, str], options: SmcOptions
) -> dict[str, Any]:
    """:func:`run_smc` for a run the verifier read: its checked properties are the estimates,
    ``options.tests`` the threshold tests (named ``test1``, ``test2``, …)."""
    profile = facts.profile
    rewards = dict(profile.rewards) if profile else {}
    safety = tuple(profile.safety_labels) if profile else ()
    recorded = episodes_of(facts.trajectories, rewards, safety)
    for text in options.tests:  # an unknown label is an error now, not after the sampling
        query = parse_threshold(text)
        assert query is not None  # internal: SmcOptions checked the form
        episode_values(recorded, query.estimate)
    env_options = dict(facts.config.get("env_options") or {})
    seed = default_seed(facts.metadata, SMC_SEED_OFFSET) if options.seed is None else options.seed
    return run_smc(
        facts.run,
        facts.metadata,
        estimates=properties,
        tests={f"test{i}": t for i, t in enumerate(options.tests, start=1)},
        horizon=facts.horizon,
        rewards=rewards,
        safety_labels=safety,
        step_bounds=profile.step_bound_values(env_options) if profile else {},
        epsilon=options.epsilon,
        delta=options.delta,
        seed=seed,
        indifference=options.indifference,
        max_episodes=options.max_episodes,
    )
