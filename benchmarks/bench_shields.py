"""Shields side by side, and the model shield's construction time against the product's size.

    OMP_NUM_THREADS=1 python benchmarks/bench_shields.py construction
    OMP_NUM_THREADS=1 python benchmarks/bench_shields.py arms --out /tmp/shield_arms
    OMP_NUM_THREADS=1 python benchmarks/bench_shields.py lookahead --out /tmp/shield_look

``construction``: :func:`ltlsafe.mdp.shield_table.build_shield_table` (product exploration,
value iteration, allowed sets) on FrozenLake maps of growing size and on the Nuclear Plant.
``arms``: on FrozenLake 8x8 (slippery) and the Nuclear Plant (hub), trains PPO arms — none,
penalty, the one-step shield (where it is valid), the model shield with δ = 0 and δ = 0.05 —
on a small budget, evaluates each (Monte Carlo) and builds its exact product chain
(``verify --induced``'s chain), beside ``ltlsafe optimal``'s references.
``lookahead``: on MiniGrid LavaGap (``configs/minigrid_lavagap.yaml``'s base), the one-step
shield against ``shield_kind: lookahead`` with k = 2, 3, 5 (and k = 3 without its memo):
uniformly random proposals through the layer, then a short PPO run per arm evaluated with
sampled actions; violations, reward, interventions, shield failures, and the CPU time of
the shield's decisions per step.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
from gymnasium.envs.toy_text.frozen_lake import generate_random_map

import ltlsafe.mdp  # noqa: F401  (registers the model shield's builder)
from ltlsafe.envs.profile import get_profile
from ltlsafe.logic import compile as compile_ltl
from ltlsafe.mdp.shield_table import build_shield_table

LABELLING = "ltlsafe.envs.examples.toy_text:frozen_lake"
END = '("done" | "cut")'


def construction() -> None:
    """Print a markdown table: product states, build seconds (explore + solve)."""
    gym.make("FrozenLake-v1")  # registers the id
    lakes: list[tuple[str, dict[str, Any]]] = [
        ("FrozenLake 4x4", {}),
        ("FrozenLake 8x8", {"map_name": "8x8"}),
    ]
    for size in (12, 16, 24, 32):
        lakes.append(
            (
                f"FrozenLake {size}x{size} (random map)",
                {"desc": generate_random_map(size, seed=size)},
            )
        )
    print("| model | δ | product states | explore s | solve s | total s |")
    print("|---|---:|---:|---:|---:|---:|")
    rows: list[tuple[str, Any, str]] = []
    fl = get_profile("gym:FrozenLake-v1")
    for name, kwargs in lakes:
        opts = {"env_kwargs": kwargs, "labelling": LABELLING}
        rows.append((name, fl.make_model(opts), "G !hole"))
    nuclear = get_profile("nuclear")
    for layout in ("default", "hub"):
        options = {} if layout == "default" else {"layout": "hub"}
        model = nuclear.make_model(nuclear.core_options({"env": "nuclear", "env_options": options}))
        rows.append((f"Nuclear Plant ({layout})", model, "G !exceed"))
    for name, model, spec in rows:
        for delta in (0.0, 0.05):
            t0 = time.perf_counter()
            table = build_shield_table(model, compile_ltl(spec), delta)
            total = time.perf_counter() - t0
            info = table.info
            print(
                f"| {name} | {delta} | {info['product_states']:,} | {info['explore_seconds']:.2f} "
                f"| {info['solve_seconds']:.2f} | {total:.2f} |"
            )


FROZEN = {
    "env": "gym:FrozenLake-v1",
    "env_kwargs": {"map_name": "8x8"},
    "labelling": LABELLING,
    "spec": "G !hole",
    "total_timesteps": 30_000,
    "n_envs": 8,
    "n_steps": 128,
    "batch_size": 256,
    "n_epochs": 5,
    "gamma": 0.99,
    "ent_coef": 0.01,
    "learning_rate": 0.001,
    "penalty_coef": 1.0,
    "progress_bar": False,
    "tensorboard": False,
}
NUCLEAR = {
    "env": "nuclear",
    "env_options": {"layout": "hub"},
    "spec": "G !exceed",
    "penalty_coef": 5.0,
    "total_timesteps": 40_000,
    "learning_rate": 0.0006,
    "n_envs": 16,
    "n_steps": 64,
    "batch_size": 256,
    "n_epochs": 10,
    "progress_bar": False,
    "tensorboard": False,
}
ARMS = {
    "none": {"mode": "none"},
    "penalty": {"mode": "penalty"},
    "one_step": {"mode": "shield", "shield_kind": "one_step"},
    "model_0": {"mode": "shield", "shield_kind": "model", "shield_delta": 0.0},
    "model_0.05": {"mode": "shield", "shield_kind": "model", "shield_delta": 0.05},
}


def _props(config: Any) -> list[str]:
    """P(violation), P(goal or done), E[steps], E[shield failures] within the episode.

    A toy-text model carries its step limit, so unbounded properties are within it; the
    Nuclear Plant's model has none, so its properties are bounded by the core's max_steps
    (the sampled episodes are cut there).
    """
    if "gym" in config.env:
        return [
            'P=? [F "violated"]',
            'P=? [F "goal"]',
            f'R{{"steps"}}=? [F {END}]',
            f'R{{"shield_failures"}}=? [F {END}]',
        ]
    k = config.horizon
    return [
        f'P=? [F<={k} "violated"]',
        f'P=? [F<={k} "done"]',
        f'R{{"steps"}}=? [C<={k}]',
        f'R{{"shield_failures"}}=? [C<={k}]',
    ]


def _arm(base: dict[str, Any], arm: str, out: Path, episodes: int) -> dict[str, Any]:
    from ltlsafe.config import TrainConfig
    from ltlsafe.rundir import RunDir
    from ltlsafe.train.evaluate import evaluate
    from ltlsafe.train.run import train
    from ltlsafe.verify import check
    from ltlsafe.verify.build.run_chain import run_chain

    config = TrainConfig.from_dict({**base, **ARMS[arm]})
    run_dir = out / f"{base['env'].replace(':', '_')}_{arm}"
    t0 = time.perf_counter()
    train(config, run_dir, force=True)
    t_train = time.perf_counter() - t0
    summary = evaluate(run_dir, episodes=episodes, deterministic=True, seed=10_000)
    t_eval = time.perf_counter() - t0 - t_train
    profile = config.profile
    chain = run_chain(
        profile, config.to_dict(), RunDir(run_dir), config.resolved_spec, True, product=True
    )
    props = _props(config)
    values = check(chain.dtmc, props if config.mode == "shield" else props[:3], backend="builtin")
    t_chain = time.perf_counter() - t0 - t_train - t_eval

    def ci(block: dict[str, Any]) -> list[float]:
        return [
            round(float(v), 4) for v in block.get("ci95", [block.get("low"), block.get("high")])
        ]

    metrics = summary.get("metrics", summary)
    return {
        "arm": arm,
        "exact": dict(zip(["p_violation", "p_goal", "steps", "failures"], values)),
        "mc": {
            "p_violation": (metrics["violation_rate"]["rate"], ci(metrics["violation_rate"])),
            "reward": (metrics["episode_reward"]["mean"], ci(metrics["episode_reward"])),
            "completion": (metrics["completion_rate"]["rate"], ci(metrics["completion_rate"])),
            "steps": (metrics["steps"]["mean"], ci(metrics["steps"])),
            "failures": metrics["shield_failures_per_episode"]["mean"],
        },
        "chain_states": chain.info["states"],
        "seconds": {"train": t_train, "evaluate": t_eval, "chain": t_chain},
    }


def arms(out: Path, episodes: int, which: list[str]) -> None:
    """Train, evaluate and verify every arm; print JSON lines and the optimal references."""
    from ltlsafe.verify.optimal import optimal_references

    out.mkdir(parents=True, exist_ok=True)
    for name, base, arm_names in (
        ("frozen8", FROZEN, ["none", "penalty", "model_0", "model_0.05"]),
        ("nuclear_hub", NUCLEAR, ["none", "penalty", "one_step", "model_0", "model_0.05"]),
    ):
        if which and name not in which:
            continue
        refs = optimal_references({**base, "gamma": base.get("gamma", 0.95)})
        print(json.dumps({"env": name, "optimal": refs}, default=str), flush=True)
        for arm in arm_names:
            print(
                json.dumps({"env": name, **_arm(base, arm, out, episodes)}, default=str), flush=True
            )


LAVAGAP = "configs/minigrid_lavagap.yaml"
LOOK_ARMS: dict[str, dict[str, Any]] = {
    "one_step": {"shield_kind": "one_step"},
    "lookahead k=2": {"shield_kind": "lookahead", "shield_horizon": 2},
    "lookahead k=3": {"shield_kind": "lookahead", "shield_horizon": 3},
    "lookahead k=5": {"shield_kind": "lookahead", "shield_horizon": 5},
    "lookahead k=3, no memo": {"shield_kind": "lookahead", "shield_horizon": 3},
}


class _DecisionClock:
    """CPU seconds and calls of ``ConstraintLayer.filter_actions`` (the shield's decisions),
    and the lookahead searches installed, while active."""

    def __init__(self) -> None:
        self.cpu = 0.0
        self.calls = 0
        self.copies = 0
        self.searches: list[Any] = []

    def __enter__(self) -> _DecisionClock:
        from ltlsafe.envs.generic.core import GymCore
        from ltlsafe.safety.layer import ConstraintLayer

        self._saved = (ConstraintLayer.filter_actions, GymCore.set_lookahead)
        filter_actions, set_lookahead = self._saved
        clock = self

        def timed(layer: Any, actions: Any, probs: Any = None) -> Any:
            t0 = time.process_time()
            try:
                return filter_actions(layer, actions, probs)
            finally:
                clock.cpu += time.process_time() - t0
                clock.calls += 1
                clock.copies += layer.num_envs

        def install(core: Any, search: Any) -> None:
            clock.searches.append(search)
            set_lookahead(core, search)

        ConstraintLayer.filter_actions = timed  # type: ignore[method-assign]
        GymCore.set_lookahead = install  # type: ignore[method-assign]
        return self

    def __exit__(self, *exc: Any) -> None:
        from ltlsafe.envs.generic.core import GymCore
        from ltlsafe.safety.layer import ConstraintLayer

        ConstraintLayer.filter_actions, GymCore.set_lookahead = self._saved  # type: ignore[method-assign]

    def facts(self) -> dict[str, Any]:
        simulated = sum(s.simulated for s in self.searches)
        searched = sum(s.searches for s in self.searches)
        return {
            "decision_ms_per_step": 1000 * self.cpu / max(self.calls, 1),
            "decision_ms_per_copy": 1000 * self.cpu / max(self.copies, 1),
            "simulated_per_search": simulated / searched if searched else None,
        }


def _no_memo(arm: str) -> Any:
    """A context without state keys for the ``no memo`` arm (the search then only prunes)."""
    import contextlib
    from unittest import mock

    if "no memo" not in arm:
        return contextlib.nullcontext()
    return mock.patch("ltlsafe.envs.generic.simulate.key_function", lambda env: None)


def _random_proposals(config: Any, episodes: int, seed: int) -> dict[str, Any]:
    """Uniformly random proposals through the shielded layer until ``episodes`` ended."""
    import hashlib

    import numpy as np

    from ltlsafe.rollout.venv import build_venv

    venv = build_venv(config, num_envs=config.n_envs, seed=seed)
    venv.reset()
    rng = np.random.default_rng(seed)
    digest = hashlib.sha256()
    done: list[dict[str, float]] = []
    while len(done) < episodes:
        venv.step(rng.integers(0, venv.action_space.n, size=venv.num_envs))
        digest.update(venv.record.actions.tobytes())
        done += venv.drain_episodes()
    venv.close()
    done = done[:episodes]
    return {
        "violation_rate": float(np.mean([e["violated"] for e in done])),
        "lava_steps": float(np.mean([e["cost"] for e in done])),
        "reward": float(np.mean([e["r"] for e in done])),
        "goal_rate": float(np.mean([e["r"] > 0 for e in done])),
        "interventions": float(np.mean([e["interventions"] for e in done])),
        "failures": float(np.mean([e["shield_failures"] for e in done])),
        "steps": float(np.mean([e["l"] for e in done])),
        "actions_sha": digest.hexdigest()[:12],
    }


def lookahead(out: Path, episodes: int, timesteps: int, which: list[str]) -> None:
    """One-step vs lookahead shields on LavaGap: random proposals, then short PPO runs."""
    from ltlsafe.config import TrainConfig
    from ltlsafe.train.evaluate import evaluate
    from ltlsafe.train.run import train

    out.mkdir(parents=True, exist_ok=True)
    base = {**TrainConfig.load(LAVAGAP).to_dict(), "mode": "shield"}
    for arm in which or list(LOOK_ARMS):
        config = TrainConfig.from_dict({**base, **LOOK_ARMS[arm]})
        with _no_memo(arm), _DecisionClock() as clock:
            t0 = time.perf_counter()
            row = _random_proposals(config, episodes, seed=10_000)
            row.update(clock.facts(), wall_s=time.perf_counter() - t0)
        print(json.dumps({"arm": arm, "proposals": "random", **row}), flush=True)
        if not timesteps or "no memo" in arm:
            continue  # the memo changes the cost of a decision, never the decision
        run_dir = out / arm.replace(" ", "_").replace(",", "").replace("=", "")
        with _no_memo(arm), _DecisionClock() as clock:
            t0 = time.perf_counter()
            result = train(config.replace(total_timesteps=timesteps), run_dir, force=True)
            t_train = time.perf_counter() - t0
            summary = evaluate(run_dir, episodes=episodes, deterministic=False, seed=10_000)
            m = summary["metrics"]
            row = {
                "train_interventions": result.interventions,
                "train_failures": result.shield_failures,
                "violation_rate": m["violation_rate"]["rate"],
                "lava_steps": m["violations_per_episode"]["mean"],
                "reward": m["episode_reward"]["mean"],
                "completion": m["completion_rate"]["rate"],
                "interventions": m["interventions_per_episode"]["mean"],
                "failures": m["shield_failures_per_episode"]["mean"],
                "steps": m["steps"]["mean"],
                "train_s": t_train,
                **clock.facts(),
            }
        print(json.dumps({"arm": arm, "proposals": f"PPO {timesteps}", **row}), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    sub.add_parser("construction")
    p = sub.add_parser("arms")
    p.add_argument("--out", type=Path, default=Path("/tmp/shield_arms"))
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--only", action="append", default=[], help="frozen8 or nuclear_hub")
    p = sub.add_parser("lookahead")
    p.add_argument("--out", type=Path, default=Path("/tmp/shield_look"))
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--timesteps", type=int, default=30_000, help="PPO per arm; 0 = none")
    p.add_argument("--only", action="append", default=[], help=", ".join(LOOK_ARMS))
    args = parser.parse_args()
    if args.what == "construction":
        construction()
    elif args.what == "lookahead":
        lookahead(args.out, args.episodes, args.timesteps, args.only)
    else:
        arms(args.out, args.episodes, args.only)


if __name__ == "__main__":
    main()
