"""Throughput of the generic Gymnasium path: env-steps/s through the constraint layer vs bare SB3.

Steps ``N`` copies of ``MiniGrid-LavaGapS7-v0`` (``ImgObsWrapper``, flattened) with uniformly
random actions, no learner, and reports environment steps per second (N × vector steps / s):

* ``bare DummyVecEnv`` — SB3's ``DummyVecEnv`` over ``gymnasium.make`` + ``ImgObsWrapper`` +
  ``FlattenObservation``: the floor any SB3 user pays;
* ``ConstrainedVecEnv none`` / ``penalty`` — the generic core (labelling hook in every step,
  autoreset undone for the monitor) behind the constraint layer, as ``ltlsafe train`` runs it;
* ``ConstrainedVecEnv shield (deepcopy)`` — the shield predicting every proposal by stepping a
  ``copy.deepcopy`` of the copy (and the alternatives of an unsafe one);
* ``deepcopy of one copy`` — the cost of one simulated candidate, on its own.

    .venv/bin/python benchmarks/bench_generic.py [--envs 8] [--steps 3000]

Needs the ``envs`` extra (MiniGrid). CPU time is reported beside wall time (the machine is
shared).
"""

from __future__ import annotations

import argparse
import copy
import time
from typing import Any

import numpy as np

HOOKS = "ltlsafe.envs.examples.minigrid"
CONFIG = {
    "env": "gym:MiniGrid-LavaGapS7-v0",
    "wrappers": ["minigrid.wrappers:ImgObsWrapper"],
    "labelling": f"{HOOKS}:labels",
    "spec": "G !lava & F goal",
    "shield_simulate": True,
    "policy": "MlpPolicy",
    "progress_bar": False,
    "tensorboard": False,
}


def _bare(n: int) -> Any:
    import gymnasium as gym
    import minigrid  # noqa: F401
    from gymnasium.wrappers import FlattenObservation
    from minigrid.wrappers import ImgObsWrapper
    from stable_baselines3.common.vec_env import DummyVecEnv

    def make() -> Any:
        return FlattenObservation(ImgObsWrapper(gym.make("MiniGrid-LavaGapS7-v0")))

    venv = DummyVecEnv([make for _ in range(n)])
    venv.seed(0)
    return venv


def _constrained(n: int, mode: str) -> Any:
    from ltlsafe.config import TrainConfig
    from ltlsafe.rollout.venv import build_venv

    config = TrainConfig.from_dict({**CONFIG, "mode": mode, "n_envs": n, "batch_size": 2 * n})
    return build_venv(config, seed=0)


def _time(venv: Any, n: int, steps: int) -> tuple[float, float]:
    rng = np.random.default_rng(0)
    venv.reset()
    actions = rng.integers(0, 3, size=(steps, n))  # left, right, forward: lava gets visited
    wall, cpu = time.perf_counter(), time.process_time()
    for a in actions:
        venv.step(a)
    return n * steps / (time.perf_counter() - wall), n * steps / (time.process_time() - cpu)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=8)
    parser.add_argument("--steps", type=int, default=3000, help="vector steps per variant")
    args = parser.parse_args()
    n, steps = args.envs, args.steps
    rows = [("bare DummyVecEnv", _bare(n), steps)]
    rows += [(f"ConstrainedVecEnv {m}", _constrained(n, m), steps) for m in ("none", "penalty")]
    rows.append(("ConstrainedVecEnv shield (deepcopy)", _constrained(n, "shield"), steps // 5))
    base = None
    print(f"N = {n} copies, random actions; env-steps/s (wall, CPU)")
    for name, venv, k in rows:
        wall, cpu = _time(venv, n, k)
        base = base or cpu
        print(f"  {name:38s} {wall:9.0f} {cpu:9.0f}   {cpu / base:5.2f}x of bare (CPU)")
        venv.close()
    env = _bare(1).envs[0].unwrapped
    env.reset(seed=0)
    t = time.perf_counter()
    for _ in range(2000):
        copy.deepcopy(env)
    print(f"  deepcopy of one copy: {(time.perf_counter() - t) / 2000 * 1e6:.0f} us")


if __name__ == "__main__":
    main()
