"""Steps per second of each learner (``algo``) on a toy env and on HalfCheetah; and what the
off-policy Lagrangian's cost critic costs.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_learners.py [--steps 4000]
    OMP_NUM_THREADS=1 python benchmarks/bench_learners.py --lagrangian [--steps 4000] [--repeat 3]

Each run trains ``--steps`` timesteps with 4 copies, mode ``none``, and prints the training
loop's steps/s (RunResult.steps_per_second: no import or set-up time). ``--lagrangian``
trains SAC and TD3 on Pendulum-v1 in modes ``none`` and ``lagrangian`` (SAC-Lag, TD3-Lag:
a second critic and its target), alternating the order each repeat, and prints the median
steps/s of each and their ratio, all measured in this one run.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path
from statistics import median

from ltlsafe.config import TrainConfig
from ltlsafe.train import train

LAKE = {
    "env": "gym:FrozenLake-v1",
    "env_kwargs": {"is_slippery": False},
    "labelling": "ltlsafe.envs.examples.toy_text:frozen_lake",
    "spec": "G !hole",
}
CHEETAH = {
    "env": "gym:HalfCheetah-v5",
    "labelling": "ltlsafe.envs.examples.continuous:half_cheetah",
    "spec": "G !fast",
}
#: What each learner needs beyond the PPO defaults it lacks.
SETTINGS = {
    "ppo": {"n_steps": 256, "batch_size": 256},
    "a2c": {"n_steps": 8},
    "trpo": {"n_steps": 256, "batch_size": 256},
    "maskable_ppo": {"n_steps": 256, "batch_size": 256},
    "dqn": {"batch_size": 64, "algo_kwargs": {"learning_starts": 500}},
    "qrdqn": {"batch_size": 64, "algo_kwargs": {"learning_starts": 500}},
    "sac": {"batch_size": 256, "algo_kwargs": {"learning_starts": 500}},
    "td3": {"batch_size": 256, "algo_kwargs": {"learning_starts": 500}},
    "tqc": {"batch_size": 256, "algo_kwargs": {"learning_starts": 500}},
}
TOY = ("ppo", "a2c", "trpo", "maskable_ppo", "dqn", "qrdqn")
BOX = ("ppo", "a2c", "trpo", "sac", "td3", "tqc")
PENDULUM = {
    "env": "gym:Pendulum-v1",
    "labelling": "ltlsafe.envs.examples.continuous:pendulum",
    "spec": "G !fast",
}
COMMON = {"n_envs": 4, "progress_bar": False, "tensorboard": False, "seed": 0}


def steps_per_second(settings: dict[str, object], steps: int) -> float:
    """The training loop's steps/s of one run of ``settings`` (in a temporary folder)."""
    config = TrainConfig.from_dict({**settings, "total_timesteps": steps})
    with tempfile.TemporaryDirectory() as tmp:
        return train(config, Path(tmp) / "run").steps_per_second


def lagrangian_cost(steps: int, repeat: int) -> None:
    """SAC vs SAC-Lag and TD3 vs TD3-Lag on Pendulum-v1, side by side."""
    print(
        f"| algo | mode none (steps/s) | mode lagrangian (steps/s) | ratio | ({steps} steps, "
        f"4 copies, median of {repeat}) |"
    )
    print("|---|---|---|---|---|")
    for algo in ("sac", "td3"):
        rates: dict[str, list[float]] = {"none": [], "lagrangian": []}
        for i in range(repeat):
            # Alternate the order so that a drifting machine load falls on both alike.
            for mode in ("none", "lagrangian") if i % 2 == 0 else ("lagrangian", "none"):
                settings = {**COMMON, **PENDULUM, **SETTINGS[algo], "algo": algo, "mode": mode}
                rates[mode].append(steps_per_second(settings, steps))
        plain, lag = median(rates["none"]), median(rates["lagrangian"])
        print(f"| {algo} | {plain:,.0f} | {lag:,.0f} | {lag / plain:.2f} | |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--lagrangian", action="store_true", help="SAC/TD3 vs their -Lag")
    parser.add_argument("--repeat", type=int, default=3, help="runs per cell (--lagrangian)")
    args = parser.parse_args()
    if args.lagrangian:
        lagrangian_cost(args.steps, args.repeat)
        return
    common = COMMON
    print(f"| environment | algo | steps/s ({args.steps} steps, 4 copies) |")
    print("|---|---|---|")
    for env, names in (("FrozenLake-v1", TOY), ("HalfCheetah-v5", BOX)):
        base = LAKE if env.startswith("Frozen") else CHEETAH
        for algo in names:
            settings = {**common, **base, **SETTINGS[algo], "algo": algo}
            rate = steps_per_second(settings, args.steps)
            print(f"| {env} | {algo} | {rate:,.0f} |", flush=True)


if __name__ == "__main__":
    main()
