"""Training benchmark: throughput vs SB3 defaults, constraint overhead, and learning.

Run (CPU heavy, ~15 min on 2 cores; run when the machine is otherwise idle)::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_training.py            # everything
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_training.py --part throughput
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_training.py --quick    # smoke test

Parts:

1. ``throughput`` — end-to-end PPO training on Serving Robots, same timesteps, same process:
   ltlsafe's defaults (``ltlsafe.train.train``: 32 batched copies, rollout 32, minibatch
   512, 5 epochs, γ 0.95, constraint layer in mode ``none``, the environment's own policy
   ``ServingPolicy``; also with ``MlpPolicy``, and the fast preset) against SB3's PPO with its own defaults
   (n_steps 2048, batch 64, 10 epochs) on ``DummyVecEnv`` of 8 single
   ``ltlsafe/ServingRobots-v0`` envs. Target ≥ 5×.
2. ``overhead`` — the same training in modes ``penalty``, ``lagrangian`` and ``shield`` against
   ``none`` (end to end, repeats interleaved, median), plus the env-side cost of the
   constraint layer alone (random actions through ``ConstrainedVecEnv``). Targets:
   penalty ≤ 5 % slower, shield ≤ 10 % slower. The shield also runs with its tie-break
   probabilities switched off (one fewer policy forward pass on steps where some proposal
   is unsafe), and the number and cost of those passes are printed.
3. ``learning`` — Serving Robots at the paper's best config (80k steps, lr 6e-4), 3 seeds ×
   {none, penalty, lagrangian, shield} and a random policy; 100 evaluation episodes per run,
   deterministic and stochastic; Nuclear Plant at 100k steps. Served requests, completion,
   collisions per episode and reward with 95 % t-intervals across seeds.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402


def _torch_one_thread() -> None:
    import torch

    torch.set_num_threads(1)


def _ltlsafe_train(overrides: dict[str, Any], root: Path, name: str) -> float:
    return _ltlsafe_train_timed(overrides, root, name)[0]


def _ltlsafe_train_timed(overrides: dict[str, Any], root: Path, name: str) -> tuple[float, float]:
    """Steps per second of one training, by wall clock and by this process's CPU time.

    On a shared machine the wall clock also counts the time other jobs held the cores;
    the CPU time (one torch thread, one process) counts only this training's work, so
    its ratios between modes are far steadier.
    """
    from ltlsafe.train import TrainConfig, train

    config = TrainConfig.from_dict({"progress_bar": False, "tensorboard": False, **overrides})
    start, cpu = time.perf_counter(), time.process_time()
    result = train(config, root / name)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    return result.timesteps / wall, result.timesteps / cpu


def _sb3_defaults(timesteps: int, seed: int = 0) -> float:
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    import ltlsafe.envs  # noqa: F401  (registers the ids)

    venv = DummyVecEnv([lambda: Monitor(gym.make("ltlsafe/ServingRobots-v0")) for _ in range(8)])
    model = PPO("MlpPolicy", venv, seed=seed, device="cpu", verbose=0)
    start = time.perf_counter()
    model.learn(total_timesteps=timesteps)
    return model.num_timesteps / (time.perf_counter() - start)


def _sb3_defaults_run(run: Path, env: str, seed: int, timesteps: int, lr: float) -> None:
    """Train SB3 PPO with its defaults (DummyVecEnv of 8 single envs) into an ltlsafe run dir.

    The single env has the batched core's spaces, so ``ltlsafe.train.evaluate`` evaluates the
    model exactly like an ltlsafe run (mode ``none``): a per-timestep learning comparison.
    """
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    import ltlsafe.envs  # noqa: F401
    from ltlsafe.train import TrainConfig
    from ltlsafe.train.evaluate import write_baseline_config

    env_id = {"serving": "ltlsafe/ServingRobots-v0", "nuclear": "ltlsafe/NuclearPlant-v0"}[env]
    venv = DummyVecEnv([lambda: Monitor(gym.make(env_id)) for _ in range(8)])
    model = PPO("MlpPolicy", venv, learning_rate=lr, seed=seed, device="cpu", verbose=0)
    model.learn(total_timesteps=timesteps)
    write_baseline_config(TrainConfig.from_dict({"env": env, "seed": seed}), run)
    model.save(run / "model.zip")


#: A throughput-first PPO preset (64 batched envs, minibatch 1024, 4 epochs: BENCHMARKS.md).
FAST_PRESET = {"n_envs": 64, "n_steps": 64, "batch_size": 1024, "n_epochs": 4}


def part_throughput(root: Path, timesteps: int, repeats: int) -> dict[str, Any]:
    """ltlsafe's defaults (the env's ServingPolicy), the same with MlpPolicy, the fast preset,
    and SB3's defaults, interleaved; steps per wall second and per CPU second of this process."""
    trainers: dict[str, Any] = {
        "ltlsafe defaults (ServingPolicy)": lambda r: _ltlsafe_train_timed(
            {"total_timesteps": timesteps, "seed": r}, root, f"tp{r}"
        ),
        "ltlsafe defaults, policy=MlpPolicy": lambda r: _ltlsafe_train_timed(
            {"total_timesteps": timesteps, "seed": r, "policy": "MlpPolicy"}, root, f"tpm{r}"
        ),
        f"fast preset {FAST_PRESET}": lambda r: _ltlsafe_train_timed(
            {"total_timesteps": timesteps, "seed": r, **FAST_PRESET}, root, f"tpf{r}"
        ),
        "SB3 PPO defaults on DummyVecEnv(8)": lambda r: _sb3_defaults_timed(timesteps, seed=r),
    }
    _ltlsafe_train({"total_timesteps": 4096}, root, "warmup")  # first torch/SB3 calls are slow
    rates: dict[str, list[tuple[float, float]]] = {name: [] for name in trainers}
    for r in range(repeats):
        for name, run in trainers.items():
            rates[name].append(run(r))
            print(
                f"  repeat {r}: {name}: {rates[name][-1][0]:.0f} steps/s wall, "
                f"{rates[name][-1][1]:.0f} per CPU s",
                flush=True,
            )
    base = "SB3 PPO defaults on DummyVecEnv(8)"
    wall = {n: statistics.median(v[0] for v in vals) for n, vals in rates.items()}
    cpu = {n: statistics.median(v[1] for v in vals) for n, vals in rates.items()}
    print(f"throughput ({timesteps} steps, median of {repeats}; target >= 5x SB3 defaults):")
    print("| trainer | steps/s (wall) | vs SB3 defaults | steps per CPU s | vs SB3 defaults |")
    print("|---|---:|---:|---:|---:|")
    for name in trainers:
        print(
            f"| {name} | {wall[name]:,.0f} | {wall[name] / wall[base]:.1f}x | "
            f"{cpu[name]:,.0f} | {cpu[name] / cpu[base]:.1f}x |"
        )
    return {"wall": wall, "cpu": cpu, "runs": rates}


def _sb3_defaults_timed(timesteps: int, seed: int = 0) -> tuple[float, float]:
    cpu = time.process_time()
    wall_rate = _sb3_defaults(timesteps, seed)
    # The wall figure times learn() only; the CPU figure includes building the model too.
    return wall_rate, timesteps / (time.process_time() - cpu)


def _env_side(mode: str, steps: int = 400, n: int = 32) -> float:
    from ltlsafe.rollout.venv import build_venv
    from ltlsafe.train import TrainConfig

    venv = build_venv(TrainConfig.from_dict({"mode": mode, "n_envs": n}))
    rng = np.random.default_rng(0)
    venv.reset()
    actions = rng.integers(0, 8, size=(steps, n, 3))
    start = time.perf_counter()
    for a in actions:
        venv.step(a)
    return steps * n / (time.perf_counter() - start)


class _ProbsProbe:
    """Counts and times the shield's lazy tie-break pass (``ConstrainedVecEnv._policy_probs``).

    ``disable=True`` makes the shield rank ties in its fixed order instead (no forward
    pass): the end-to-end cost of the pass is then the difference between the two runs.
    """

    def __init__(self, disable: bool = False) -> None:
        self.disable = disable
        self.calls = 0
        self.seconds = 0.0
        self.steps = 0

    def __enter__(self) -> _ProbsProbe:
        from ltlsafe.rollout.vec_env import ConstrainedVecEnv

        self._cls = ConstrainedVecEnv
        self._probs, self._step = ConstrainedVecEnv._policy_probs, ConstrainedVecEnv.step_wait
        probe = self

        def probs(venv: Any) -> Any:
            if probe.disable:
                return None
            start = time.perf_counter()
            out = probe._probs(venv)
            probe.seconds += time.perf_counter() - start
            probe.calls += 1
            return out

        def step_wait(venv: Any) -> Any:
            probe.steps += 1
            return probe._step(venv)

        ConstrainedVecEnv._policy_probs = probs  # type: ignore[method-assign]
        ConstrainedVecEnv.step_wait = step_wait  # type: ignore[method-assign]
        return self

    def __exit__(self, *exc: Any) -> None:
        self._cls._policy_probs = self._probs  # type: ignore[method-assign]
        self._cls.step_wait = self._step  # type: ignore[method-assign]


SHIELD_NO_PROBS = "shield, ties in fixed order (no extra forward pass)"


def part_overhead(
    root: Path, timesteps: int, repeats: int, policy: str | None = None
) -> dict[str, Any]:
    modes = ("none", "penalty", "lagrangian", "shield", SHIELD_NO_PROBS)
    rates: dict[str, list[float]] = {m: [] for m in modes}
    cpu_rates: dict[str, list[float]] = {m: [] for m in modes}
    probes: list[_ProbsProbe] = []
    _ltlsafe_train({"total_timesteps": 4096}, root, "oh-warmup")  # first torch/SB3 calls are slow
    for r in range(repeats):
        for mode in modes:  # interleaved so machine noise hits every mode alike
            real = "shield" if mode == SHIELD_NO_PROBS else mode
            with _ProbsProbe(disable=mode == SHIELD_NO_PROBS) as probe:
                extra = {"policy": policy} if policy else {}
                wall, cpu = _ltlsafe_train_timed(
                    {"total_timesteps": timesteps, "mode": real, "seed": r, **extra},
                    root,
                    f"oh-{modes.index(mode)}-{r}",
                )
            rates[mode].append(wall)
            cpu_rates[mode].append(cpu)
            if mode == "shield":
                probes.append(probe)
        print("  repeat", r, {m: round(v[-1]) for m, v in cpu_rates.items()}, "(CPU)", flush=True)
    med = {m: statistics.median(v) for m, v in rates.items()}
    cpu_med = {m: statistics.median(v) for m, v in cpu_rates.items()}
    env_side = {m: statistics.median([_env_side(m) for _ in range(3)]) for m in modes[:4]}
    out: dict[str, Any] = {
        "train_steps_per_s": rates,
        "train_steps_per_cpu_s": cpu_rates,
        "env_steps_per_s": env_side,
    }
    for mode in modes[1:]:
        slow, cpu_slow = med["none"] / med[mode] - 1, cpu_med["none"] / cpu_med[mode] - 1
        out[f"{mode}_slower"] = slow
        out[f"{mode}_slower_cpu"] = cpu_slow
        env_text = ""
        if mode in env_side:
            env_slow = env_side["none"] / env_side[mode] - 1
            env_text = (
                f"; env side alone {100 * env_slow:+.1f} % ({env_side[mode]:.0f} vs "
                f"{env_side['none']:.0f} env-steps/s)"
            )
        print(
            f"overhead {mode}: {100 * cpu_slow:+.1f} % by CPU time ({cpu_med[mode]:.0f} vs "
            f"{cpu_med['none']:.0f} steps per CPU s), {100 * slow:+.1f} % by wall clock "
            f"({med[mode]:.0f} vs {med['none']:.0f} steps/s){env_text}"
        )
    calls = sum(p.calls for p in probes)
    steps = sum(p.steps for p in probes)
    seconds = sum(p.seconds for p in probes)
    wall_total = sum(timesteps / rate for rate in rates["shield"])
    out["tie_break_pass"] = {"calls": calls, "vec_steps": steps, "seconds": seconds}
    print(
        f"shield tie-break forward pass: on {calls} of {steps} vector steps "
        f"({100 * calls / max(steps, 1):.1f} %), {1e3 * seconds / max(calls, 1):.2f} ms each, "
        f"{100 * seconds / wall_total:.1f} % of the shield runs' wall time"
    )
    return out


def _t_ci(values: list[float]) -> str:
    from ltlsafe.stats import mean_ci

    est = mean_ci(values)
    if len(values) < 2:
        return f"{est.value:.2f}"
    return f"{est.value:.2f} [{est.low:.2f}, {est.high:.2f}]"


def _metric(summary: dict[str, Any], name: str) -> float:
    entry = summary["metrics"].get(name)
    if entry is None:
        return float("nan")
    return float(entry["rate"] if "rate" in entry else entry["mean"])


def part_learning(
    root: Path, seeds: list[int], serving_steps: int, nuclear_steps: int, episodes: int
) -> dict[str, Any]:
    from ltlsafe.train import TrainConfig, evaluate, train
    from ltlsafe.train.evaluate import write_baseline_config

    results: dict[str, Any] = {}
    columns = (
        ("served_per_episode", "served"),
        ("completion_rate", "completion"),
        ("collisions_per_episode", "collisions/ep"),
        ("episode_reward", "reward"),
    )
    for env, steps, lr, modes in (
        ("serving", serving_steps, 6e-4, ("none", "penalty", "lagrangian", "shield")),
        ("nuclear", nuclear_steps, 1e-3, ("none", "penalty", "lagrangian", "shield")),
    ):
        cols = (
            columns
            if env == "serving"
            else (
                ("steps", "steps"),
                ("completion_rate", "completion"),
                ("violations_per_episode", "violations/ep"),
                ("radiation", "radiation"),
                ("episode_reward", "reward"),
            )
        )
        rows: dict[str, dict[str, list[float]]] = {}
        sb3_rows = (
            ("none, SB3 defaults (det)", "none, SB3 defaults (stoch)") if env == "serving" else ()
        )
        for key in sb3_rows:
            rows[key] = {c: [] for c, _ in cols}
        for mode in (*modes, "random"):
            for det in (True, False):
                if mode == "random" and not det:
                    continue
                rows[f"{mode} ({'det' if det else 'stoch'})" if mode != "random" else "random"] = {
                    c: [] for c, _ in cols
                }
        for seed in seeds:
            for mode in modes:
                config = TrainConfig.from_dict(
                    {
                        "env": env,
                        "mode": mode,
                        "total_timesteps": steps,
                        "learning_rate": lr,
                        "seed": seed,
                        "progress_bar": False,
                        "tensorboard": False,
                    }
                )
                run = root / f"{env}-{mode}-s{seed}"
                start = time.perf_counter()
                train(config, run)
                took = time.perf_counter() - start
                for det in (True, False):
                    s = evaluate(run, episodes=episodes, deterministic=det)
                    key = f"{mode} ({'det' if det else 'stoch'})"
                    for c, _ in cols:
                        rows[key][c].append(_metric(s, c))
                print(f"  {env} {mode} seed {seed}: trained in {took:.0f} s", flush=True)
            if sb3_rows:
                run = root / f"{env}-sb3defaults-s{seed}"
                start = time.perf_counter()
                _sb3_defaults_run(run, env, seed, steps, lr)
                took = time.perf_counter() - start
                for det, key in zip((True, False), sb3_rows):
                    s = evaluate(run, episodes=episodes, deterministic=det)
                    for c, _ in cols:
                        rows[key][c].append(_metric(s, c))
                print(f"  {env} SB3 defaults seed {seed}: trained in {took:.0f} s", flush=True)
            base = root / f"{env}-random-s{seed}"
            write_baseline_config(TrainConfig.from_dict({"env": env, "seed": seed}), base)
            s = evaluate(base, episodes=episodes, random_policy=True)
            for c, _ in cols:
                rows["random"][c].append(_metric(s, c))
        print(
            f"\n{env}: {steps} steps, lr {lr}, seeds {seeds}, {episodes} eval episodes per run; mean over seeds [95 % t-CI across seeds]"
        )
        print("| policy | " + " | ".join(label for _, label in cols) + " |")
        print("|---" * (len(cols) + 1) + "|")
        for key, vals in rows.items():
            print(f"| {key} | " + " | ".join(_t_ci(vals[c]) for c, _ in cols) + " |")
        results[env] = rows
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--part", choices=("all", "throughput", "overhead", "learning"), default="all"
    )
    parser.add_argument(
        "--quick", action="store_true", help="tiny budgets (a smoke test, no claims)"
    )
    parser.add_argument("--json", metavar="FILE", help="also write the raw figures as JSON")
    parser.add_argument(
        "--repeats", type=int, default=0, help="interleaved repeats of the overhead part (3)"
    )
    parser.add_argument(
        "--policy",
        default=None,
        help="overhead part: the SB3 policy (e.g. MlpPolicy; default the environment's own)",
    )
    args = parser.parse_args(argv)
    _torch_one_thread()
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="bench_training_") as tmp:
        root = Path(tmp)
        if args.part in ("all", "throughput"):
            out["throughput"] = part_throughput(
                root, 16_384 if args.quick else 49_152, 1 if args.quick else 2
            )
        if args.part in ("all", "overhead"):
            out["overhead"] = part_overhead(
                root,
                8_192 if args.quick else 49_152,
                args.repeats or (1 if args.quick else 3),
                args.policy,
            )
        if args.part in ("all", "learning"):
            if args.quick:
                out["learning"] = part_learning(root, [0], 4_096, 4_096, 10)
            else:
                out["learning"] = part_learning(root, [0, 1, 2], 80_000, 100_000, 100)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
