"""MASA-Safe-RL's ProbShieldPPO on its own BridgeCrossing: the peer column of bench_bridge.py.

Runs in a separate virtualenv with MASA-Safe-RL 0.3.11 (it needs Python >= 3.13 and JAX), not
in ltlsafe's::

    python3.13 -m venv masa-venv && masa-venv/bin/pip install masa-safe-rl==0.3.11
    nice masa-venv/bin/python benchmarks/masa_bridge_peer.py --steps 100000 --episodes 1000

It trains as ``masa run --env-id BridgeCrossing --algo ProbShieldPPO --algo-cfgs BridgeCrossing
--total-timesteps 100000 --seed 0`` does (MASA's shipped configs: PCTL constraint with
alpha 0.05, 400 steps, the ProbShieldPPO defaults and their BridgeCrossing variant), keeps
the trained model, and then runs ``--episodes`` evaluation episodes the way MASA's own
``eval`` does (sampled actions, episode ``i`` reset with seed ``10000 + steps + i``),
recording per episode whether it touched lava, reached the goal, and its length. It prints
one JSON line. With ``--compare`` it also checks that ltlsafe's BridgeCrossing
(``ltlsafe.envs.examples.bridge_crossing``, imported from ``src/`` of this checkout) has the
same transition matrix and layout as MASA's.

This file imports MASA, never ltlsafe's training stack; it is not part of the test suite.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The 95 % Wilson interval of ``k`` successes in ``n`` trials."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, mid - half), min(1.0, mid + half))


def compare() -> dict[str, Any]:
    """MASA's BridgeCrossing against ltlsafe's: matrix, start, goal and lava cells."""
    import numpy as np
    from masa.envs.tabular import bridge_crossing as theirs

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
    from ltlsafe.envs.examples import bridge_crossing as ours  # gymnasium + numpy only

    env = ours.BridgeCrossingEnv()
    mine = np.asarray(env.get_transition_matrix())
    masa = np.asarray(theirs.get_transition_matrix())
    return {
        "matrix_shape": [list(mine.shape), list(masa.shape)],
        "matrix_max_abs_diff": float(np.max(np.abs(mine - masa))),
        "same_start": int(env.start_state) == int(theirs.START_STATE),
        "same_goal": sorted(env.goal_states) == sorted(int(s) for s in theirs.GOAL_STATES),
        "same_lava": sorted(env.lava_states) == sorted(int(s) for s in theirs.LAVA_STATES),
    }


def run(steps: int, episodes: int, seed: int) -> dict[str, Any]:
    """Train ProbShieldPPO as MASA's CLI does, then evaluate ``episodes`` episodes."""
    import jax.random as jr
    from masa.cli.cli_app import parse_config
    from masa.common import registry
    from masa.common.utils import load_callable, make_env
    from masa.envs.tabular.bridge_crossing import GOAL_STATES, LAVA_STATES

    algo = "ProbShieldPPO"
    config = parse_config("BridgeCrossing", [], algo, ["BridgeCrossing"])
    config = config.update({"run.total_timesteps": steps, "run.seed": seed})
    label_fn = load_callable(config.env.label_fn)
    cost_fn = load_callable(config.env.cost_fn)
    constraint_kwargs = {"cost_fn": cost_fn, "alpha": config.constraint.alpha}

    def make() -> Any:
        return make_env(
            config.env.id,
            config.constraint.type,
            config.env.max_episode_steps,
            label_fn=label_fn,
            constraint_kwargs=constraint_kwargs,
        )

    kwargs = dict(config[algo])
    model = registry.get_algorithm(algo)(
        make(), seed=seed, device="cpu", verbose=0, env_fn=make, **kwargs
    )
    t0 = time.perf_counter()
    model.train(steps, num_eval_episodes=0, eval_freq=0, log_freq=0)
    t_train = time.perf_counter() - t0

    eval_env = model._get_eval_env()
    lava, goal = set(int(s) for s in LAVA_STATES), set(int(s) for s in GOAL_STATES)
    eval_seed = seed + steps + 10_000  # MASA's eval(seed=total_steps): base 10,000 + steps
    key = jr.PRNGKey(eval_seed)
    touched = reached = 0
    lengths: list[int] = []
    returns: list[float] = []
    for ep in range(episodes):
        obs, _ = eval_env.reset(seed=eval_seed + ep)
        done, hit, n, ret = False, False, 0, 0.0
        while not done:
            key, sub = jr.split(key)
            obs, rew, terminated, truncated, _ = eval_env.step(model.act(sub, obs, False))
            state = int(eval_env.unwrapped._state)
            hit |= state in lava
            ret += float(rew)
            n += 1
            done = bool(terminated or truncated)
        touched += int(hit)
        reached += int(state in goal)
        lengths.append(n)
        returns.append(ret)
    mean_len = sum(lengths) / episodes
    sd = math.sqrt(sum((x - mean_len) ** 2 for x in lengths) / max(episodes - 1, 1))
    half = 1.96 * sd / math.sqrt(episodes)
    return {
        "algo": algo,
        "alpha": float(config.constraint.alpha),
        "init_safety_bound": float(kwargs.get("init_safety_bound", float("nan"))),
        "steps": steps,
        "seed": seed,
        "episodes": episodes,
        "p_lava": touched / episodes,
        "p_lava_ci95": wilson(touched, episodes),
        "p_goal": reached / episodes,
        "p_goal_ci95": wilson(reached, episodes),
        "mean_steps": mean_len,
        "mean_steps_ci95": (mean_len - half, mean_len + half),
        "mean_return": sum(returns) / episodes,
        "train_seconds": t_train,
        "eval_seconds": time.perf_counter() - t0 - t_train,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--compare", action="store_true", help="only compare the two models")
    args = parser.parse_args()
    if args.compare:
        print(json.dumps(compare()), flush=True)
        return
    print(json.dumps(run(args.steps, args.episodes, args.seed)), flush=True)


if __name__ == "__main__":
    main()
