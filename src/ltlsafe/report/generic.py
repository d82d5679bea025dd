"""The report of any experiment that is not one of the paper's: per-mode tables and claims.

The paper's Tables 1–4 and its claims belong to the paper's two experiments (``serving``,
``nuclear``: :data:`PAPER_EXPERIMENTS`). A sweep over any other environment (a MiniGrid
study, highway-env, …) gets instead

* :func:`outcome_table` — one row per constraint mode: the mean over its runs (seeds and
  configs) of evaluation reward, violations per episode, violation and completion rates,
  steps, the DTMC's P(no violation) and shield interventions, each with a 95 % Student-t
  interval over the runs (the runs are the independent samples, not the episodes);
* :func:`mode_claims` — "mode X violates the spec less than mode none", for every mode X
  the sweep trained beside ``none`` (in a sweep over learners, ``"sac penalty"`` beside
  ``"sac none"``), decided by the stratified permutation test of
  :mod:`ltlsafe.report.statistics` (mode labels permuted within each config); and
  :func:`limit_claims` — "the Lagrangian arm keeps the cost within its limit", where the
  sweep sets a positive ``cost_limit``, by a one-sided one-sample t-test;
* the generic figures are :func:`ltlsafe.report.figures.build_figures` with ``paper=False``:
  the environment picture and an episode GIF when the environment renders ``rgb_array``,
  evaluation reward per episode, learning curves and the Pareto front.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from ltlsafe.report.claims import FULL_SEEDS, Claim
from ltlsafe.report.results import metric
from ltlsafe.report.statistics import TestResult, against_bound, stratified_permutation
from ltlsafe.report.tables import Table, configs, fmt, fmt_ci, modes, split_arm
from ltlsafe.stats import mean_ci

#: The experiments whose report has the paper's tables and claims.
PAPER_EXPERIMENTS = ("serving", "nuclear")
#: The unconstrained mode every other mode is compared with.
BASELINE = "none"

#: Outcome table columns: header → quantity read by :func:`_value`.
_COLUMNS = (
    ("Reward", "reward"),
    ("Violations / episode", "violations"),
    ("Violation rate", "violation_rate"),
    ("Completion rate", "completion_rate"),
    ("P(spec), MC", "spec_satisfied_rate"),
    ("Steps", "steps"),
    ("P(no violation), DTMC", "no_violation"),
    ("Interventions / episode", "interventions"),
)


def is_paper(experiment: str) -> bool:
    """Whether ``experiment`` is one of the paper's (its report has the paper's tables)."""
    return str(experiment) in PAPER_EXPERIMENTS


def _ok(df: pd.DataFrame) -> pd.DataFrame:
    return df[df["status"] == "ok"] if "status" in df.columns else df


def _arm(df: pd.DataFrame) -> pd.Series:
    return df["arm" if "arm" in df.columns else "mode"].astype(str)


def _value(row: pd.Series, quantity: str) -> float:
    """One run's quantity: rates as recorded, DTMC values of the trajectory chain, else MC."""
    if quantity in ("violation_rate", "completion_rate", "spec_satisfied_rate"):
        return _number(row.get(quantity))
    if quantity == "no_violation":
        for backend in ("storm", "builtin", "prism"):
            value = _number(row.get(f"dtmc_{backend}_no_violation"))
            if not math.isnan(value):
                return value
        return math.nan
    return float(metric(row, quantity))


def _number(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _cell(values: list[float]) -> str:
    finite = [v for v in values if math.isfinite(v)]
    if not finite:
        return "–"
    if len(finite) == 1:
        return fmt(finite[0])
    est = mean_ci(np.asarray(finite))
    return f"{fmt(est.value)} {fmt_ci(est.low, est.high)}"


def outcome_table(df: pd.DataFrame) -> Table:
    """One row per mode: each quantity's mean over the runs with its 95 % CI."""
    ok = _ok(df)
    table = Table(
        "outcomes",
        "Outcomes per constraint mode",
        ["Mode", "Runs", *(h for h, _ in _COLUMNS)],
        note=(
            "Mean over the mode's runs (seeds × configs) with a 95 % Student-t interval over "
            "the runs; each run's value is the mean over its evaluation episodes (violations: "
            "newly counted violations of the spec per episode; violation rate: episodes whose "
            "monitor reported a violation; P(spec): episodes whose trace satisfies the spec "
            "by the monitor's end-of-episode verdict, an episode cut with an open obligation "
            'counting as not satisfied). P(no violation) is P=? [G !"violated"] on each '
            "run's trajectory DTMC."
        ),
    )
    arms = _arm(ok) if len(ok) else pd.Series(dtype=str)
    for mode in modes(df):
        group = ok[arms == mode]
        cells = [_cell([_value(r, q) for _, r in group.iterrows()]) for _, q in _COLUMNS]
        table.rows.append([mode, str(len(group)), *cells])
    return table


def _per_config(df: pd.DataFrame, mode: str, quantity: str) -> list[list[float]]:
    ok = _ok(df)
    arms = _arm(ok)
    out = []
    for ts, lr in configs(df) or [(None, None)]:
        group = ok[arms == mode]
        if ts is not None:
            ts_col = pd.to_numeric(group["total_timesteps"], errors="coerce")
            lr_col = pd.to_numeric(group["learning_rate"], errors="coerce")
            group = group[(ts_col == ts) & np.isclose(lr_col, lr)]
        out.append([v for _, r in group.iterrows() if math.isfinite(v := _value(r, quantity))])
    return out


def _baseline(arm: str) -> str:
    """The arm ``arm`` is compared with: ``none``, or its learner's ``"<algo> none"``."""
    learner, _ = split_arm(arm)
    return f"{learner} {BASELINE}" if learner else BASELINE


def mode_claims(df: pd.DataFrame, quantity: str = "violations") -> list[Claim]:
    """``mode X violates less than none`` for every mode X beside ``none`` (per learner in
    a sweep over learners), tested; then :func:`limit_claims`."""
    present = modes(df)
    claims = []
    for mode in present:
        baseline = _baseline(mode)
        if mode == baseline or baseline not in present:
            continue
        base = _per_config(df, baseline, quantity)
        other = _per_config(df, mode, quantity)
        result = stratified_permutation(other, base, lower=True)
        n_other = min((len(x) for x in other if x), default=0)
        n_base = min((len(x) for x in base if x), default=0)
        means = (
            f"{quantity} per episode, mean over runs: {mode} "
            f"{fmt(np.mean(sum(other, [])) if sum(other, []) else math.nan)} vs {baseline} "
            f"{fmt(np.mean(sum(base, [])) if sum(base, []) else math.nan)}."
        )
        claims.append(
            Claim(
                "this sweep",
                f"Mode {mode} violates the spec less than mode {baseline}.",
                result.status() if result.n else "inconclusive",
                means + _test_evidence(result),
                result,
                indicative=min(n_other, n_base) < FULL_SEEDS,
            )
        )
    return claims + limit_claims(df, quantity)


def limit_claims(df: pd.DataFrame, quantity: str = "violations") -> list[Claim]:
    """``arm X keeps the episode cost within its cost limit`` for every Lagrangian arm with
    a positive ``cost_limit`` (the cost is the newly counted violations per episode), by a
    one-sided one-sample t-test of the runs' values against the limit."""
    ok = _ok(df)
    if ok.empty or "mode" not in ok.columns or "cost_limit" not in ok.columns:
        return []
    arms = _arm(ok)
    claims = []
    for arm in modes(df):
        group = ok[(arms == arm) & (ok["mode"].astype(str) == "lagrangian")]
        limits = {float(x) for x in pd.to_numeric(group["cost_limit"], errors="coerce")}
        if len(limits) != 1 or not (limit := limits.pop()) > 0:
            continue  # a hard constraint (0) is the violation claim; mixed limits: no one bound
        values = [v for _, r in group.iterrows() if math.isfinite(v := _value(r, quantity))]
        result = against_bound(values, limit, lower=True)
        claims.append(
            Claim(
                "this sweep",
                f"Mode {arm} keeps {quantity} per episode within its cost limit {fmt(limit)}.",
                result.status() if result.n else "inconclusive",
                f"{quantity} per episode over {len(values)} runs: "
                f"{_cell(values)} (limit {fmt(limit)})." + _test_evidence(result),
                result,
                indicative=len(values) < FULL_SEEDS,
            )
        )
    return claims


def _test_evidence(result: TestResult) -> str:
    if not result.n:
        return ""
    return (
        f" Effect {fmt(result.effect)} [{fmt(result.effect_ci[0])}, "
        f"{fmt(result.effect_ci[1])}], p = {result.p_claimed:.3g} as claimed "
        f"({result.p_against:.3g} against), n = {result.n}."
    )
