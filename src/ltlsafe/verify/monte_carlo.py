"""Monte Carlo estimates from recorded episodes: the sample side of every DTMC value.

:func:`monte_carlo_estimates` turns a trajectory table into per-quantity estimates with
confidence intervals (:mod:`ltlsafe.stats`): means with a Student-t interval for totals, and
proportions with a Wilson interval for events. What is estimated comes from the caller (the
environment's profile): reward structures by their recorded column, and events such as
"never a collision". The generic ones are always there:

``steps``          episode length (mean)
``cost``           monitor violations per episode (mean)
``done``           the episode terminated (proportion)
``satisfied``      the monitor never reported a violation (proportion)
``done_within_k``  terminated after at most ``horizon`` steps (proportion; with ``horizon``)

Their DTMC counterparts: ``R{"steps"}=? [F "done" | "cut"]`` ↔ ``steps``,
``P=? [G !"collision"]`` ↔ ``no_collision``, ``P=? [F<=k "done"]`` ↔ ``done_within_k`` (an
episode of length L enters ``done`` after L transitions).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from ltlsafe.logic.monitor import Verdict
from ltlsafe.rundir.trajectories import episode_starts
from ltlsafe.stats import Estimate, mean_ci, proportion_ci


def episode_totals(
    df: pd.DataFrame, columns: Mapping[str, str] | None = None
) -> dict[str, np.ndarray]:
    """Per-episode totals: ``steps``, ``cost``, ``terminated``, ``violated``, and ``columns``.

    Args:
        df: A trajectory table.
        columns: Name → recorded column to sum per episode (a Boolean column counts its true
            steps); columns the table lacks are skipped.

    Returns:
        ``(E,)`` arrays; ``terminated`` and ``violated`` (the monitor's verdict was VIOLATED
        at some step) are Boolean. Vectorised with ``np.add.reduceat``.
    """
    starts = episode_starts(df)
    n = len(df)
    last = np.r_[starts[1:] - 1, n - 1]
    out: dict[str, np.ndarray] = {
        "steps": np.diff(np.r_[starts, n]).astype(np.float64),
        "terminated": df["terminated"].to_numpy(dtype=bool)[last],
        "cost": np.add.reduceat(df["cost"].to_numpy(dtype=np.float64), starts),
    }
    violated = (df["verdict"].to_numpy() == Verdict.VIOLATED).astype(np.float64)
    out["violated"] = np.add.reduceat(violated, starts) > 0
    for name, column in (columns or {}).items():
        if column in df.columns:
            out[name] = np.add.reduceat(df[column].to_numpy().astype(np.float64), starts)
    return out


def monte_carlo_estimates(
    df: pd.DataFrame,
    *,
    horizon: int | None = None,
    confidence: float = 0.95,
    rewards: Mapping[str, str] | None = None,
    events: Mapping[str, tuple[str, str]] | None = None,
) -> dict[str, Estimate]:
    """Monte Carlo estimates with confidence intervals from the recorded episodes.

    Args:
        df: A trajectory table.
        horizon: The step limit, for ``done_within_k``.
        confidence: Level of every interval.
        rewards: Estimate name → column whose episode total is averaged (a profile's
            ``rewards``: ``battery`` → ``battery_used``).
        events: Estimate name → ``("never" | "ever", column)``: the fraction of episodes in
            which the Boolean column was never / at some step true (a profile's
            ``mc_events``).

    Returns:
        Estimates by name, means first (``steps``, ``cost``, then ``rewards``), then
        proportions (``events``, ``done``, ``satisfied``, ``done_within_k``); a reward or
        event whose column is not recorded is left out.
    """
    event_columns = {f"event:{name}": column for name, (_, column) in (events or {}).items()}
    totals = episode_totals(df, {**(rewards or {}), **event_columns})
    n = len(totals["steps"])
    out: dict[str, Estimate] = {}
    for name in ("steps", "cost", *(rewards or {})):
        if name in totals:
            out[name] = mean_ci(totals[name], confidence)
    flags: dict[str, np.ndarray] = {}
    for name, (kind, _) in (events or {}).items():
        if f"event:{name}" in totals:
            hits = totals[f"event:{name}"] > 0
            flags[name] = ~hits if kind == "never" else hits
    flags["done"] = totals["terminated"]
    flags["satisfied"] = ~totals["violated"]
    if horizon is not None:
        flags["done_within_k"] = totals["terminated"] & (totals["steps"] <= horizon)
    for name, flag in flags.items():
        out[name] = proportion_ci(int(np.count_nonzero(flag)), n, confidence)
    return out
