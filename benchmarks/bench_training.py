"""Training benchmark: throughput vs SB3 defaults, constraint overhead, and learning.

Run (CPU heavy, ~15 min on 2 cores; run when the machine is otherwise idle)::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_training.py            # everything
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_training.py --part throughput
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_training.py --quick    # smoke test

Parts:

1. ``throughput`` — end-to-end PPO training on Serving Robots, same timesteps, same process:
   ltlsafe's defaults (``ltlsafe.train.train``: 32 batched copies, rollout 32, minibatch
   512, 5 epochs, γ 0.95, constraint layer in mode ``none``) against SB3's PPO with its own defaults
   (n_steps 2048, batch 64, 10 epochs) on ``DummyVecEnv`` of 8 single
   ``ltlsafe/ServingRobots-v0`` envs. Target ≥ 5×.
2. ``overhead`` — the same training in modes ``penalty``, ``lagrangian`` and ``shield`` against
   ``none`` (end to end, repeats interleaved, median), plus the env-side cost of the
   constraint layer alone (random actions through ``ConstrainedVecEnv``). Targets:
   penalty ≤ 5 % slower, shield ≤ 25 % slower.
3. ``learning`` — Serving Robots at the paper's best config (80k steps, lr 6e-4), 3 seeds ×
   {none, penalty, lagrangian, shield} and a random policy; 100 evaluation episodes per run,
   deterministic and stochastic; Nuclear Plant at 100k steps. Served requests, completion,
   collisions per episode and reward with 95 % t-intervals across seeds.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402


def _torch_one_thread() -> None:
    import torch

    torch.set_num_threads(1)


def _ltlsafe_train(overrides: dict[str, Any], root: Path, name: str) -> float:
    from ltlsafe.train import TrainConfig, train

    config = TrainConfig.from_dict({"progress_bar": False, "tensorboard": False, **overrides})
    start = time.perf_counter()
    result = train(config, root / name)
    return result.timesteps / (time.perf_counter() - start)


def _sb3_defaults(timesteps: int, seed: int = 0) -> float:
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    import ltlsafe.envs  # noqa: F401  (registers the ids)

    venv = DummyVecEnv([lambda: Monitor(gym.make("ltlsafe/ServingRobots-v0")) for _ in range(8)])
    model = PPO("MlpPolicy", venv, seed=seed, device="cpu", verbose=0)
    start = time.perf_counter()
    model.learn(total_timesteps=timesteps)
    return model.num_timesteps / (time.perf_counter() - start)


def _sb3_defaults_run(run: Path, env: str, seed: int, timesteps: int, lr: float) -> None:
    """Train SB3 PPO with its defaults (DummyVecEnv of 8 single envs) into an ltlsafe run dir.

    The single env has the batched core's spaces, so ``ltlsafe.train.evaluate`` evaluates the
    model exactly like an ltlsafe run (mode ``none``): a per-timestep learning comparison.
    """
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    import ltlsafe.envs  # noqa: F401
    from ltlsafe.train import TrainConfig
    from ltlsafe.train.evaluate import write_baseline_config

    env_id = {"serving": "ltlsafe/ServingRobots-v0", "nuclear": "ltlsafe/NuclearPlant-v0"}[env]
    venv = DummyVecEnv([lambda: Monitor(gym.make(env_id)) for _ in range(8)])
    model = PPO("MlpPolicy", venv, learning_rate=lr, seed=seed, device="cpu", verbose=0)
    model.learn(total_timesteps=timesteps)
    write_baseline_config(TrainConfig.from_dict({"env": env, "seed": seed}), run)
    model.save(run / "model.zip")


#: A throughput-first PPO preset (REFERENCE.md: 64 batched envs, minibatch 1024, 4 epochs).
FAST_PRESET = {"n_envs": 64, "n_steps": 64, "batch_size": 1024, "n_epochs": 4}


def part_throughput(root: Path, timesteps: int, repeats: int) -> dict[str, Any]:
    ours, fast, theirs = [], [], []
    _ltlsafe_train({"total_timesteps": 4096}, root, "warmup")  # first torch/SB3 calls are slow
    for r in range(repeats):
        ours.append(_ltlsafe_train({"total_timesteps": timesteps, "seed": r}, root, f"tp{r}"))
        fast.append(
            _ltlsafe_train(
                {"total_timesteps": timesteps, "seed": r, **FAST_PRESET}, root, f"tpf{r}"
            )
        )
        theirs.append(_sb3_defaults(timesteps, seed=r))
        print(
            f"  repeat {r}: ltlsafe defaults {ours[-1]:.0f} steps/s, fast preset {fast[-1]:.0f}, "
            f"SB3 defaults {theirs[-1]:.0f} steps/s",
            flush=True,
        )
    a, f, b = statistics.median(ours), statistics.median(fast), statistics.median(theirs)
    print(
        f"throughput: ltlsafe defaults {a:.0f} steps/s, fast preset {FAST_PRESET} {f:.0f} steps/s, "
        f"SB3 defaults on DummyVecEnv(8) {b:.0f} steps/s -> {a / b:.1f}x / {f / b:.1f}x (target >= 5x)"
    )
    return {
        "ltlsafe": ours,
        "fast_preset": fast,
        "sb3_defaults": theirs,
        "ratio": a / b,
        "fast_ratio": f / b,
    }


def _env_side(mode: str, steps: int = 400, n: int = 32) -> float:
    from ltlsafe.train import TrainConfig
    from ltlsafe.train.run import build_venv

    venv = build_venv(TrainConfig.from_dict({"mode": mode, "n_envs": n}))
    rng = np.random.default_rng(0)
    venv.reset()
    actions = rng.integers(0, 8, size=(steps, n, 3))
    start = time.perf_counter()
    for a in actions:
        venv.step(a)
    return steps * n / (time.perf_counter() - start)


def part_overhead(root: Path, timesteps: int, repeats: int) -> dict[str, Any]:
    modes = ("none", "penalty", "lagrangian", "shield")
    rates: dict[str, list[float]] = {m: [] for m in modes}
    for r in range(repeats):
        for mode in modes:  # interleaved so machine noise hits every mode alike
            rates[mode].append(
                _ltlsafe_train(
                    {"total_timesteps": timesteps, "mode": mode, "seed": r}, root, f"oh-{mode}-{r}"
                )
            )
        print("  repeat", r, {m: round(v[-1]) for m, v in rates.items()}, flush=True)
    med = {m: statistics.median(v) for m, v in rates.items()}
    env_side = {m: statistics.median([_env_side(m) for _ in range(3)]) for m in modes}
    out: dict[str, Any] = {"train_steps_per_s": rates, "env_steps_per_s": env_side}
    for mode in modes[1:]:
        slow = med["none"] / med[mode] - 1
        env_slow = env_side["none"] / env_side[mode] - 1
        out[f"{mode}_slower"] = slow
        print(
            f"overhead {mode}: {100 * slow:+.1f} % end to end ({med[mode]:.0f} vs {med['none']:.0f} steps/s); "
            f"env side alone {100 * env_slow:+.1f} % ({env_side[mode]:.0f} vs {env_side['none']:.0f} env-steps/s)"
        )
    return out


def _t_ci(values: list[float]) -> str:
    from ltlsafe.stats import mean_ci

    est = mean_ci(values)
    if len(values) < 2:
        return f"{est.value:.2f}"
    return f"{est.value:.2f} [{est.low:.2f}, {est.high:.2f}]"


def _metric(summary: dict[str, Any], name: str) -> float:
    entry = summary["metrics"].get(name)
    if entry is None:
        return float("nan")
    return float(entry["rate"] if "rate" in entry else entry["mean"])


def part_learning(
    root: Path, seeds: list[int], serving_steps: int, nuclear_steps: int, episodes: int
) -> dict[str, Any]:
    from ltlsafe.train import TrainConfig, evaluate, train
    from ltlsafe.train.evaluate import write_baseline_config

    results: dict[str, Any] = {}
    columns = (
        ("served_per_episode", "served"),
        ("completion_rate", "completion"),
        ("collisions_per_episode", "collisions/ep"),
        ("episode_reward", "reward"),
    )
    for env, steps, lr, modes in (
        ("serving", serving_steps, 6e-4, ("none", "penalty", "lagrangian", "shield")),
        ("nuclear", nuclear_steps, 1e-3, ("none", "penalty", "lagrangian", "shield")),
    ):
        cols = (
            columns
            if env == "serving"
            else (
                ("steps", "steps"),
                ("completion_rate", "completion"),
                ("violations_per_episode", "violations/ep"),
                ("radiation", "radiation"),
                ("episode_reward", "reward"),
            )
        )
        rows: dict[str, dict[str, list[float]]] = {}
        sb3_rows = (
            ("none, SB3 defaults (det)", "none, SB3 defaults (stoch)") if env == "serving" else ()
        )
        for key in sb3_rows:
            rows[key] = {c: [] for c, _ in cols}
        for mode in (*modes, "random"):
            for det in (True, False):
                if mode == "random" and not det:
                    continue
                rows[f"{mode} ({'det' if det else 'stoch'})" if mode != "random" else "random"] = {
                    c: [] for c, _ in cols
                }
        for seed in seeds:
            for mode in modes:
                config = TrainConfig.from_dict(
                    {
                        "env": env,
                        "mode": mode,
                        "total_timesteps": steps,
                        "learning_rate": lr,
                        "seed": seed,
                        "progress_bar": False,
                        "tensorboard": False,
                    }
                )
                run = root / f"{env}-{mode}-s{seed}"
                start = time.perf_counter()
                train(config, run)
                took = time.perf_counter() - start
                for det in (True, False):
                    s = evaluate(run, episodes=episodes, deterministic=det)
                    key = f"{mode} ({'det' if det else 'stoch'})"
                    for c, _ in cols:
                        rows[key][c].append(_metric(s, c))
                print(f"  {env} {mode} seed {seed}: trained in {took:.0f} s", flush=True)
            if sb3_rows:
                run = root / f"{env}-sb3defaults-s{seed}"
                start = time.perf_counter()
                _sb3_defaults_run(run, env, seed, steps, lr)
                took = time.perf_counter() - start
                for det, key in zip((True, False), sb3_rows):
                    s = evaluate(run, episodes=episodes, deterministic=det)
                    for c, _ in cols:
                        rows[key][c].append(_metric(s, c))
                print(f"  {env} SB3 defaults seed {seed}: trained in {took:.0f} s", flush=True)
            base = root / f"{env}-random-s{seed}"
            write_baseline_config(TrainConfig.from_dict({"env": env, "seed": seed}), base)
            s = evaluate(base, episodes=episodes, random_policy=True)
            for c, _ in cols:
                rows["random"][c].append(_metric(s, c))
        print(
            f"\n{env}: {steps} steps, lr {lr}, seeds {seeds}, {episodes} eval episodes per run; mean over seeds [95 % t-CI across seeds]"
        )
        print("| policy | " + " | ".join(label for _, label in cols) + " |")
        print("|---" * (len(cols) + 1) + "|")
        for key, vals in rows.items():
            print(f"| {key} | " + " | ".join(_t_ci(vals[c]) for c, _ in cols) + " |")
        results[env] = rows
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--part", choices=("all", "throughput", "overhead", "learning"), default="all"
    )
    parser.add_argument(
        "--quick", action="store_true", help="tiny budgets (a smoke test, no claims)"
    )
    parser.add_argument("--json", metavar="FILE", help="also write the raw figures as JSON")
    args = parser.parse_args(argv)
    _torch_one_thread()
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="bench_training_") as tmp:
        root = Path(tmp)
        if args.part in ("all", "throughput"):
            out["throughput"] = part_throughput(
                root, 16_384 if args.quick else 49_152, 1 if args.quick else 2
            )
        if args.part in ("all", "overhead"):
            out["overhead"] = part_overhead(
                root, 8_192 if args.quick else 49_152, 1 if args.quick else 3
            )
        if args.part in ("all", "learning"):
            if args.quick:
                out["learning"] = part_learning(root, [0], 4_096, 4_096, 10)
            else:
                out["learning"] = part_learning(root, [0, 1, 2], 80_000, 100_000, 100)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
