"""Serving Robots' reference policies: the scripted heuristic, random, the arrival bound;
and the environment's reward ranking policies by the task."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from ltlsafe.envs.serving.core import ServingRobotsCore
from ltlsafe.envs.serving.heuristic import HeuristicPolicy, arrival_lower_bound
from ltlsafe.rollout.actors import RandomPolicy

SEEDS = list(range(1_000_000, 1_000_064))  # the first evaluation seeds of a seed-0 run


def play(
    policy: Callable[[np.ndarray, int], np.ndarray], seeds: list[int], gamma: float = 0.95
) -> dict[str, np.ndarray]:
    """One episode per seed; per episode: length, completed, collision steps, returns."""
    n = len(seeds)
    core = ServingRobotsCore(n)
    obs = core.reset(seed=seeds)
    alive = np.ones(n, dtype=bool)
    out = {k: np.zeros(n) for k in ("length", "collisions", "return", "discounted")}
    completed = np.zeros(n, dtype=bool)
    discount = 1.0
    for t in range(core.options.max_steps):
        obs, reward, terminated, truncated, labels, _ = core.step(policy(obs, t))
        out["length"] += alive
        out["collisions"] += alive & labels["collision"]
        out["return"] += alive * reward
        out["discounted"] += alive * discount * reward
        discount *= gamma
        completed |= alive & terminated
        alive &= ~(terminated | truncated)
        if not alive.any():
            break
    out["completed"] = completed.astype(np.float64)
    return out


def heuristic(obs: np.ndarray, t: int) -> np.ndarray:
    return HEURISTIC(obs)


HEURISTIC = HeuristicPolicy()


def dawdling() -> Callable[[np.ndarray, int], np.ndarray]:
    """The heuristic, but every third step each robot steps back: slower, still safe."""
    last: dict[str, np.ndarray] = {}

    def policy(obs: np.ndarray, t: int) -> np.ndarray:
        actions = HEURISTIC(obs)
        if t % 3 == 2:
            actions = (last["a"] + 4) % 8  # the opposite direction of the last move
        last["a"] = actions
        return actions

    return policy


def test_heuristic_finishes_every_episode_without_collisions() -> None:
    run = play(heuristic, SEEDS)
    assert run["completed"].mean() == 1.0
    assert run["collisions"].sum() == 0
    assert 20 < run["length"].mean() < 30  # ≈ 25 steps (docs/envs.md)


def test_random_policy_rarely_finishes() -> None:
    policy = RandomPolicy([8, 8, 8], seed=0)
    run = play(lambda obs, t: policy(obs), SEEDS)
    assert run["completed"].mean() < 0.2 and run["collisions"].mean() > 1.0


def test_arrival_bound_is_below_every_completed_episode_and_attained() -> None:
    bound = arrival_lower_bound(SEEDS)
    assert bound.shape == (len(SEEDS),) and 10 < bound.mean() < 25
    run = play(heuristic, SEEDS)
    done = run["completed"] > 0
    assert (run["length"][done] >= bound[done]).all()
    # tight: on some episodes the heuristic finishes within a few steps of the bound
    assert (run["length"][done] - bound[done]).min() <= 3
    # a faster request process (more requests per step) lowers the bound
    assert arrival_lower_bound(SEEDS, request_prob=0.2).mean() < bound.mean()


def test_faster_collision_free_policy_earns_the_higher_environment_return() -> None:
    fast, slow = play(heuristic, SEEDS), play(dawdling(), SEEDS)
    assert fast["collisions"].sum() == 0 and slow["collisions"].sum() == 0
    assert slow["length"].mean() > 1.5 * fast["length"].mean()
    # the environment's reward is the task's: faster serving pays (less energy per episode,
    # the bonuses earlier under any discount)
    assert fast["return"].mean() > slow["return"].mean()
    assert fast["discounted"].mean() > slow["discounted"].mean()
    assert (fast["discounted"] >= slow["discounted"] - 1e-9).mean() > 0.9


@pytest.mark.parametrize("potential", ["nearest", "matching"])
def test_potential_is_a_function_of_the_state(potential: str) -> None:
    a, b = ServingRobotsCore(1, potential=potential), ServingRobotsCore(1, potential=potential)
    a.reset(seed=3)
    b.reset(seed=4)
    state = {"positions": [[2.0, 3.0], [7.0, 1.5], [4.0, 8.0]], "active": [0, 5, 9]}
    a.set_state(0, **state)
    b.set_state(0, **state)
    assert a.potential()[0] == b.potential()[0] < 0
