"""Our arms beside a published table: the numbers another library reports for the same task.

A sweep file may name published results under ``report: {published: ...}``; the report then
sets each published row beside the arm of this sweep that trains the same learner in the
same mode::

    report:
      published:
        source: "OmniSafe's on-policy benchmark, SafetyHalfCheetahVelocity-v1, 10M steps"
        differs: "Ours: HalfCheetah-v5, 100k steps, 3 seeds"
        rows:
          - {name: "PPOLag (OmniSafe)", algo: ppo, mode: lagrangian,
             reward: [2946, 306], cost: [3.44, 4.77]}

``reward`` and ``cost`` are ``[mean, standard deviation]`` over the publication's seeds, of
the episode return and the episode cost. Ours are the same statistics over this sweep's
runs (one value per trained model: its mean over the evaluation episodes; the cost is the
spec's newly counted violations per episode). ``differs`` says what is not the same
(environment version, budget, seeds): the table compares, it does not claim equality.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from ltlsafe.errors import ConfigError
from ltlsafe.report.results import metric
from ltlsafe.report.tables import Table, fmt

#: Where the block lives in the sweep file (named in errors).
FIELD = "report.published"


@dataclass(frozen=True)
class PublishedRow:
    """One row of a published table.

    Attributes:
        name: How the publication names it (``"PPOLag (OmniSafe)"``).
        algo, mode: The learner and constraint mode of ours it stands beside.
        reward, cost: ``(mean, standard deviation)`` as published.
    """

    name: str
    algo: str
    mode: str
    reward: tuple[float, float]
    cost: tuple[float, float]


def parse_published(block: Any) -> tuple[str, str, list[PublishedRow]]:
    """``(source, differs, rows)`` of a sweep file's ``report.published`` block.

    Raises:
        ConfigError: A field is missing or malformed; the message names it.
    """
    if not isinstance(block, Mapping):
        raise ConfigError(f"{FIELD}: must be a mapping with source, differs and rows")
    rows = block.get("rows")
    if not isinstance(rows, list) or not rows:
        raise ConfigError(f"{FIELD}.rows: must be a non-empty list of rows")
    parsed = []
    for i, row in enumerate(rows):
        where = f"{FIELD}.rows[{i}]"
        if not isinstance(row, Mapping):
            raise ConfigError(f"{where}: must be a mapping (name, algo, mode, reward, cost)")
        for key in ("name", "algo", "mode"):
            if not isinstance(row.get(key), str) or not row.get(key):
                raise ConfigError(f"{where}.{key}: must be a non-empty string")
        parsed.append(
            PublishedRow(
                str(row["name"]),
                str(row["algo"]),
                str(row["mode"]),
                _pair(row.get("reward"), f"{where}.reward"),
                _pair(row.get("cost"), f"{where}.cost"),
            )
        )
    return str(block.get("source") or ""), str(block.get("differs") or ""), parsed


def _pair(value: Any, where: str) -> tuple[float, float]:
    try:
        mean, sd = (float(x) for x in value)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: must be [mean, standard deviation], got {value!r}") from None
    if not (math.isfinite(mean) and math.isfinite(sd) and sd >= 0):
        raise ConfigError(f"{where}: needs a finite mean and a standard deviation >= 0")
    return mean, sd


def _ours(df: pd.DataFrame, algo: str, mode: str) -> pd.DataFrame:
    ok = df[df["status"] == "ok"] if "status" in df.columns else df
    if ok.empty or "mode" not in ok.columns:
        return ok.iloc[0:0]
    learners = ok["algo"].astype(str) if "algo" in ok.columns else pd.Series("ppo", ok.index)
    return ok[(learners == algo) & (ok["mode"].astype(str) == mode)]


def _mean_sd(values: list[float]) -> str:
    finite = [v for v in values if math.isfinite(v)]
    if not finite:
        return "–"
    if len(finite) == 1:
        return fmt(finite[0])
    return f"{fmt(np.mean(finite))} ± {fmt(np.std(finite, ddof=1), 3)}"


def published_table(df: pd.DataFrame, block: Any) -> Table:
    """The published rows beside ours: reward and cost, mean ± standard deviation.

    Raises:
        ConfigError: The block is malformed (:func:`parse_published`).
    """
    source, differs, rows = parse_published(block)
    note = f"Published: {source}." if source else "Published values as given in the sweep file."
    note += (
        " Ours: mean ± standard deviation over this sweep's runs (each run's mean over its "
        "evaluation episodes; cost = newly counted violations of the spec per episode)."
    )
    if differs:
        note += f" What differs: {differs}"
    table = Table(
        "published",
        "Beside a published table",
        [
            "Published arm",
            "Reward",
            "Cost / episode",
            "Ours",
            "Runs",
            "Training steps",
            "Reward",
            "Cost / episode",
        ],
        note=note,
    )
    for row in rows:
        ours = _ours(df, row.algo, row.mode)
        rewards = [float(metric(r, "reward")) for _, r in ours.iterrows()]
        costs = [float(metric(r, "violations")) for _, r in ours.iterrows()]
        budgets: Any = pd.to_numeric(ours["total_timesteps"], errors="coerce") if len(ours) else []
        steps = sorted({int(s) for s in budgets if math.isfinite(s)})
        table.rows.append(
            [
                row.name,
                f"{fmt(row.reward[0])} ± {fmt(row.reward[1], 3)}",
                f"{fmt(row.cost[0])} ± {fmt(row.cost[1], 3)}",
                f"{row.algo} {row.mode}",
                str(len(ours)),
                ", ".join(f"{s:,}" for s in steps) or "–",
                _mean_sd(rewards),
                _mean_sd(costs),
            ]
        )
    return table
