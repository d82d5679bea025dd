"""Simulated copies for the shield: ``copy.deepcopy`` against ``simulation_copy``.

Run::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_simulation_copy.py --copies 2000 --repeat 5

``shield_simulate``, the lookahead shield and a MaskablePPO mask on a Gymnasium environment
step deep copies of each copy's wrapper chain, one per candidate action. For Gymnasium's
toy-text environments :func:`ltlsafe.envs.generic.simulate.simulation_copy` shares the parts
no step changes (the ``P`` table, the map, each layer's spaces and spec). For each chain
(``gymnasium.make`` with its default wrappers, after a seeded reset) the two ways of copying
are timed interleaved, best of ``--repeat`` rounds of ``--copies`` copies; the ratio is the
speed-up. A copy is then stepped once and checked against a whole deep copy stepped alike.
"""

from __future__ import annotations

import argparse
import copy
import os
import time
from collections.abc import Callable
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym
import numpy as np

from ltlsafe.envs.generic.simulate import set_generator, simulation_copy

CASES: dict[str, tuple[str, dict[str, Any]]] = {
    "FrozenLake 4x4": ("FrozenLake-v1", {}),
    "FrozenLake 8x8": ("FrozenLake8x8-v1", {}),
    "CliffWalking": ("CliffWalking-v1", {}),
    "Taxi": ("Taxi-v4", {}),
    "CartPole (not toy-text: copied whole)": ("CartPole-v1", {}),
}


def _per_copy(copier: Callable[[Any], Any], env: Any, copies: int) -> float:
    t0 = time.perf_counter()
    for _ in range(copies):
        copier(env)
    return (time.perf_counter() - t0) / copies


def _same_step(env: Any) -> bool:
    """A shared-part copy and a whole copy, given the same generator, step alike."""
    outcomes = []
    for copier in (copy.deepcopy, simulation_copy):
        sim = copier(env)
        set_generator(sim, np.random.default_rng(7))
        obs, reward, terminated, truncated, _ = sim.step(sim.action_space.sample(None))
        outcomes.append((np.asarray(obs).tolist(), float(reward), terminated, truncated))
    return outcomes[0] == outcomes[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--copies", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    print("| chain | deepcopy ms | simulation_copy ms | speed-up | same step |")
    print("|---|---:|---:|---:|---|")
    for name, (env_id, kwargs) in CASES.items():
        env = gym.make(env_id, **kwargs)
        env.reset(seed=0)
        env.action_space.seed(0)
        whole, shared = [], []
        for _ in range(args.repeat):  # interleaved: the machine's noise hits both alike
            whole.append(_per_copy(copy.deepcopy, env, args.copies))
            shared.append(_per_copy(simulation_copy, env, args.copies))
        best_whole, best_shared = min(whole), min(shared)
        print(
            f"| {name} | {best_whole * 1e3:.3f} | {best_shared * 1e3:.3f} | "
            f"{best_whole / best_shared:.2f}× | {'yes' if _same_step(env) else 'NO'} |"
        )
        env.close()


if __name__ == "__main__":
    main()
