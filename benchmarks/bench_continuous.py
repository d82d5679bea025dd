"""The constraint layer's cost in continuous-control training: ltlsafe vs bare SB3, HalfCheetah.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_continuous.py [--ppo-steps 8192] [--sac-steps 1500] [--repeats 3]

For each learner (PPO, SAC), the same hyperparameters and the same policy are trained
``--repeats`` times, interleaved, in three ways:

* ``bare SB3`` — the learner from :func:`ltlsafe.train.algorithms.make_model` (so the
  hyperparameters are identical) on SB3's ``DummyVecEnv`` over ``gymnasium.make
  ("HalfCheetah-v5")``: no labels, no monitor, no run folder;
* ``ltlsafe none`` — :func:`ltlsafe.train.train` in mode ``none`` (labelling hook, LTL
  monitor of ``G !fast``, trajectory bookkeeping, progress rows, model saved);
* ``ltlsafe penalty`` and ``ltlsafe lagrangian`` — the same with the constraint shaping the
  reward (the Lagrangian's λ update and, for PPO, the rollout re-shaping; for SAC the cost
  critic, where the learner has one).

After one untimed warm-up of each, every run is timed in CPU seconds of this process (``time.process_time``: robust to other
load on a shared machine; torch uses one thread), build and save included on both sides.
The table gives steps per CPU second and the median ratio to bare SB3 over the repeats.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch
from stable_baselines3.common.vec_env import DummyVecEnv

from ltlsafe.config import TrainConfig
from ltlsafe.errors import ConfigError
from ltlsafe.train import train
from ltlsafe.train.algorithms import make_model

CHEETAH = {
    "env": "gym:HalfCheetah-v5",
    "labelling": "ltlsafe.envs.examples.continuous:half_cheetah",
    "spec": "G !fast",
    "cost_limit": 25,
    "penalty_coef": 10.0,
    "progress_bar": False,
    "tensorboard": False,
    "seed": 0,
    "learning_rate": 3e-4,
    "gamma": 0.99,
}
#: The case study's settings (configs/halfcheetah_velocity.yaml), budgets from the command line.
LEARNERS: dict[str, dict[str, Any]] = {
    "ppo": {"algo": "ppo", "n_envs": 4, "n_steps": 512, "batch_size": 64, "n_epochs": 10},
    "sac": {"algo": "sac", "n_envs": 1, "batch_size": 256, "net_arch": [256, 256]},
}


def _bare(config: TrainConfig) -> float:
    """CPU seconds of bare SB3: the same learner on ``gymnasium.make`` copies."""
    start = time.process_time()
    venv = DummyVecEnv([lambda: gym.make("HalfCheetah-v5") for _ in range(config.n_envs)])
    model = make_model(config, venv)
    model.learn(total_timesteps=config.total_timesteps)
    with tempfile.TemporaryDirectory() as tmp:
        model.save(Path(tmp) / "model.zip")
    venv.close()
    return time.process_time() - start


def _ltlsafe(config: TrainConfig) -> float:
    """CPU seconds of :func:`ltlsafe.train.train` with the same config."""
    start = time.process_time()
    with tempfile.TemporaryDirectory() as tmp:
        train(config, Path(tmp) / "run")
    return time.process_time() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--ppo-steps", type=int, default=8192)
    parser.add_argument("--sac-steps", type=int, default=1500)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    budgets = {"ppo": args.ppo_steps, "sac": args.sac_steps}
    print("| learner | run | steps / CPU s | ratio to bare SB3 (median) |")
    print("|---|---|---|---|")
    for name, settings in LEARNERS.items():
        extra = {"algo_kwargs": {"learning_starts": budgets[name] // 3}} if name == "sac" else {}
        base = {**CHEETAH, **settings, **extra, "total_timesteps": budgets[name]}
        arms: dict[str, TrainConfig | None] = {}
        for mode in ("none", "penalty", "lagrangian"):
            try:
                config = TrainConfig.from_dict({**base, "mode": mode})
                config.check_environment()
                arms[mode] = config
            except ConfigError as exc:  # a learner without the Lagrangian here
                print(f"| {name} | ltlsafe {mode} | – | not run: {str(exc)[:60]} |")
                arms[mode] = None
        # Warm-up, not timed: the first build pays one-off costs (imports, MuJoCo's model
        # compilation, torch's first kernels) that would otherwise land on one side.
        warm = TrainConfig.from_dict({**base, "mode": "none", "total_timesteps": 512})
        _bare(warm), _ltlsafe(warm)
        times: dict[str, list[float]] = {"bare SB3": []}
        for _ in range(args.repeats):  # interleaved: drift in the machine's load hits all
            times["bare SB3"].append(_bare(TrainConfig.from_dict({**base, "mode": "none"})))
            for mode, config in arms.items():
                if config is not None:
                    times.setdefault(f"ltlsafe {mode}", []).append(_ltlsafe(config))
        bare = times["bare SB3"]
        for label, values in times.items():
            rate = budgets[name] / statistics.median(values)
            ratio = statistics.median(b / v for b, v in zip(bare, values))
            print(f"| {name} | {label} | {rate:,.0f} | {ratio:.3f} |")


if __name__ == "__main__":
    main()
