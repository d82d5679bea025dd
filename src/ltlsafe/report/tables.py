"""The paper's Tables 1–4 in their layout, from a results table, with the paper's numbers beside.

One row per config (total timesteps, learning rate). "With constraint" is mode ``penalty``
(the paper's method), "without" is mode ``none``; ``lagrangian`` and ``shield`` get extra
columns. Values of Tables 1, 2 and 4 are DTMC values (the paper's were PRISM's) averaged over
seeds, with the Monte Carlo 95 % CI beside them (over seeds when there are several, else
over the run's evaluation episodes). Reward tables are Monte Carlo statistics of the
evaluation episodes. Quick sweeps scale the timesteps; their rows name the paper config
they stand for, and the paper's numbers are shown for it (read them as a reference, not as a
like-for-like comparison).
"""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from ltlsafe.report import paper
from ltlsafe.report.results import metric, paper_key

WITH, WITHOUT = "penalty", "none"
EXTRA_MODES = ("lagrangian", "shield")


@dataclass
class Table:
    """A rendered-ready table.

    Attributes:
        key: Short identifier (``table1`` …).
        title: Title line, in the paper's wording.
        header: Column names.
        rows: Cell texts, one list per config.
        note: A sentence under the table (sources, units).
    """

    key: str
    title: str
    header: list[str]
    rows: list[list[str]] = field(default_factory=list)
    note: str = ""

    def markdown(self) -> str:
        """GitHub-flavoured Markdown."""
        lines = [f"### {self.title}", ""]
        lines.append("| " + " | ".join(self.header) + " |")
        lines.append("|" + "|".join("---" for _ in self.header) + "|")
        lines += ["| " + " | ".join(row) + " |" for row in self.rows]
        if self.note:
            lines += ["", f"_{self.note}_"]
        return "\n".join(lines) + "\n"

    def html(self) -> str:
        """An HTML ``<table>`` with its title and note."""
        head = "".join(f"<th>{html.escape(h)}</th>" for h in self.header)
        body = "".join(
            "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>"
            for row in self.rows
        )
        note = f"<p class='note'>{html.escape(self.note)}</p>" if self.note else ""
        return (
            f"<h3 id='{self.key}'>{html.escape(self.title)}</h3>"
            f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>{note}"
        )


def fmt(value: Any, digits: int = 4) -> str:
    """A number with ``digits`` significant digits; "–" for missing, "∞" for infinite."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return "–"
    if math.isnan(v):
        return "–"
    if math.isinf(v):
        return "∞" if v > 0 else "−∞"
    return f"{v:.{digits}g}"


def fmt_ci(low: Any, high: Any) -> str:
    """``[low, high]`` or "–"."""
    a, b = fmt(low), fmt(high)
    return "–" if a == "–" or b == "–" else f"[{a}, {b}]"


def configs(df: pd.DataFrame) -> list[tuple[Any, Any]]:
    """The configs (timesteps, learning rate) of completed runs, sorted."""
    ok = _ok(df)
    if ok.empty or "total_timesteps" not in ok.columns or "learning_rate" not in ok.columns:
        return []
    ts = pd.to_numeric(ok["total_timesteps"], errors="coerce").to_numpy(float)
    lr = pd.to_numeric(ok["learning_rate"], errors="coerce").to_numpy(float)
    # A row without a number in either is no config (NaN would match no row, not even its own).
    finite = np.isfinite(ts) & np.isfinite(lr)
    return sorted({(int(t), float(r)) for t, r in zip(ts[finite], lr[finite])})


def config_label(df: pd.DataFrame, ts: int, lr: float) -> str:
    """``"40,000, 0.001"``; a quick cell adds the paper config it stands for."""
    group = _group(df, ts, lr)
    label = f"{ts:,}, {lr:g}"
    if not group.empty:
        pts, _ = paper_key(group.iloc[0])
        if not math.isnan(pts) and int(pts) != ts:
            label += f" (paper {int(pts):,})"
    return label


def _arm_column(df: pd.DataFrame) -> str:
    """The column that names a run's study arm: ``arm`` (results.csv), else ``mode``."""
    return "arm" if "arm" in df.columns else "mode"


def split_arm(arm: str) -> tuple[str, str]:
    """``(learner, mode)`` of an arm: ``"sac penalty"`` → ``("sac", "penalty")``, ``"none"`` → ``("", "none")``."""
    learner, _, mode = arm.rpartition(" ")
    return learner, mode


def modes(df: pd.DataFrame) -> list[str]:
    """Arms present among completed runs, in the order with, without, lagrangian, shield.

    An arm is the constraint mode, or a block's label (``report: {arms: ...}`` of the sweep
    file) for runs that share a mode but not a design, e.g. an ablation. A sweep over
    learners names its arms ``"<algo> <mode>"``: grouped by learner, each in that order.
    """
    ok = _ok(df)
    if ok.empty or _arm_column(ok) not in ok.columns:
        return []
    present = set(ok[_arm_column(ok)].astype(str))
    order = [WITH, WITHOUT, *EXTRA_MODES]

    def position(arm: str) -> tuple[str, int, str]:
        learner, mode = split_arm(arm)
        return (learner, order.index(mode) if mode in order else len(order), arm)

    return sorted(present, key=position)


def stat(
    df: pd.DataFrame, ts: int, lr: float, mode: str, quantity: str, *, column: str | None = None
) -> dict[str, float]:
    """Seed-averaged ``value`` (DTMC preferred) and MC ``mean``, ``low``, ``high`` of a quantity.

    ``column`` names the per-run Monte Carlo column when it is not ``<quantity>_mean``
    (``completion_rate``).
    """
    group = _group(df, ts, lr, mode)
    nan = float("nan")
    if group.empty:
        return {"value": nan, "mean": nan, "low": nan, "high": nan, "n": 0}
    values = [metric(r, quantity) for _, r in group.iterrows()]
    finite = [v for v in values if not math.isnan(v)]
    col = column or f"{quantity}_mean"
    means = (
        pd.to_numeric(group[col], errors="coerce").dropna().to_numpy(float)
        if col in group
        else np.zeros(0)
    )
    low = high = nan
    if len(means) >= 2:
        # A t-interval across seeds (one mean per trained model), clipped at 0 for totals.
        from ltlsafe.stats import mean_ci

        across = mean_ci(means, 0.95)
        low, high = across.low, across.high
    elif len(means) == 1:
        low = _num(group.iloc[0].get(f"{column or quantity}_ci_low"))
        high = _num(group.iloc[0].get(f"{column or quantity}_ci_high"))
    return {
        "value": float(np.mean(finite)) if finite else nan,
        "mean": float(means.mean()) if len(means) else nan,
        "low": float(low),
        "high": float(high),
        "n": len(group),
    }


def reward_stats(df: pd.DataFrame, ts: int, lr: float, mode: str) -> dict[str, float]:
    """Evaluation reward of a config: mean (over seeds), CI, variance (mean over seeds),
    highest and lowest episode over all seeds."""
    group = _group(df, ts, lr, mode)
    s = stat(df, ts, lr, mode, "reward")
    nan = float("nan")

    def col(name: str, how: str) -> float:
        if group.empty or name not in group:
            return nan
        values = pd.to_numeric(group[name], errors="coerce").dropna()
        if values.empty:
            return nan
        return float(getattr(values, how)())

    return {
        "mean": s["mean"],
        "low": s["low"],
        "high": s["high"],
        "variance": col("reward_var", "mean"),
        "std": col("reward_std", "mean"),
        "max": col("reward_max", "max"),
        "min": col("reward_min", "min"),
        "n": s["n"],
    }


def quantity_table(
    df: pd.DataFrame, key: str, title: str, quantity: str, paper_table: dict | None, unit: str
) -> Table:
    """Tables 1 and 2: a quantity with vs without the constraint, plus the extra modes."""
    present = modes(df)
    header = ["Timesteps, LR"]
    for mode, label in ((WITH, "With constraint"), (WITHOUT, "Without constraint")):
        if mode in present:
            header += [f"{label}", "95 % CI (MC)"]
            if paper_table is not None:
                header.append(f"Paper, {label.lower()}")
    extra = [m for m in present if m not in (WITH, WITHOUT)]
    header += [m.capitalize() for m in extra]
    table = Table(key, title, header)
    for ts, lr in configs(df):
        row = [config_label(df, ts, lr)]
        pk = _paper_config(df, ts, lr)
        entry = paper.lookup(paper_table, *pk) if paper_table is not None else None
        for index, mode in enumerate((WITH, WITHOUT)):
            if mode not in present:
                continue
            s = stat(df, ts, lr, mode, quantity)
            row += [fmt(s["value"]), fmt_ci(s["low"], s["high"])]
            if paper_table is not None:
                row.append(fmt(entry[index]) if entry else "–")
        for mode in extra:
            row.append(fmt(stat(df, ts, lr, mode, quantity)["value"]))
        table.rows.append(row)
    table.note = (
        f"{unit}. Ours: DTMC value (Storm) averaged over seeds; CI: Monte Carlo 95 % interval (several seeds: a t-interval across the seed means). "
        "With = mode penalty (the paper's method), without = mode none."
    )
    return table


def steps_table(df: pd.DataFrame, paper_table: dict | None) -> Table:
    """Table 1, with failing kept apart from being slow.

    Per mode: the share of episodes that completed the mission, the steps to finish of the
    completed episodes (Monte Carlo mean over seeds with its 95 % CI), and the DTMC's
    expected steps over *all* episodes (truncated ones count their full length, so it mixes
    the two; it is what the paper's PRISM figure measures).
    """
    present = modes(df)
    header = ["Timesteps, LR"]
    for mode, label in ((WITH, "with"), (WITHOUT, "without")):
        if mode in present:
            header += [
                f"Completed ({label})",
                f"Steps to finish ({label})",
                "95 % CI",
                f"E[steps], DTMC ({label})",
            ]
            if paper_table is not None:
                header.append(f"Paper ({label})")
    extra = [m for m in present if m not in (WITH, WITHOUT)]
    header += [f"{m.capitalize()}: completed, steps to finish" for m in extra]
    table = Table("table1", "Table 1. The total number of steps to complete the mission", header)
    for ts, lr in configs(df):
        row = [config_label(df, ts, lr)]
        entry = paper.lookup(paper_table, *_paper_config(df, ts, lr)) if paper_table else None
        for index, mode in enumerate((WITH, WITHOUT)):
            if mode not in present:
                continue
            done = stat(df, ts, lr, mode, "completion_rate", column="completion_rate")
            finish = stat(df, ts, lr, mode, "steps_to_finish")
            dtmc = stat(df, ts, lr, mode, "steps")
            row += [
                fmt(done["mean"], 3),
                fmt(finish["mean"]),
                fmt_ci(finish["low"], finish["high"]),
                fmt(dtmc["value"]),
            ]
            if paper_table is not None:
                row.append(fmt(entry[index]) if entry else "–")
        for mode in extra:
            done = stat(df, ts, lr, mode, "completion_rate", column="completion_rate")
            finish = stat(df, ts, lr, mode, "steps_to_finish")
            row.append(f"{fmt(done['mean'], 3)}, {fmt(finish['mean'])}")
        table.rows.append(row)
    table.note = (
        "Completed: share of evaluation episodes that completed the mission (every request "
        "served; the patrol done) before the step limit. Steps to finish: "
        "mean length of the completed episodes only (Monte Carlo, mean over seeds; CI: a "
        "t-interval across seeds, or the run's own with one seed). E[steps]: "
        'R{"steps"}=? [F "done" | "cut"] on the DTMC, over all episodes — a truncated episode '
        "counts its full length, so a low completion rate inflates it. With = mode penalty "
        "(the paper's method), without = mode none."
    )
    return table


def reference_table(references: dict[str, Any], safety: str) -> Table:
    """What the environment allows: reference policies on the same evaluation episodes, the
    lower bound, and (with a known model) the exact optimal and optimal safe policies."""
    header = [
        "Policy",
        "Completed",
        "Steps to finish",
        f"{safety.capitalize()} per episode",
        "Reward",
        "E[steps] (exact)",
        "Battery (exact)",
        "Radiation (exact)",
        "P(violation) (exact)",
    ]
    table = Table("references", "What the environment allows (reference policies)", header)
    for name, m in (references.get("policies") or {}).items():
        table.rows.append(
            [
                name,
                fmt(m.get("completion_rate"), 3),
                fmt(m.get("steps_to_finish_mean")),
                fmt(m.get(f"{safety}_mean")),
                fmt(m.get("reward_mean")),
                *["–"] * 4,
            ]
        )
    bound = (references.get("lower_bound") or {}).get("steps_to_finish")
    if bound is not None:
        table.rows.append(
            ["arrival lower bound (no policy finishes sooner)", "–", fmt(bound), *["–"] * 6]
        )
    optimal = references.get("optimal") or {}
    for key, label in (
        ("unconstrained", "exact optimum, no constraint"),
        ("safe", "exact optimal safe policy"),
    ):
        row = optimal.get(key)
        if key in optimal and row is None:
            table.rows.append([label, "no safe policy exists", *["–"] * 7])
        elif row:
            table.rows.append(
                [
                    label,
                    "–",
                    "–",
                    "–",
                    "–",
                    fmt(row.get("steps")),
                    fmt(row.get("battery")),
                    fmt(row.get("radiation")),
                    fmt(row.get("p_violation")),
                ]
            )
    # Drop the columns nothing filled (a Serving sweep has no exact model).
    keep = [i for i in range(len(header)) if i == 0 or any(r[i] != "–" for r in table.rows)]
    table.header = [header[i] for i in keep]
    table.rows = [[r[i] for i in keep] for r in table.rows]
    table.note = (
        f"Evaluated like every run of this sweep (the same {references.get('episodes', '?')} "
        "episodes per evaluation seed, mode none; scripted policies act greedily): the "
        "environment's scripted policies and a uniformly random one. The lower bound replays "
        "each episode's request draws with every request served the step after it appears. "
        "The exact rows solve the environment's transition model by value iteration for the "
        "discounted return at the runs' γ (the safe one on its product with the spec's "
        "automaton, never violating) and give each policy's undiscounted expected totals."
    )
    return table


def reward_table(
    df: pd.DataFrame,
    key: str,
    title: str,
    mode: str,
    paper_table: dict | None,
    paper_side: str | None,
) -> Table:
    """Table 3 layout for one mode: mean, variance, highest and lowest evaluation reward."""
    header = [
        "Timesteps, LR",
        "Mean Reward",
        "95 % CI",
        "Variance",
        "Highest Reward",
        "Lowest Reward",
    ]
    if paper_table is not None:
        header += ["Paper mean", "Paper variance", "Paper highest", "Paper lowest"]
    table = Table(key, title, header)
    for ts, lr in configs(df):
        if _group(df, ts, lr, mode).empty:
            continue
        r = reward_stats(df, ts, lr, mode)
        row = [
            config_label(df, ts, lr),
            fmt(r["mean"]),
            fmt_ci(r["low"], r["high"]),
            fmt(r["variance"]),
            fmt(r["max"]),
            fmt(r["min"]),
        ]
        if paper_table is not None:
            entry = paper.lookup(paper_table, *_paper_config(df, ts, lr))
            if entry is not None and paper_side is not None:
                entry = entry.get(paper_side)
            if entry:
                variance = entry.get(
                    "variance", entry["std"] ** 2 if "std" in entry else float("nan")
                )
                row += [fmt(entry["mean"]), fmt(variance), fmt(entry["max"]), fmt(entry["min"])]
            else:
                row += ["–"] * 4
        table.rows.append(row)
    table.note = (
        "Per-episode evaluation reward (environment reward before the constraint's penalty, one scale for every mode); mean over seeds, "
        "variance averaged over seeds, highest/lowest over all episodes of all seeds."
        + (
            " The paper's serving figures give a standard deviation; its square is shown as variance."
            if paper_side is not None
            else ""
        )
    )
    return table


def resources_table(df: pd.DataFrame, key: str, title: str, paper_table: dict | None) -> Table:
    """Table 4 layout: battery consumption and radiation exposure per config and mode."""
    present = modes(df)
    has_radiation = _ok(df).filter(like="radiation").notna().any().any()
    quantities = ["battery"] + (["radiation"] if has_radiation else [])
    paper_quantities = list(quantities)
    # Our extra safety column: the DTMC probability of ever violating the nuclear limit.
    if _ok(df).filter(regex=r"^dtmc_.*_p_exceed$").notna().any().any():
        quantities.append("p_exceed")
    names = {
        "battery": "Battery Consumption",
        "radiation": "High Radiation Exposure",
        "p_exceed": "P(exceed)",
    }
    header = ["Timesteps, LR"]
    for mode in present:
        for q in quantities:
            header.append(f"{names[q]} ({mode})")
    if paper_table is not None:
        header += [f"Paper {names[q].lower()}" for q in paper_quantities]
    table = Table(key, title, header)
    for ts, lr in configs(df):
        row = [config_label(df, ts, lr)]
        for mode in present:
            for q in quantities:
                s = stat(df, ts, lr, mode, q)
                row.append(
                    fmt(s["value"])
                    + (f" {fmt_ci(s['low'], s['high'])}" if fmt(s["low"]) != "–" else "")
                )
        if paper_table is not None:
            entry = paper.lookup(paper_table, *_paper_config(df, ts, lr))
            row += [fmt(entry[q]) if entry else "–" for q in paper_quantities]
        table.rows.append(row)
    table.note = (
        "Expected totals per episode: DTMC value averaged over seeds [Monte Carlo 95 % CI]; "
        'P(exceed) = P=? [F "exceed"] on the DTMC. Units are our environment\'s (the paper '
        "does not state its units): compare trends, not magnitudes."
    )
    return table


def runs_table(df: pd.DataFrame) -> Table:
    """Every run with its status, wall time and (for failures) the error."""
    table = Table("runs", "Runs", ["Run", "Status", "Seconds", "Error"])
    for _, r in df.iterrows():
        table.rows.append(
            [
                str(r["run_id"]),
                str(r.get("status", "")),
                fmt(r.get("elapsed_s"), 3),
                str(r.get("error", "") if isinstance(r.get("error"), str) else ""),
            ]
        )
    return table


def build_tables(
    df: pd.DataFrame, experiment: str, references: dict[str, Any] | None = None
) -> list[Table]:
    """The tables of an experiment: serving → Tables 1, 2, rewards, battery; nuclear →
    Tables 3, 4 and the with/without comparisons; other experiments → the same without the
    paper columns. ``references`` (the sweep's ``references.json``) adds the table of what
    the environment allows."""
    serving = experiment == "serving"
    nuclear = experiment == "nuclear"
    present = modes(df)
    safety_q, safety_name = (
        ("collisions", "The number of collisions")
        if not nuclear
        else ("violations", "The number of safety violations (exceed steps)")
    )
    tables = [
        steps_table(df, paper.SERVING_STEPS if serving else None),
        quantity_table(
            df,
            "table2",
            f"Table 2. {safety_name}",
            safety_q,
            paper.SERVING_COLLISIONS if serving else None,
            "Per episode",
        ),
    ]
    for mode in present:
        label = {WITH: "with the safety constraint", WITHOUT: "without the safety constraint"}.get(
            mode, f"mode {mode}"
        )
        if nuclear and mode == WITH:
            tables.append(
                reward_table(
                    df,
                    "table3",
                    "Table 3. Evaluation reward for different models (with the safety constraint)",
                    mode,
                    paper.NUCLEAR_REWARD,
                    None,
                )
            )
        elif serving and mode in (WITH, WITHOUT):
            tables.append(
                reward_table(
                    df,
                    f"reward_{mode}",
                    f"Evaluation reward, {label} (§4.1, Figures 3–5)",
                    mode,
                    paper.SERVING_REWARD,
                    "with" if mode == WITH else "without",
                )
            )
        else:
            tables.append(
                reward_table(df, f"reward_{mode}", f"Evaluation reward, {label}", mode, None, None)
            )
    tables.append(
        resources_table(
            df,
            "table4",
            "Table 4. Quantitative measurements for different models",
            paper.NUCLEAR_QUANT if nuclear else None,
        )
    )
    if references and (references.get("policies") or references.get("optimal")):
        tables.insert(2, reference_table(references, safety_q))
    return tables


def tables_markdown(tables: Sequence[Table], df: pd.DataFrame, experiment: str) -> str:
    """The whole ``tables.md``."""
    parts = [
        (
            f"# {experiment}: the paper's tables, reproduced\n"
            if experiment in ("serving", "nuclear")
            else f"# {experiment}: outcomes per constraint mode\n"
        ),
        "Generated by `ltlsafe report`."
        + (
            " Paper columns quote the seed paper verbatim.\n"
            if experiment in ("serving", "nuclear")
            else "\n"
        ),
    ]
    parts += [t.markdown() for t in tables]
    parts.append(runs_table(df).markdown())
    return "\n".join(parts)


def _paper_config(df: pd.DataFrame, ts: int, lr: float) -> tuple[Any, Any]:
    group = _group(df, ts, lr)
    return paper_key(group.iloc[0]) if not group.empty else (ts, lr)


def _ok(df: pd.DataFrame) -> pd.DataFrame:
    return df[df["status"] == "ok"] if "status" in df.columns else df


def _group(df: pd.DataFrame, ts: int, lr: float, mode: str | None = None) -> pd.DataFrame:
    ok = _ok(df)
    if ok.empty or "total_timesteps" not in ok.columns:
        return ok.iloc[0:0]
    mask = (ok["total_timesteps"].astype(int) == ts) & np.isclose(
        ok["learning_rate"].astype(float), lr, rtol=0, atol=1e-12
    )
    if mode is not None and _arm_column(ok) in ok.columns:
        mask &= ok[_arm_column(ok)].astype(str) == mode
    return ok[mask]


def _num(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("nan")
