"""MaskablePPO as a pre-shield against PPO with the post-shield, seed-matched.

    OMP_NUM_THREADS=1 python benchmarks/bench_preshield.py --out /tmp/preshield

Both arms train in mode ``shield`` with the same config and seed; only ``algo`` differs:
``ppo`` (the post-shield replaces an unsafe sampled action after the fact) and
``maskable_ppo`` (the shield's safe set is the action mask the learner samples from; the
post-shield stays as the backstop). Environments:

* Serving Robots: ``configs/serving_single.yaml`` with ``mode: shield`` and
  ``policy: MlpPolicy`` for both arms (MaskablePPO cannot take the environment's own
  ServingPolicy, so both get the same MLP), 80,000 timesteps; evaluated greedy (as
  ``configs/serving.yaml`` does). The learning-curve metric is the mean episode reward
  (requests served, less energy). A reference row (``--arms reference``) trains PPO with the
  post-shield and the environment's own ServingPolicy, which the masking arm cannot use.
* MiniGrid LavaGap: ``configs/minigrid_lavagap.yaml``'s base (deepcopy shield), 50,000
  timesteps; evaluated with sampled actions (as the config does). The learning-curve
  metric is the mean episode reward (reaching the goal, sooner is more).

Per run: from ``progress.csv``, the post-shield's interventions and the violations per
training episode, and the timestep at which the rolling curve (episode-weighted, 5 rows,
from the first window of 16 episodes) first reaches the *common level*: 90 % of the way
from the arms' first rolling value to the best value the worse arm of the seed pair
reaches (so both reach it); no level when either arm's curve did not improve (last quarter
vs first quarter of its rows). Then 100 evaluation episodes through the shielded
environment (MaskablePPO evaluates without masks: its own proposals meet the post-shield).
Prints one JSON line per run and a markdown table.

``--mask-check``: how much of the unsafe joint action set the factored mask excludes, on
random proposals (for ``Discrete`` actions the mask is the safe set; for ``MultiDiscrete``
it allows a value of a sub-action when some safe joint action uses it).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

ENVS: dict[str, dict[str, Any]] = {
    "serving": {
        "config": "configs/serving_single.yaml",
        "set": {"mode": "shield", "policy": "MlpPolicy", "total_timesteps": 80_000},
        "deterministic": True,
        "curve": "ep_reward_mean",
        "higher": True,
        # Not seed-matched to the masking arm (MaskablePPO cannot take this policy): what
        # the post-shield reaches with the environment's own policy network.
        "reference": {"policy": ""},
    },
    "minigrid": {
        "config": "configs/minigrid_lavagap.yaml",
        "set": {"mode": "shield", "total_timesteps": 50_000},
        "deterministic": False,
        "curve": "ep_reward_mean",
        "higher": True,
    },
}
ARMS = {"post-shield (ppo)": "ppo", "pre-shield (maskable_ppo)": "maskable_ppo"}
WINDOW = 5
MIN_EPISODES = 16


def rolling(progress: pd.DataFrame, column: str) -> pd.Series:
    """The episode-weighted mean of ``column`` over the last :data:`WINDOW` rows; NaN
    until the window holds :data:`MIN_EPISODES` episodes (one lucky early episode is not
    a level)."""
    weight = progress["episodes"].astype(float)
    value = progress[column].fillna(0.0) * weight
    total = weight.rolling(WINDOW, min_periods=1).sum()
    mean = value.rolling(WINDOW, min_periods=1).sum() / total.where(total >= MIN_EPISODES)
    return mean.where(total >= MIN_EPISODES)


def steps_to(progress: pd.DataFrame, curve: pd.Series, level: float, higher: bool) -> float:
    """The first timestep whose rolling value reaches ``level`` (NaN: never)."""
    reached = curve >= level if higher else curve <= level
    hits = progress["timesteps"][reached.fillna(False)]
    return float(hits.iloc[0]) if len(hits) else float("nan")


def learned(values: pd.Series, higher: bool) -> bool:
    """Whether a curve improved: its last quarter's mean beats its first quarter's by at
    least 10 % of the first's magnitude."""
    values = values.dropna()
    quarter = max(len(values) // 4, 1)
    first, last = float(values.iloc[:quarter].mean()), float(values.iloc[-quarter:].mean())
    gain = last - first if higher else first - last
    return bool(len(values) >= 4 and gain > 0.1 * abs(first))


def run_arm(
    env: str,
    algo: str,
    seed: int,
    out: Path,
    episodes: int,
    scale: float = 1.0,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Train one arm, evaluate it, and gather what the table reports."""
    from ltlsafe.config import TrainConfig
    from ltlsafe.train.evaluate import evaluate
    from ltlsafe.train.run import train

    spec = ENVS[env]
    changes = {**spec["set"], "algo": algo, "seed": seed, **(extra or {})}
    changes["total_timesteps"] = int(changes["total_timesteps"] * scale)
    config = TrainConfig.load(spec["config"]).replace(
        **changes, progress_bar=False, tensorboard=False
    )
    run_dir = out / f"{env}_{algo}{'_reference' if extra else ''}_s{seed}"
    c0 = time.process_time()
    result = train(config, run_dir, force=True)
    train_cpu = time.process_time() - c0
    summary = evaluate(run_dir, episodes=episodes, deterministic=spec["deterministic"], seed=10_000)
    m = summary["metrics"]
    progress = pd.read_csv(run_dir / "progress.csv")
    n_episodes = max(int(progress["episodes"].sum()), 1)
    violations = float((progress["ep_cost_mean"].fillna(0) * progress["episodes"]).sum())
    return {
        "env": env,
        "algo": algo if not extra else f"{algo} reference",
        "seed": seed,
        "train_episodes": n_episodes,
        "train_interventions_per_episode": result.interventions / n_episodes,
        "train_failures": result.shield_failures,
        "train_violations_per_episode": violations / n_episodes,
        "train_cpu_s": train_cpu,
        "eval_violation_rate": m["violation_rate"]["rate"],
        "eval_reward": m["episode_reward"]["mean"],
        "eval_completion": m["completion_rate"]["rate"],
        "eval_steps": m["steps"]["mean"],
        "eval_interventions_per_episode": m["interventions_per_episode"]["mean"],
        "eval_failures_per_episode": m["shield_failures_per_episode"]["mean"],
        "progress": str(run_dir / "progress.csv"),
    }


def add_steps_to_level(rows: list[dict[str, Any]]) -> None:
    """Per (env, seed) pair: the common level and each arm's steps to reach it."""
    for env, spec in ENVS.items():
        for seed in sorted({r["seed"] for r in rows if r["env"] == env}):
            pair = [
                r
                for r in rows
                if r["env"] == env and r["seed"] == seed and r["algo"] in ARMS.values()
            ]
            if len(pair) != len(ARMS):
                continue
            frames = [pd.read_csv(r["progress"]) for r in pair]
            curves = [rolling(f, spec["curve"]) for f in frames]
            if any(c.dropna().empty for c in curves):
                continue  # a run too short to finish an episode
            if not all(learned(f[spec["curve"]], spec["higher"]) for f in frames):
                for r in pair:  # a level on a flat curve would time its noise
                    r["level"], r["steps_to_level"] = float("nan"), float("nan")
                continue
            start = float(np.mean([c.dropna().iloc[0] for c in curves]))
            bests = [c.max() if spec["higher"] else c.min() for c in curves]
            worse = min(bests) if spec["higher"] else max(bests)
            level = start + 0.9 * (worse - start)
            for r, f, c in zip(pair, frames, curves):
                r["level"] = level
                r["steps_to_level"] = steps_to(f, c, level, spec["higher"])


def table(rows: list[dict[str, Any]]) -> str:
    """The markdown table: per env and arm, mean over seeds (per-seed values in brackets)."""
    cols = [
        ("eval_violation_rate", "violation rate (eval)", "{:.2f}"),
        ("eval_reward", "reward (eval)", "{:.3f}"),
        ("eval_completion", "completion (eval)", "{:.2f}"),
        ("eval_steps", "steps (eval)", "{:.1f}"),
        ("train_interventions_per_episode", "interventions / ep (train)", "{:.2f}"),
        ("eval_interventions_per_episode", "interventions / ep (eval)", "{:.2f}"),
        ("train_violations_per_episode", "violations / ep (train)", "{:.3f}"),
        ("steps_to_level", "steps to the common level", "{:,.0f}"),
        ("train_cpu_s", "train CPU s", "{:.0f}"),
    ]
    lines = [
        "| env | arm | " + " | ".join(c[1] for c in cols) + " |",
        "|---|---|" + "---:|" * len(cols),
    ]
    arms = {**ARMS, "reference: post-shield (ppo, the env's own policy)": "ppo reference"}
    for env in ENVS:
        for arm, algo in arms.items():
            sel = [r for r in rows if r["env"] == env and r["algo"] == algo]
            if not sel:
                continue
            cells = []
            for key, _, fmt in cols:
                values = [float(r.get(key, float("nan"))) for r in sel]
                if all(np.isnan(values)):
                    cells.append("—")
                    continue
                each = ", ".join("—" if np.isnan(v) else fmt.format(v) for v in values)
                cells.append(f"{fmt.format(float(np.nanmean(values)))} ({each})")
            lines.append(f"| {env} | {arm} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def mask_check(env: str, steps: int = 200) -> dict[str, Any]:
    """Shares of unsafe joint actions, of those the factored mask still admits, and of
    mask entries (sub-action values) it forbids."""
    from ltlsafe.config import TrainConfig
    from ltlsafe.rollout.venv import build_venv
    from ltlsafe.safety.action_mask import joint_actions

    spec = ENVS[env]
    config = TrainConfig.load(spec["config"]).replace(**spec["set"], algo="maskable_ppo")
    venv = build_venv(config, num_envs=min(config.n_envs, 8), seed=10_000)
    venv.reset()
    joints = joint_actions(venv.nvec)
    offsets = np.r_[0, np.cumsum(venv.nvec)[:-1]]
    rng = np.random.default_rng(0)
    unsafe_n = admitted_n = total = forbidden = entries = 0
    for _ in range(steps):
        mask = venv.action_masks()  # (N, sum(nvec))
        cand = np.broadcast_to(joints, (venv.num_envs, *joints.shape))
        unsafe = venv.layer.shield.violations(np.ascontiguousarray(cand)) > 0  # (N, K)
        admitted = mask[:, joints + offsets].all(axis=2)  # (N, K): every sub-action allowed
        unsafe_n += int(unsafe.sum())
        admitted_n += int((unsafe & admitted).sum())
        total += unsafe.size
        forbidden += int((~mask).sum())
        entries += mask.size
        actions = rng.integers(0, venv.nvec, size=(venv.num_envs, len(venv.nvec)))
        venv.step(actions[:, 0] if len(venv.nvec) == 1 else actions)
    venv.close()
    return {
        "env": env,
        "unsafe_share": unsafe_n / max(total, 1),
        "unsafe_admitted_by_mask": admitted_n / max(unsafe_n, 1),
        "mask_entries_false": forbidden / max(entries, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("/tmp/preshield"))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--env", action="append", default=[], help=", ".join(ENVS))
    parser.add_argument("--scale", type=float, default=1.0, help="of every timestep budget")
    parser.add_argument(
        "--arms",
        nargs="+",
        choices=["post", "pre", "reference"],
        default=["post", "pre"],
        help="reference: PPO with the post-shield and the environment's own policy (Serving)",
    )
    parser.add_argument(
        "--rows", type=Path, nargs="*", default=[], help="only tabulate these JSON-line outputs"
    )
    parser.add_argument("--mask-check", action="store_true", help="only the mask check")
    args = parser.parse_args()
    if args.mask_check:
        for env in args.env or list(ENVS):
            print(json.dumps(mask_check(env)), flush=True)
        return
    args.out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    for path in args.rows:
        rows += [json.loads(line) for line in path.read_text().splitlines() if line[:1] == "{"]
    for env in [] if args.rows else args.env or list(ENVS):
        for seed in args.seeds:
            jobs: list[tuple[str, dict[str, Any] | None]] = []
            jobs += [("ppo", None)] if "post" in args.arms else []
            jobs += [("maskable_ppo", None)] if "pre" in args.arms else []
            if "reference" in args.arms and "reference" in ENVS[env]:
                jobs.append(("ppo", ENVS[env]["reference"]))
            for algo, extra in jobs:
                row = run_arm(env, algo, seed, args.out, args.episodes, args.scale, extra)
                rows.append(row)
                print(json.dumps(row), flush=True)
    add_steps_to_level(rows)
    print(table(rows))


if __name__ == "__main__":
    main()
