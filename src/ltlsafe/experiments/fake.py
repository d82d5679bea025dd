"""A fast, deterministic stand-in for the real cell (tests, benchmarks, report demos).

``ltlsafe sweep CONFIG --cell ltlsafe.experiments.fake:fake_cell`` runs a whole sweep in
seconds: metrics are drawn from a generator seeded by the cell's overrides (so the local
pool and Ray give identical numbers), shaped like the paper's trends (more timesteps →
more reward, the constraint → fewer collisions), with the same metric names as the real
cell (docs/report.md).

Misbehaviour for tests is switched on per run id by a file ``fake_control.json`` in the
sweep directory (not in the cell config, so a resumed sweep sees the same cells):
``{"fail": [ids], "kill": [ids], "interrupt": [ids], "hang": [ids], "kill_once": [ids],
"hang_unstoppable": [ids]}`` (the last hangs with ``SIGALRM`` ignored, as a cell stuck in C
code, which ``--cell-timeout``'s alarm cannot reach).
Every call appends its run id to ``fake_calls.log`` there.
"""

from __future__ import annotations

import json
import os
import signal
import time
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from ltlsafe.atomic import write_json, write_text
from ltlsafe.config import TrainConfig
from ltlsafe.experiments.grid import Cell


def noop_cell(cell: Cell, run_dir: Path) -> dict[str, Any]:
    """Does nothing: measures the sweep runner's own overhead per cell."""
    return {}


def fake_cell(cell: Cell, run_dir: Path) -> dict[str, Any]:
    """Deterministic synthetic metrics for ``cell``; writes ``config.json`` and ``progress.csv``."""
    sweep_dir = run_dir.parent.parent
    with open(sweep_dir / "fake_calls.log", "a", encoding="utf-8") as log:
        log.write(cell.run_id + "\n")
    control = _control(sweep_dir)
    if cell.run_id in control.get("fail", []):
        raise RuntimeError(f"fake failure requested for {cell.run_id}")
    if cell.run_id in control.get("interrupt", []):
        raise KeyboardInterrupt
    if cell.run_id in control.get("kill", []):
        os.kill(os.getpid(), signal.SIGKILL)
    if cell.run_id in control.get("kill_once", []):
        marker = sweep_dir / f"killed_once.{cell.run_id}"
        if not marker.exists():
            marker.write_text("1")
            os.kill(os.getpid(), signal.SIGKILL)
    if cell.run_id in control.get("hang", []):
        while True:
            time.sleep(0.1)
    if cell.run_id in control.get("hang_unstoppable", []):
        signal.signal(signal.SIGALRM, signal.SIG_IGN)
        while True:
            time.sleep(0.1)
    return synthetic_metrics(cell, run_dir)


def synthetic_metrics(cell: Cell, run_dir: Path) -> dict[str, Any]:
    """The synthetic metrics (also writes the run's ``config.json`` and ``progress.csv``)."""
    config = cell.config()
    key = json.dumps(cell.overrides, sort_keys=True, default=str).encode()
    rng = np.random.default_rng(zlib.crc32(key))
    # Unset keys take the training defaults, as the real cell's runs do (results.csv says so).
    defaults = TrainConfig().to_dict()
    ts = float(
        cell.nominal.get(
            "total_timesteps", config.get("total_timesteps", defaults["total_timesteps"])
        )
    )
    lr = float(config.get("learning_rate", defaults["learning_rate"]))
    mode = str(config.get("mode", defaults["mode"]))
    skill = min(1.0, ts / 100_000) * (1.0 - abs(np.log10(lr / 6e-4)) * 0.3)
    constrained = mode != "none"
    episodes = int(cell.evaluate.get("episodes", 20))
    base_reward = 12.0 * skill - (0.0 if constrained else 3.0)
    rewards = rng.normal(base_reward, 1.5 - skill, size=episodes)
    collisions = max(0.0, (3.5 - 3.0 * skill) * (0.4 if constrained else 1.0)) + rng.uniform(0, 0.1)
    if mode == "shield":
        collisions = 0.0
    steps = 40 + 160 * (1 - skill) * (0.7 if constrained else 1.0) + rng.uniform(0, 5)
    battery = 60 + 400 * (1 - skill) + rng.uniform(0, 10)
    radiation = max(0.0, 0.6 * (1 - skill) + rng.uniform(0, 0.05))
    half = 1.96 * rewards.std(ddof=1) / np.sqrt(episodes)

    write_json(run_dir / "config.json", config)
    lines = ["timesteps,ep_rew_mean,ep_cost_mean"]
    for i in range(1, 11):
        frac = i / 10
        lines.append(
            f"{int(ts * frac)},{base_reward * frac + rng.normal(0, 0.3):.4f},{collisions / frac:.4f}"
        )
    write_text(run_dir / "progress.csv", "\n".join(lines) + "\n")

    def ci(mean: float, spread: float) -> dict[str, float]:
        return {"mean": mean, "ci_low": mean - spread, "ci_high": mean + spread}

    metrics: dict[str, Any] = {
        "reward_mean": float(rewards.mean()),
        "reward_std": float(rewards.std(ddof=1)),
        "reward_var": float(rewards.var(ddof=1)),
        "reward_min": float(rewards.min()),
        "reward_max": float(rewards.max()),
        "reward_ci_low": float(rewards.mean() - half),
        "reward_ci_high": float(rewards.mean() + half),
        "completion_rate": float(min(1.0, 0.3 + skill)),
        "episodes": episodes,
        "episode_rewards": [float(r) for r in rewards],
        "dtmc_states": int(episodes * steps),
        "dtmc_transitions": int(episodes * steps * 1.1),
        "time_train_s": 0.0,
        "time_evaluate_s": 0.0,
        "time_verify_s": 0.0,
    }
    for name, value, spread in (
        ("steps", steps, 4.0),
        ("collisions", collisions, 0.2),
        ("violations", collisions, 0.2),
        ("battery", battery, 8.0),
        ("radiation", radiation, 0.03),
    ):
        for suffix, v in ci(float(value), spread).items():
            metrics[f"{name}_{suffix}"] = v
        for backend in ("storm", "builtin"):
            metrics[f"dtmc_{backend}_{name}"] = float(value)
    p_safe = float(np.exp(-collisions))
    metrics["dtmc_storm_p_safe"] = metrics["dtmc_builtin_p_safe"] = p_safe
    return metrics


def _control(sweep_dir: Path) -> dict[str, list[str]]:
    try:
        data = json.loads((sweep_dir / "fake_control.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return {str(k): [str(x) for x in v] for k, v in data.items() if isinstance(v, list)}
