"""Model selection: the Pareto front of reward vs a safety metric, and the rule that picks one.

The rule (stated in ``best.json`` and the report):

1. Candidates are the completed runs with a finite reward and a finite safety value. The
   safety value is the DTMC value of the metric (first of storm, builtin, prism), or its Monte
   Carlo mean when the run was not verified; lower is safer.
2. The Pareto front: runs that no other run beats on both axes (reward ≥ and safety ≤,
   one of them strictly).
3. Among Pareto-optimal runs with safety ≤ threshold, pick the highest reward.
   Ties (equal reward) go to the lower safety value, then to fewer training timesteps (the
   cheaper model), then to the smaller run id.
4. If no Pareto-optimal run meets the threshold, pick the safest Pareto-optimal run (ties:
   higher reward, then run id) and record ``threshold_met: false``.

Selection is per run (each run is one model, with its own ``model.zip``), not per config.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ltlsafe.errors import ConfigError
from ltlsafe.report.results import BACKEND_ORDER, QUANTITIES, metric, metric_source
from ltlsafe.rundir import check_run_id

RULE_TEXT = (
    "Among the Pareto-optimal runs (reward vs {safety}, no other run has both a higher-or-equal "
    "{reward} and a lower-or-equal {safety} with one strict) whose {safety} is at most "
    "{threshold}, pick the highest {reward}; ties go to the lower {safety}, then to fewer "
    "training timesteps, then to the smaller run id. If no Pareto-optimal run meets the "
    "threshold, pick the safest Pareto-optimal run (ties: higher {reward}, then run id)."
)


@dataclass(frozen=True)
class SelectionRule:
    """How to pick the best model.

    Attributes:
        safety_metric: A quantity of :data:`ltlsafe.report.results.QUANTITIES` (lower is safer),
            e.g. ``collisions`` or ``radiation``.
        threshold: The largest acceptable safety value.
        reward_metric: The column to maximise (default ``reward_mean``).
        min_completion: Candidates must complete the task in at least this fraction of
            evaluation episodes (``completion_rate``); a policy that does nothing is
            perfectly safe, and this keeps it out. Ignored (and said so) when no run meets it.
    """

    safety_metric: str = "collisions"
    threshold: float = math.inf
    reward_metric: str = "reward_mean"
    min_completion: float = 0.0

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None, *, default_safety: str) -> SelectionRule:
        """Build from a sweep file's ``select`` section (or the ``report`` options).

        Raises:
            ConfigError: A threshold that is not a number (NaN included) or a minimum
                completion outside [0, 1]. (The safety metric is checked against the results
                table by :func:`candidates`.)
        """
        data = data or {}
        threshold = _number("threshold", data.get("threshold", math.inf), "a number")
        if math.isnan(threshold):
            raise ConfigError("select.threshold must be a number (or inf), got nan")
        min_completion = _number(
            "min_completion", data.get("min_completion", 0.0), "a number in [0, 1]"
        )
        if not 0.0 <= min_completion <= 1.0:
            raise ConfigError(
                f"select.min_completion must be a completion rate in [0, 1], got {min_completion:g}"
            )
        safety = str(data.get("safety_metric") or default_safety)
        return cls(
            safety_metric=safety,
            threshold=threshold,
            reward_metric=str(data.get("reward_metric") or "reward_mean"),
            min_completion=min_completion,
        )

    def describe(self) -> str:
        """The rule in one paragraph."""
        text = RULE_TEXT.format(
            safety=self.safety_metric, reward=self.reward_metric, threshold=f"{self.threshold:g}"
        )
        if self.min_completion > 0:
            text = (
                f"Only runs that complete the task in at least {self.min_completion:g} of their "
                f"evaluation episodes are candidates (all runs if none does). " + text
            )
        return text


def _number(name: str, value: Any, what: str) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"select.{name} must be {what}, got {value!r}") from None


def pareto_mask(reward: np.ndarray, safety: np.ndarray) -> np.ndarray:
    """Boolean mask of the Pareto-optimal points (maximise reward, minimise safety)."""
    reward = np.asarray(reward, dtype=float)
    safety = np.asarray(safety, dtype=float)
    n = len(reward)
    mask = np.ones(n, dtype=bool)
    for i in range(n):
        better_eq = (reward >= reward[i]) & (safety <= safety[i])
        strict = (reward > reward[i]) | (safety < safety[i])
        if np.any(better_eq & strict):
            mask[i] = False
    return mask


def safety_quantities(columns: Any) -> list[str]:
    """The quantities :func:`~ltlsafe.report.results.metric` can read from these columns
    (``dtmc_<backend>_<q>`` or ``<q>_mean``), the usual ones first."""
    found: set[str] = set()
    for column in map(str, columns):
        for backend in BACKEND_ORDER:
            if column.startswith(f"dtmc_{backend}_"):
                found.add(column[len(f"dtmc_{backend}_") :])
        if column.endswith("_mean"):
            found.add(column[: -len("_mean")])
    return [q for q in QUANTITIES if q in found] + sorted(found - set(QUANTITIES))


def candidates(df: pd.DataFrame, rule: SelectionRule) -> pd.DataFrame:
    """The candidate runs with columns ``reward``, ``safety``, ``safety_source``, ``pareto``."""
    ok = df[df["status"] == "ok"].copy() if "status" in df.columns else df.copy()
    if ok.empty:
        return ok.assign(reward=[], safety=[], safety_source=[], pareto=[])
    if rule.reward_metric not in ok.columns:
        raise ConfigError(
            f"select.reward_metric {rule.reward_metric!r} is not a results column; "
            f"columns: {', '.join(map(str, ok.columns))}"
        )
    available = safety_quantities(ok.columns)
    if rule.safety_metric not in available:
        raise ConfigError(
            f"select.safety_metric {rule.safety_metric!r} is not a quantity of these results; "
            f"known: {', '.join(available) or 'none'}"
        )
    ok["reward"] = pd.to_numeric(ok[rule.reward_metric], errors="coerce")
    ok["safety"] = [metric(r, rule.safety_metric) for _, r in ok.iterrows()]
    ok["safety_source"] = [metric_source(r, rule.safety_metric) for _, r in ok.iterrows()]
    finite = np.isfinite(ok["reward"].to_numpy(float)) & np.isfinite(ok["safety"].to_numpy(float))
    ok = ok[finite].copy()
    ok.attrs["completion_filter"] = "off"
    if rule.min_completion > 0 and "completion_rate" in ok.columns:
        done = pd.to_numeric(ok["completion_rate"], errors="coerce") >= rule.min_completion
        if done.any():
            ok = ok[done].copy()
            ok.attrs["completion_filter"] = "applied"
        else:
            ok.attrs["completion_filter"] = "no run meets it: ignored"
    ok["pareto"] = pareto_mask(ok["reward"].to_numpy(float), ok["safety"].to_numpy(float))
    return ok


def select_best(
    df: pd.DataFrame, rule: SelectionRule, *, sweep_dir: str | Path | None = None
) -> dict[str, Any]:
    """Apply the rule to a results table; returns the content of ``best.json``.

    The result has ``rule`` (text), the rule's fields, ``threshold_met``, ``best`` (the
    chosen run, or ``None`` when there is no candidate), ``pareto_front`` (sorted by safety)
    and ``n_candidates``.
    """
    table = candidates(df, rule)
    out: dict[str, Any] = {
        "rule": rule.describe(),
        "safety_metric": rule.safety_metric,
        "threshold": rule.threshold,
        "reward_metric": rule.reward_metric,
        "min_completion": rule.min_completion,
        "completion_filter": table.attrs.get("completion_filter", "off"),
        "n_candidates": len(table),
        "threshold_met": False,
        "best": None,
        "pareto_front": [],
    }
    if table.empty:
        return out
    front = table[table["pareto"]].copy()
    timesteps = pd.Series(front.get("total_timesteps", 0), index=front.index)
    front["_ts"] = pd.to_numeric(timesteps, errors="coerce").fillna(0)
    out["pareto_front"] = [
        _describe(r, sweep_dir) for _, r in front.sort_values(["safety", "reward"]).iterrows()
    ]
    within = front[front["safety"] <= rule.threshold]
    if not within.empty:
        order = within.assign(_neg=-within["reward"]).sort_values(
            ["_neg", "safety", "_ts", "run_id"], kind="mergesort"
        )
        out["threshold_met"] = True
    else:
        order = front.assign(_neg=-front["reward"]).sort_values(
            ["safety", "_neg", "run_id"], kind="mergesort"
        )
    out["best"] = _describe(order.iloc[0], sweep_dir)
    return out


def _describe(row: pd.Series, sweep_dir: str | Path | None) -> dict[str, Any]:
    entry: dict[str, Any] = {"run_id": str(row["run_id"])}
    for key in ("mode", "total_timesteps", "learning_rate", "seed"):
        if key in row.index:
            value = row[key]
            entry[key] = value.item() if hasattr(value, "item") else value
    entry["reward"] = float(row["reward"])
    entry["safety"] = float(row["safety"])
    entry["safety_source"] = str(row["safety_source"])
    if sweep_dir is not None:
        runs = Path(sweep_dir) / "runs"
        run_dir = runs / check_run_id(entry["run_id"])
        entry["run_dir"] = str(run_dir)
        model = run_dir / "model.zip"
        # Only a model inside this sweep: a symlinked folder must not lead best.json (and the
        # report, which loads the model) elsewhere.
        inside = model.resolve().is_relative_to(runs.resolve())
        entry["model"] = str(model) if inside and model.is_file() else None
    return entry
