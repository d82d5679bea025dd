"""Steps per second of each learner (``algo``) on a toy env and on HalfCheetah.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_learners.py [--steps 4000]

Each run trains ``--steps`` timesteps with 4 copies, mode ``none``, and prints the training
loop's steps/s (RunResult.steps_per_second: no import or set-up time).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=4000)
    args = parser.parse_args()
    common = {"n_envs": 4, "progress_bar": False, "tensorboard": False, "seed": 0}
    print(f"| environment | algo | steps/s ({args.steps} steps, 4 copies) |")
    print("|---|---|---|")
    for env, names in (("FrozenLake-v1", TOY), ("HalfCheetah-v5", BOX)):
        base = LAKE if env.startswith("Frozen") else CHEETAH
        for algo in names:
            settings = {**common, **base, **SETTINGS[algo], "algo": algo}
            config = TrainConfig.from_dict({**settings, "total_timesteps": args.steps})
            with tempfile.TemporaryDirectory() as tmp:
                result = train(config, Path(tmp) / "run")
            print(f"| {env} | {algo} | {result.steps_per_second:,.0f} |", flush=True)


if __name__ == "__main__":
    main()
