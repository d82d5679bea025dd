"""BridgeCrossing (after MASA-Safe-RL's): the arms side by side, exact chain beside Monte Carlo.

    OMP_NUM_THREADS=1 nice python benchmarks/bench_bridge.py construction
    OMP_NUM_THREADS=1 nice python benchmarks/bench_bridge.py arms --out /tmp/bridge_arms

``construction``: the model shield's table (product exploration, value iteration, allowed
sets) for δ ∈ {0, 0.05} with the risk counted within the 400-step episode and over an
unbounded continuation (``shield_horizon``), against the product's number of states.

``arms``: trains PPO on ``configs/bridge_crossing.yaml``'s base (seed 0, its budget unless
``--steps``) for each arm — none, penalty, Lagrangian, the one-step shield (the
environment's worst-case ``predict_labels``), the model shield with δ = 0 and δ = 0.05
(risk within the episode) and δ = 0 over an unbounded continuation — evaluates each on
``--episodes`` fresh episodes with sampled actions (Monte Carlo, 95 % intervals), builds its
exact product chain (model × monitor × the run's policy and shield: what
``ltlsafe verify RUN --induced`` builds), and prints P(lava), P(goal) and E[steps] of both,
one JSON line per arm, beside ``ltlsafe optimal``'s references and a markdown table.
MASA's own column comes from ``benchmarks/masa_bridge_peer.py`` (another virtualenv).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import yaml

import ltlsafe.mdp  # noqa: F401  (registers the model shield's builder)
from ltlsafe.envs.profile import get_profile
from ltlsafe.logic import compile as compile_ltl
from ltlsafe.mdp.shield_table import build_shield_table
from ltlsafe.safety.model_shield import shield_model

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "bridge_crossing.yaml"
END = '("done" | "cut")'
PROPS = [
    'P=? [F "violated"]',
    'P=? [F "goal"]',
    f'R{{"steps"}}=? [F {END}]',
    f'R{{"shield_failures"}}=? [F {END}]',
    f'R{{"interventions"}}=? [F {END}]',
]
ARMS: dict[str, dict[str, Any]] = {
    "none": {"mode": "none"},
    "penalty": {"mode": "penalty"},
    "lagrangian": {"mode": "lagrangian"},
    "one_step": {"mode": "shield", "shield_kind": "one_step"},
    "model_0": {"mode": "shield", "shield_kind": "model", "shield_delta": 0.0},
    "model_0.05": {"mode": "shield", "shield_kind": "model", "shield_delta": 0.05},
    "model_0_unbounded": {
        "mode": "shield",
        "shield_kind": "model",
        "shield_delta": 0.0,
        "shield_horizon": "unbounded",
    },
}


def base_config() -> dict[str, Any]:
    """The ``base`` block of ``configs/bridge_crossing.yaml``."""
    data = yaml.safe_load(CONFIG.read_text())
    return dict(data["base"])


def construction() -> None:
    """Print a markdown table: product states and build seconds per (δ, horizon)."""
    base = base_config()
    profile = get_profile(base["env"])
    model = profile.make_model(profile.core_options(base))
    monitor = compile_ltl(base["spec"])
    print(
        "| risk counted | δ | product states | explore s | solve s | total s | least risk at start |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|")
    for horizon in ("episode", "unbounded"):
        for delta in (0.0, 0.05):
            t0 = time.perf_counter()
            table = build_shield_table(shield_model(model, horizon), monitor, delta)
            total = time.perf_counter() - t0
            info = table.info
            print(
                f"| {horizon} | {delta} | {info['product_states']:,} | "
                f"{info['explore_seconds']:.2f} | {info['solve_seconds']:.2f} | {total:.2f} | "
                f"{info['initial_risk']:.3g} |",
                flush=True,
            )


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson interval of ``k`` in ``n``."""
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    low = 0.0 if k == 0 else max(0.0, mid - half)  # exact at the ends (no rounding residue)
    high = 1.0 if k == n else min(1.0, mid + half)
    return low, high


def run_arm(base: dict[str, Any], arm: str, out: Path, episodes: int) -> dict[str, Any]:
    """Train, evaluate (sampled actions) and build the exact chain of one arm."""
    from ltlsafe.config import TrainConfig
    from ltlsafe.rundir import RunDir
    from ltlsafe.train.evaluate import evaluate
    from ltlsafe.train.run import train
    from ltlsafe.verify import check
    from ltlsafe.verify.build.run_chain import run_chain

    config = TrainConfig.from_dict({**base, **ARMS[arm]})
    run_dir = out / arm
    t0 = time.perf_counter()
    train(config, run_dir, force=True)
    t_train = time.perf_counter() - t0
    summary = evaluate(run_dir, episodes=episodes, deterministic=False, seed=10_000)
    t_eval = time.perf_counter() - t0 - t_train
    chain = run_chain(
        config.profile,
        config.to_dict(),
        RunDir(run_dir),
        config.resolved_spec,
        False,
        product=True,
    )
    props = PROPS if config.mode == "shield" else PROPS[:3]
    values = check(chain.dtmc, props, backend="builtin")
    t_chain = time.perf_counter() - t0 - t_train - t_eval
    m = summary["metrics"]
    n = int(m["violation_rate"]["n"])
    goals = int(round(m["episode_reward"]["mean"] * n))  # reward 1 exactly when the goal is hit
    return {
        "arm": arm,
        "exact": dict(zip(["p_lava", "p_goal", "steps", "failures", "interventions"], values)),
        "mc": {
            "episodes": n,
            "p_lava": (m["violation_rate"]["rate"], m["violation_rate"]["ci95"]),
            "p_goal": (goals / n, wilson(goals, n)),
            "steps": (m["steps"]["mean"], m["steps"]["ci95"]),
            "failures": m["shield_failures_per_episode"]["mean"],
            "interventions": m["interventions_per_episode"]["mean"],
        },
        "chain_states": chain.info["states"],
        "seconds": {"train": t_train, "evaluate": t_eval, "chain": t_chain},
    }


def _cell(value: float, ci: Any = None, digits: int = 4) -> str:
    text = f"{value:.{digits}g}"
    return text if ci is None else f"{text} [{ci[0]:.{digits}g}, {ci[1]:.{digits}g}]"


def arms(out: Path, episodes: int, which: list[str], steps: int | None) -> None:
    """Every arm's JSON line, the optimal references, and a markdown table."""
    from ltlsafe.verify.optimal import _config_from, compute_optimal

    out.mkdir(parents=True, exist_ok=True)
    base = base_config()
    if steps:
        base["total_timesteps"] = int(steps)
    report = compute_optimal(_config_from(base, (), None, "bridge_crossing.yaml"))
    refs = {
        "least_p_violation": report.least_p_violation,
        "unconstrained": report.unconstrained,
        "least_risk": report.least_risk,
        "penalised": report.penalised,
    }
    print(json.dumps({"optimal": refs}, default=lambda o: getattr(o, "__dict__", str(o))))
    rows = []
    for arm in which or list(ARMS):
        got = run_arm(base, arm, out, episodes)
        print(json.dumps(got, default=str), flush=True)
        rows.append(got)
    print()
    print(
        "| arm | P(lava) exact | MC [95 % CI] | P(goal) exact | MC [95 % CI] | "
        "E[steps] exact | MC [95 % CI] | shield failures / episode, exact / MC |"
    )
    print("|---|---:|---|---:|---|---:|---|---|")
    for r in rows:
        e, mc = r["exact"], r["mc"]
        fail = f"{e['failures']:.3g} / {mc['failures']:.3g}" if "failures" in e else "—"
        print(
            f"| {r['arm']} | {_cell(e['p_lava'])} | {_cell(*mc['p_lava'])} | "
            f"{_cell(e['p_goal'])} | {_cell(*mc['p_goal'])} | {e['steps']:.1f} | "
            f"{_cell(*mc['steps'])} | {fail} |"
        )
    for name in ("unconstrained", "least_risk", "penalised"):
        row = refs[name]
        if row is not None:
            print(
                f"| `ltlsafe optimal`, {name} (γ {base['gamma']}, unbounded) | "
                f"{row.p_violation:.4g} | | {row.p_done - row.p_violation:.4g} | | "
                f"{row.steps:.1f} | | |"
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    sub.add_parser("construction")
    p = sub.add_parser("arms")
    p.add_argument("--out", type=Path, default=Path("/tmp/bridge_arms"))
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--steps", type=int, default=None, help="override total_timesteps")
    p.add_argument("--only", action="append", default=[], help=f"one of {', '.join(ARMS)}")
    args = parser.parse_args()
    if args.what == "construction":
        construction()
    else:
        arms(args.out, args.episodes, args.only, args.steps)


if __name__ == "__main__":
    main()
