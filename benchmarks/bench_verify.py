"""Benchmark: DTMC construction from trajectories, and exploration of induced DTMCs.

1. **Construction** of the ``exact`` DTMC (one state per distinct (observation, action))
   from 10^6 recorded Serving-like steps (19 float32 observations, 3 actions, collision
   label, battery): ``build_dtmc_from_trajectories`` against a plain Python dict loop doing
   the same job (state ids, transition counts, per-state reward means and labels, CSR
   matrix), side by side in one run, results compared for equality. Target ≥ 20×.
2. **Induced DTMC** of the Nuclear Plant under an SB3 PPO policy (randomly initialised
   unless ``--model`` gives a trained ``model.zip``): states per second of exploration,
   full action distribution (stochastic) and argmax (deterministic); the default plant
   and a plant scaled through its options (``visit_target``, ``room4_limit``) so that more
   than 10^5 states are reachable. Target: 10^5 states in ≤ 10 s.

Run: ``OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_verify.py`` (``--quick`` for a
10^5-step construction and the default plant only).
"""

from __future__ import annotations

import argparse
import math
import os
import time
from collections import defaultdict

import numpy as np
import pandas as pd
import scipy.sparse as sp

os.environ.setdefault("OMP_NUM_THREADS", "1")


def serving_like_trajectories(n_steps: int, episode_len: int = 200, seed: int = 0) -> pd.DataFrame:
    """Serving-shaped steps: 3 robots on a 0.5 grid (random walks), 13 seat flags, 3 actions."""
    from ltlsafe.rundir.trajectories import normalize_trajectories

    rng = np.random.default_rng(seed)
    n_ep = n_steps // episode_len
    moves = rng.integers(0, 8, size=(n_ep, episode_len, 3))
    angle = moves * (np.pi / 4)
    step = np.stack([np.sin(angle), np.cos(angle)], axis=-1) * 0.5  # (E, T, 3, 2)
    start = np.array([[1.0, 1.0], [5.0, 9.0], [9.0, 1.0]])
    pos = np.clip(start + np.cumsum(step, axis=1) - step, 0, 10).round(1)
    seats = (rng.random((n_ep, episode_len, 13)) < 0.2).astype(np.float32)
    obs = np.concatenate([pos.reshape(n_ep, episode_len, 6), seats], axis=2).reshape(-1, 19)
    n = n_ep * episode_len
    ep = np.repeat(np.arange(n_ep), episode_len)
    t = np.tile(np.arange(episode_len), n_ep)
    last = t == episode_len - 1
    term = last & (rng.random(n) < 0.6)
    coll = rng.random(n) < 0.02
    cols: dict[str, np.ndarray] = {"episode": ep, "t": t}
    cols.update({f"obs_{j}": obs[:, j].astype(np.float32) for j in range(19)})
    cols.update({f"action_{j}": moves.reshape(-1, 3)[:, j] for j in range(3)})
    cols.update(
        {
            "reward": np.zeros(n),
            "env_reward": np.zeros(n),
            "cost": coll.astype(np.float32),
            "verdict": np.zeros(n, dtype=np.int8),
            "monitor_0": np.zeros(n, dtype=np.int32),
            "terminated": term,
            "truncated": last & ~term,
            "intervened": np.zeros(n, dtype=bool),
            "label:collision": coll,
            "battery_used": np.full(n, 0.15),
        }
    )
    return normalize_trajectories(pd.DataFrame(cols))


def dict_loop_build(df: pd.DataFrame) -> tuple[sp.csr_array, np.ndarray, np.ndarray, np.ndarray]:
    """The same construction in plain Python: one dict lookup per step.

    Returns (transition matrix, initial distribution, battery reward, collision label).
    """
    obs_cols = [c for c in df.columns if c.startswith("obs_")]
    act_cols = [c for c in df.columns if c.startswith("action_")]
    columns = [df[c].tolist() for c in obs_cols + act_cols]
    episode = df["episode"].tolist()
    terminated = df["terminated"].tolist()
    battery = df["battery_used"].tolist()
    collision = df["label:collision"].tolist()
    ids: dict[tuple, int] = {}
    keys = [ids.setdefault(key, len(ids)) for key in zip(*columns)]
    k = len(ids)
    done, cut = k, k + 1
    counts: dict[tuple[int, int], int] = defaultdict(int)
    visits = [0] * k
    battery_sum = [0.0] * k
    collided = [False] * k
    initial: dict[int, int] = defaultdict(int)
    n = len(keys)
    for i in range(n):
        s = keys[i]
        if i == 0 or episode[i - 1] != episode[i]:
            initial[s] += 1
        if i + 1 < n and episode[i + 1] == episode[i]:
            nxt = keys[i + 1]
        else:
            nxt = done if terminated[i] else cut
        counts[(s, nxt)] += 1
        visits[s] += 1
        battery_sum[s] += battery[i]
        collided[s] = collided[s] or collision[i]
    rows, cols, vals = [], [], []
    for (s, nxt), c in counts.items():
        rows.append(s)
        cols.append(nxt)
        vals.append(c / visits[s])
    rows += [done, cut]
    cols += [done, cut]
    vals += [1.0, 1.0]
    matrix = sp.csr_array((vals, (rows, cols)), shape=(k + 2, k + 2))
    n_ep = sum(initial.values())
    init = np.zeros(k + 2)
    for s, c in initial.items():
        init[s] = c / n_ep
    reward = np.array([b / v for b, v in zip(battery_sum, visits)] + [0.0, 0.0])
    label = np.array(collided + [False, False])
    return matrix, init, reward, label


def bench_construction(n_steps: int) -> None:
    from ltlsafe.verify.build.from_trajectories import build_dtmc_from_trajectories

    df = serving_like_trajectories(n_steps)
    print(f"## DTMC construction: {len(df):,} steps, exact abstraction")
    # Best of several runs for both: the shared machine is noisy.
    t_vec = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        built = build_dtmc_from_trajectories(df, "exact", validate=False)
        t_vec = min(t_vec, time.perf_counter() - t0)
    t_loop = math.inf
    for _ in range(2):
        t0 = time.perf_counter()
        matrix, init, reward, label = dict_loop_build(df)
        t_loop = min(t_loop, time.perf_counter() - t0)
    d = built.dtmc
    same = (
        matrix.shape == d.transitions.shape
        and abs(matrix - d.transitions).max() < 1e-12
        and np.allclose(init, d.initial)
        and np.allclose(reward, d.rewards["battery"])
        and np.array_equal(label, d.labels["collision"])
    )
    print(f"states: {d.n_states:,}, transitions: {d.n_transitions:,}, identical results: {same}")
    print(
        f"vectorised: {t_vec:.3f} s   dict loop: {t_loop:.3f} s   speed-up: {t_loop / t_vec:.1f}x"
        " (best of 3 / best of 2)"
    )
    t0 = time.perf_counter()
    built_v = build_dtmc_from_trajectories(df, "exact", validate=True)
    print(
        f"(with schema validation: {time.perf_counter() - t0:.3f} s; "
        f"{built_v.dtmc.n_states:,} states)"
    )
    for abstraction in ("round:0", "grid:1.0@0,1,2,3,4,5", "labels"):
        t0 = time.perf_counter()
        b = build_dtmc_from_trajectories(df, abstraction, validate=False)
        print(f"  {abstraction:<22} {b.dtmc.n_states:>9,} states  {time.perf_counter() - t0:.3f} s")


def bench_induced(scaled: bool, model_path: str | None) -> None:
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO

    import ltlsafe.envs  # noqa: F401  (registers the environment ids)
    from ltlsafe.envs.nuclear.model import NuclearPlantModel
    from ltlsafe.verify.build.induced import build_induced_dtmc, sb3_policy

    torch.set_num_threads(1)
    if model_path:
        ppo = PPO.load(model_path, device="cpu")
        which = f"trained PPO ({model_path})"
    else:
        env = gym.make("ltlsafe/NuclearPlant-v0")
        ppo = PPO("MlpPolicy", env, seed=0, device="cpu")
        which = "randomly initialised PPO (MlpPolicy, seed 0)"
    print(f"## Induced DTMC of the Nuclear Plant under {which}")
    configs = [("default options", {})]
    if scaled:
        configs.append(("visit_target=4", {"visit_target": 4}))
    for title, options in configs:
        model = NuclearPlantModel(**options)
        for deterministic in (False, True):
            policy = sb3_policy(ppo, model.actions, deterministic=deterministic)
            r = build_induced_dtmc(model, policy)
            mode = "argmax" if deterministic else "full distribution"
            print(
                f"{title:<16} {mode:<17} states {r.info['states']:>9,}  transitions "
                f"{r.info['transitions']:>10,}  build {r.build_seconds:6.2f} s "
                f"(policy {r.policy_seconds:5.2f} s)  {r.info['states_per_second']:>9,.0f} states/s"
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="10^5 steps, default plant only")
    parser.add_argument("--steps", type=int, default=None, help="recorded steps (default 10^6)")
    parser.add_argument("--model", default=None, help="a trained nuclear model.zip")
    parser.add_argument("--skip-induced", action="store_true")
    args = parser.parse_args()
    n_steps = args.steps or (100_000 if args.quick else 1_000_000)
    bench_construction(n_steps)
    if not args.skip_induced:
        bench_induced(scaled=not args.quick, model_path=args.model)


if __name__ == "__main__":
    main()
