"""The report's figures (PNG, matplotlib's Agg backend) and the environment media.

Every function writes into ``figures/`` and returns :class:`Figure` records whose captions
are two sentences: what the figure shows, and what our data say (computed from the data).

- ``reward_episodes.png`` — per-episode evaluation reward with vs without the constraint,
  one panel per config (the paper's Figures 3–5);
- ``steps_collisions.png`` — bar graphs of steps and collisions (violations) per config;
- ``bubble.png`` — battery vs radiation (collisions for serving), reward as bubble size;
- ``heatmap_<mode>.png`` — reward and safety over timesteps × learning rate;
- ``learning_curves.png`` — training reward against timesteps, from ``progress.csv``;
- ``pareto.png`` — the Pareto front of reward vs the safety metric, the pick marked;
- ``environment.png`` and ``episode.gif`` — the environment, and one episode of the picked
  model (a random policy when no model is available).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ltlsafe.atomic import atomic_path
from ltlsafe.report.figure_types import Figure, guarded
from ltlsafe.report.results import episode_rewards
from ltlsafe.report.tables import (
    WITH,
    WITHOUT,
    _group,
    configs,
    fmt,
    modes,
    reward_stats,
    split_arm,
    stat,
)

_MODE_COLOURS = {
    "penalty": "#1f77b4",
    "none": "#d62728",
    "lagrangian": "#2ca02c",
    "shield": "#9467bd",
}
_MODE_LABELS = {
    "penalty": "with constraint (penalty)",
    "none": "without constraint",
    "lagrangian": "lagrangian",
    "shield": "shield",
}


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    _plt().close(fig)
    return path


def safety_quantity(experiment: str) -> str:
    """The per-episode safety count: ``collisions`` (serving) or ``violations`` (the others)."""
    return "collisions" if experiment == "serving" else "violations"


def _mode_colour(mode: str) -> str:
    """The arm's colour: its mode's (``"sac penalty"`` is coloured as ``penalty``)."""
    return _MODE_COLOURS.get(mode, _MODE_COLOURS.get(split_arm(mode)[1], "#7f7f7f"))


#: Marker per learner of a sweep over learners (``"<algo> <mode>"`` arms), in order.
_LEARNER_MARKERS = ("o", "^", "s", "D", "v", "P")


def _learner_marker(arm: str, learners: list[str]) -> str:
    learner = split_arm(arm)[0]
    if learner not in learners:
        return "o"
    return _LEARNER_MARKERS[learners.index(learner) % len(_LEARNER_MARKERS)]


def reward_episodes(df: pd.DataFrame, sweep_dir: Path, out: Path) -> Figure | None:
    """Per-episode evaluation reward, one panel per config, one line per mode (first seed)."""
    plt = _plt()
    cfgs = configs(df)
    if not cfgs:
        return None
    cols = min(3, len(cfgs)) if len(cfgs) <= 6 else 5
    rows = math.ceil(len(cfgs) / cols)
    fig, axes = plt.subplots(
        rows, cols, figsize=(4.2 * cols, 2.9 * rows), squeeze=False, sharey=True
    )
    higher = compared = 0
    for ax, (ts, lr) in zip(axes.flat, cfgs):
        for mode in modes(df):
            group = _group(df, ts, lr, mode)
            if group.empty:
                continue
            rewards = episode_rewards(sweep_dir, str(group.iloc[0]["run_id"]))
            if rewards.size:
                ax.plot(
                    np.arange(1, rewards.size + 1),
                    rewards,
                    color=_mode_colour(mode),
                    lw=1.2,
                    label=_MODE_LABELS.get(mode, mode),
                )
        a, b = reward_stats(df, ts, lr, WITH)["mean"], reward_stats(df, ts, lr, WITHOUT)["mean"]
        if not (math.isnan(a) or math.isnan(b)):
            compared += 1
            higher += a > b
        ax.set_title(f"timesteps = {ts:,}, lr = {lr:g}", fontsize=9)
        ax.set_xlabel("episode", fontsize=8)
        ax.grid(alpha=0.3)
    for ax in axes.flat[len(cfgs) :]:
        ax.axis("off")
    axes[0][0].set_ylabel("evaluation reward")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    if handles:
        fig.legend(
            handles,
            labels,
            loc="upper center",
            ncol=len(labels),
            fontsize=8,
            bbox_to_anchor=(0.5, 1.04),
        )
    fig.tight_layout()
    path = _save(fig, out / "reward_episodes.png")
    data = (
        f"In {higher} of {compared} configs the constrained model's mean evaluation reward is above "
        f"the unconstrained one's."
        if compared
        else "No config has both modes to compare."
    )
    return Figure(
        "reward_episodes",
        path,
        "Evaluation reward per episode (the paper's Figures 3–5)",
        "Each panel plots the reward of every evaluation episode for one (timesteps, learning rate) "
        "config, one line per constraint mode (first seed). " + data,
    )


def steps_collisions(df: pd.DataFrame, experiment: str, out: Path) -> Figure | None:
    """Grouped bars: steps to finish and safety count per config and mode, MC CIs as error bars."""
    plt = _plt()
    cfgs = configs(df)
    present = modes(df)
    if not cfgs or not present:
        return None
    safety = safety_quantity(experiment)
    fig, axes = plt.subplots(1, 2, figsize=(max(8, 1.1 * len(cfgs) * len(present)), 3.6))
    x = np.arange(len(cfgs))
    width = 0.8 / len(present)
    for ax, quantity, label in ((axes[0], "steps", "steps to complete"), (axes[1], safety, safety)):
        for i, mode in enumerate(present):
            s = [stat(df, ts, lr, mode, quantity) for ts, lr in cfgs]
            values = np.array([v["value"] for v in s])
            low = np.array(
                [v["value"] - max(v["low"], 0.0) if not math.isnan(v["low"]) else 0.0 for v in s]
            )
            high = np.array(
                [v["high"] - v["value"] if not math.isnan(v["high"]) else 0.0 for v in s]
            )
            err = np.clip(np.vstack([low, high]), 0, None)
            ax.bar(
                x + (i - (len(present) - 1) / 2) * width,
                np.nan_to_num(values),
                width,
                yerr=err,
                capsize=2,
                color=_mode_colour(mode),
                label=_MODE_LABELS.get(mode, mode),
            )
        ax.set_xticks(x, [f"{ts // 1000}k\n{lr:g}" for ts, lr in cfgs], fontsize=7)
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=7)
    for ax in axes:
        ax.set_ylim(bottom=0)  # counts: a t-interval's negative lower end is clipped at 0
    fig.tight_layout()
    path = _save(fig, out / "steps_collisions.png")
    worst = max(
        ((stat(df, ts, lr, m, safety)["value"], m, ts, lr) for ts, lr in cfgs for m in present),
        key=lambda t: -math.inf if math.isnan(t[0]) else t[0],
    )
    return Figure(
        "steps_collisions",
        path,
        f"Steps and {safety} per config (Tables 1–2 as bar graphs)",
        f"Bars give the expected steps to complete the mission (left) and the expected {safety} per "
        f"episode (right) from the DTMC, per config and mode, with Monte Carlo 95 % CIs. "
        f"The most {safety} occur with mode {worst[1]} at {worst[2]:,}/{worst[3]:g} ({fmt(worst[0])}).",
    )


def bubble(df: pd.DataFrame, experiment: str, out: Path) -> Figure | None:
    """Battery (x) vs radiation (y; collisions for serving), reward as bubble size."""
    plt = _plt()
    cfgs = configs(df)
    if not cfgs:
        return None
    y_q = "radiation" if experiment == "nuclear" else safety_quantity(experiment)
    fig, ax = plt.subplots(figsize=(6.5, 4.6))
    points = []
    for mode in modes(df):
        for ts, lr in cfgs:
            b, y = stat(df, ts, lr, mode, "battery")["value"], stat(df, ts, lr, mode, y_q)["value"]
            r = reward_stats(df, ts, lr, mode)["mean"]
            if not (math.isnan(b) or math.isnan(y) or math.isnan(r)):
                points.append((mode, ts, lr, b, y, r))
    if not points:
        _plt().close(fig)
        return None
    rewards = np.array([p[5] for p in points])
    span = float(rewards.max() - rewards.min()) or 1.0
    for mode in {p[0] for p in points}:
        sel = [p for p in points if p[0] == mode]
        sizes = [40 + 600 * (p[5] - rewards.min()) / span for p in sel]
        ax.scatter(
            [p[3] for p in sel],
            [p[4] for p in sel],
            s=sizes,
            alpha=0.55,
            color=_mode_colour(mode),
            edgecolors="k",
            linewidths=0.5,
            label=_MODE_LABELS.get(mode, mode),
        )
    for p in points:
        ax.annotate(f"{p[1] // 1000}k/{p[2]:g}", (p[3], p[4]), fontsize=6, ha="center", va="center")
    ax.set_xlabel("expected battery consumption per episode")
    ax.set_ylabel(f"expected {y_q} per episode")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, markerscale=0.5)
    path = _save(fig, out / "bubble.png")
    corr = (
        float(np.corrcoef([p[3] for p in points], [p[4] for p in points])[0, 1])
        if len(points) > 2
        else float("nan")
    )
    return Figure(
        "bubble",
        path,
        f"Battery vs {y_q}, bubble size = mean reward",
        f"Each bubble is one config and mode: battery consumption against {y_q} (DTMC values), its area "
        f"growing with the mean evaluation reward. Across the {len(points)} bubbles the correlation of "
        f"battery and {y_q} is {fmt(corr, 2)}.",
    )


def heatmaps(df: pd.DataFrame, experiment: str, out: Path) -> list[Figure]:
    """Reward, battery and safety over timesteps × learning rate, one figure per main mode."""
    plt = _plt()
    cfgs = configs(df)
    figures: list[Figure] = []
    tss = sorted({c[0] for c in cfgs})
    lrs = sorted({c[1] for c in cfgs})
    if not cfgs:
        return figures
    safety = "radiation" if experiment == "nuclear" else safety_quantity(experiment)
    panels = [("reward", "mean reward"), ("battery", "battery"), (safety, safety)]
    for mode in [m for m in (WITH, WITHOUT) if m in modes(df)]:
        fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
        best_text = ""
        for ax, (quantity, label) in zip(axes, panels):
            grid = np.full((len(tss), len(lrs)), np.nan)
            for i, ts in enumerate(tss):
                for j, lr in enumerate(lrs):
                    if quantity == "reward":
                        grid[i, j] = reward_stats(df, ts, lr, mode)["mean"]
                    else:
                        grid[i, j] = stat(df, ts, lr, mode, quantity)["value"]
            cmap = "viridis" if quantity == "reward" else "viridis_r"
            im = ax.imshow(grid, cmap=cmap, aspect="auto", origin="lower")
            for i in range(len(tss)):
                for j in range(len(lrs)):
                    if not math.isnan(grid[i, j]):
                        ax.text(
                            j,
                            i,
                            fmt(grid[i, j], 3),
                            ha="center",
                            va="center",
                            fontsize=7,
                            color="k",
                            bbox={"facecolor": "white", "alpha": 0.7, "linewidth": 0, "pad": 1},
                        )
            ax.set_xticks(range(len(lrs)), [f"{lr:g}" for lr in lrs], fontsize=7)
            ax.set_yticks(range(len(tss)), [f"{ts:,}" for ts in tss], fontsize=7)
            ax.set_xlabel("learning rate")
            ax.set_title(label, fontsize=9)
            fig.colorbar(im, ax=ax, shrink=0.8)
            if quantity == "reward" and np.isfinite(grid).any():
                bi, bj = (int(v) for v in np.unravel_index(np.nanargmax(grid), grid.shape))
                best_text = f"The highest mean reward in mode {mode} is at {tss[bi]:,} timesteps, lr {lrs[bj]:g} ({fmt(grid[bi, bj])})."
        axes[0].set_ylabel("timesteps")
        fig.tight_layout()
        path = _save(fig, out / f"heatmap_{mode}.png")
        figures.append(
            Figure(
                f"heatmap_{mode}",
                path,
                f"Heatmaps over timesteps × learning rate ({_MODE_LABELS.get(mode, mode)})",
                f"Mean reward, expected battery and expected {safety} for every grid cell in mode {mode} "
                f"(blank cells were not run, e.g. the paper's paired serving grid). " + best_text,
            )
        )
    return figures


_X_COLUMNS = ("timesteps", "total_timesteps", "time/total_timesteps", "step", "steps")
_Y_COLUMNS = (
    "ep_rew_mean",
    "rollout/ep_rew_mean",
    "episode_reward",
    "ep_reward_mean",
    "reward_mean",
    "reward",
)


def learning_curves(df: pd.DataFrame, sweep_dir: Path, out: Path) -> Figure | None:
    """Training reward against timesteps from every run's ``progress.csv`` (first seed per config)."""
    plt = _plt()
    cfgs = configs(df)
    present = modes(df)
    n_cols = min(2, max(1, len(present)))
    n_rows = math.ceil(max(1, len(present)) / n_cols)
    fig, axes = plt.subplots(
        n_rows, n_cols, figsize=(5.2 * n_cols, 3.2 * n_rows), squeeze=False, sharey=True
    )
    for ax in axes.flat[len(present) :]:
        ax.axis("off")
    drawn = 0
    final: dict[str, list[float]] = {}
    cmap = _plt().get_cmap("viridis")
    for ax, mode in zip(axes.flat, present):
        for k, (ts, lr) in enumerate(cfgs):
            group = _group(df, ts, lr, mode)
            if group.empty:
                continue
            curve = _read_curve(sweep_dir / "runs" / str(group.iloc[0]["run_id"]) / "progress.csv")
            if curve is None:
                continue
            x, y = curve
            ax.plot(
                x, y, lw=1, color=cmap(k / max(1, len(cfgs) - 1)), label=f"{ts // 1000}k/{lr:g}"
            )
            final.setdefault(mode, []).append(float(y[-1]))
            drawn += 1
        ax.set_title(_MODE_LABELS.get(mode, mode), fontsize=9)
        ax.set_xlabel("timesteps")
        ax.grid(alpha=0.3)
    if drawn == 0:
        _plt().close(fig)
        return None
    axes[0][0].set_ylabel("training episode reward")
    if len(cfgs) <= 10:
        axes[0][0].legend(fontsize=6)
    fig.tight_layout()
    path = _save(fig, out / "learning_curves.png")
    best_mode = max(final, key=lambda m: np.mean(final[m]))
    return Figure(
        "learning_curves",
        path,
        "Learning curves",
        f"Mean training-episode reward against timesteps for every config (first seed), one panel per "
        f"mode, read from each run's progress.csv. At the end of training mode {best_mode} has the "
        f"highest average final training reward ({fmt(np.mean(final[best_mode]))}).",
    )


def _read_curve(path: Path) -> tuple[np.ndarray, np.ndarray] | None:
    try:
        table = pd.read_csv(path)
    except (OSError, ValueError):
        return None
    x_col = next((c for c in _X_COLUMNS if c in table.columns), None)
    y_col = next((c for c in _Y_COLUMNS if c in table.columns), None)
    if x_col is None or y_col is None:
        return None
    data = table[[x_col, y_col]].apply(pd.to_numeric, errors="coerce").dropna()
    if data.empty:
        return None
    return data[x_col].to_numpy(float), data[y_col].to_numpy(float)


def pareto(table: pd.DataFrame, best: dict[str, Any], out: Path) -> Figure | None:
    """Reward vs safety of every candidate run, the front connected, the pick starred."""
    plt = _plt()
    if table.empty:
        return None
    fig, ax = plt.subplots(figsize=(6.5, 4.4))
    arm = "arm" if "arm" in table else "mode"
    arms = sorted(set(table.get(arm, pd.Series(["run"] * len(table))).astype(str)))
    learners = sorted({split_arm(a)[0] for a in arms} - {""})
    for mode in arms:
        sel = table[table[arm].astype(str) == mode] if arm in table else table
        ax.scatter(
            sel["safety"],
            sel["reward"],
            color=_mode_colour(mode),
            marker=_learner_marker(mode, learners),
            alpha=0.7,
            label=_MODE_LABELS.get(mode, mode),
            s=25,
        )
    front = table[table["pareto"]].sort_values("safety")
    ax.plot(front["safety"], front["reward"], "k--", lw=1, label="Pareto front")
    chosen = best.get("best")
    if chosen:
        ax.scatter(
            [chosen["safety"]],
            [chosen["reward"]],
            marker="*",
            s=260,
            color="gold",
            edgecolors="k",
            zorder=5,
            label="selected",
        )
    threshold = best.get("threshold", math.inf)
    if math.isfinite(float(threshold)):
        ax.axvline(float(threshold), color="grey", lw=0.8, ls=":", label="threshold")
    safety = table["safety"].to_numpy(float)
    typical = float(np.percentile(safety, 75)) if safety.size else 0.0
    if safety.size and safety.max() > 10 * max(typical, 1e-9):
        # One very unsafe run would squash every other point against the axis.
        ax.set_xscale("symlog", linthresh=max(typical, 0.01))
        ax.set_xlim(left=min(0.0, float(safety.min())))
    ax.set_xlabel(f"{best.get('safety_metric', 'safety')} (lower is safer)")
    ax.set_ylabel(best.get("reward_metric", "reward"))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    path = _save(fig, out / "pareto.png")
    pick = (
        f"The rule picks {chosen['run_id']} (reward {fmt(chosen['reward'])}, {best['safety_metric']} {fmt(chosen['safety'])})."
        if chosen
        else "No run qualifies."
    )
    return Figure(
        "pareto",
        path,
        "Model selection: the Pareto front",
        f"Every completed run as reward against {best.get('safety_metric')}; the dashed line joins the "
        f"{len(front)} Pareto-optimal runs. " + pick,
    )


def build_figures(
    df: pd.DataFrame,
    experiment: str,
    sweep_dir: str | os.PathLike[str],
    selection_table: pd.DataFrame,
    best: dict[str, Any],
    *,
    media: bool = True,
    paper: bool = True,
) -> list[Figure]:
    """Every figure of the report, in report order; figures without data are left out.

    ``paper=False`` (an experiment that is not the paper's) leaves out the paper's figures
    (steps vs collisions, the bubble chart, the heatmaps): the environment picture and GIF,
    reward per episode, learning curves and the Pareto front remain.
    """
    from ltlsafe.report.media import environment_media

    root = Path(sweep_dir)
    out = root / "figures"
    out.mkdir(parents=True, exist_ok=True)
    figures: list[Figure | None] = []
    if media:
        figures += guarded("environment", environment_media, experiment, root, out, best)
    figures += guarded("reward_episodes", reward_episodes, df, root, out)
    if paper:
        figures += guarded("steps_collisions", steps_collisions, df, experiment, out)
        figures += guarded("bubble", bubble, df, experiment, out)
        figures += guarded("heatmaps", heatmaps, df, experiment, out)
    figures += guarded("learning_curves", learning_curves, df, root, out)
    figures += guarded("pareto", pareto, selection_table, best, out)
    return [f for f in figures if f is not None]
