"""Env-steps per second: batched cores at N = 1, 64, 1024 vs the single gymnasium.Env loop.

Run: ``OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_envs.py [--seconds 1.5]``

For each environment (Serving Robots; Nuclear Plant when ``ltlsafe.envs.nuclear.core``
imports) it measures, in the same run:

* the single ``gymnasium.make(id)`` env stepped in a Python loop (reset on episode end),
* the batched core at N = 1, 64, 1024 (``step`` + ``reset_where`` of finished copies),
* ``predict_labels`` on all joint actions (the shield's hook) for one state and for 64,
* the shield's first check, ``predict_labels`` of one candidate per copy at N = 32, against
  a ``step`` of the same core (and, for Serving Robots, against the general many-candidate
  path forced for one candidate, as it ran before the one-candidate path existed),

and prints steps/s and the ratio of each core row to the single-env loop. Actions are
pre-generated so the timing is the environment's, not the sampler's. Each figure is the
best of many short windows (≈ 0.05–0.3 s) within ``--seconds``, because the machines are
shared and a mean would mostly measure the other jobs.
"""

from __future__ import annotations

import argparse
import copy
import importlib
import itertools
import os
import time
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402

import ltlsafe.envs  # noqa: E402

ENVS = [
    ("ServingRobots", ltlsafe.envs.SERVING_ID, "ltlsafe.envs.serving.core", "ServingRobotsCore"),
    ("NuclearPlant", ltlsafe.envs.NUCLEAR_ID, "ltlsafe.envs.nuclear.core", "NuclearPlantCore"),
]


def _best_rate(run_window: Any, seconds: float) -> float:
    """Best steps/s over short windows: robust to other jobs sharing the CPU."""
    best = 0.0
    deadline = time.perf_counter() + seconds
    while time.perf_counter() < deadline:
        start = time.perf_counter()
        steps = run_window()
        best = max(best, steps / (time.perf_counter() - start))
    return best


def bench_single(env_id: str, seconds: float) -> float:
    env = gymnasium.make(env_id)
    env.reset(seed=0)
    nvec = np.asarray(env.action_space.nvec)  # type: ignore[attr-defined]
    acts = np.random.default_rng(0).integers(0, nvec, size=(256, len(nvec)))

    def window() -> int:
        for a in acts:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        return len(acts)

    return _best_rate(window, seconds)


def bench_core(core_cls: Any, n: int, seconds: float) -> float:
    core = core_cls(n)
    core.reset(seed=0)
    nvec = np.asarray(core.single_action_space.nvec)
    calls = max(16, 256 // n)  # windows about as long as the single-env one
    acts = np.random.default_rng(0).integers(0, nvec, size=(calls, n, len(nvec)))

    def window() -> int:
        for a in acts:
            out = core.step(a)
            done = out[2] | out[3]
            if done.any():
                core.reset_where(done)
        return calls * n

    return _best_rate(window, seconds)


def bench_predict(core_cls: Any, n: int, seconds: float) -> tuple[int, float]:
    core = core_cls(n)
    core.reset(seed=0)
    nvec = [int(v) for v in core.single_action_space.nvec]
    joint = np.array(list(itertools.product(*[range(v) for v in nvec])))
    cand = np.broadcast_to(joint, (n, *joint.shape))

    def window() -> int:
        core.predict_labels(cand)
        return 1

    return len(joint), 1e6 / _best_rate(window, seconds)


def bench_predict_one(core_cls: Any, module: Any, n: int, seconds: float) -> dict[str, float]:
    """µs per call: ``step``, ``predict_labels`` of ``(N, 1, R)``, and the forced general path."""
    core = core_cls(n)
    core.reset(seed=0)
    nvec = np.asarray(core.single_action_space.nvec)
    acts = np.random.default_rng(1).integers(0, nvec, size=(32, n, len(nvec)))
    for a in acts[:8]:  # leave the start states
        core.step(a)

    def predict() -> int:
        for a in acts:
            core.predict_labels(a[:, None, :])
        return len(acts)

    stepper = copy.deepcopy(core)

    def step() -> int:
        for a in acts:
            out = stepper.step(a)
            done = out[2] | out[3]
            if done.any():
                stepper.reset_where(done)
        return len(acts)

    out = {
        "step": 1e6 / _best_rate(step, seconds),
        "predict one": 1e6 / _best_rate(predict, seconds),
    }
    if hasattr(module, "_DIRECT_CANDIDATES"):
        saved = module._DIRECT_CANDIDATES
        module._DIRECT_CANDIDATES = 0  # the many-candidate path, as before
        try:
            out["general path"] = 1e6 / _best_rate(predict, seconds)
        finally:
            module._DIRECT_CANDIDATES = saved
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.5, help="time per measurement")
    args = parser.parse_args()
    print(f"numpy {np.__version__}, gymnasium {gymnasium.__version__}, {args.seconds:g} s per row")
    for name, env_id, module, cls_name in ENVS:
        try:
            core_cls = getattr(importlib.import_module(module), cls_name)
            gymnasium.make(env_id).close()
        except (ImportError, AttributeError, gymnasium.error.Error) as exc:
            print(f"\n{name}: skipped ({type(exc).__name__}: {exc})")
            continue
        single = bench_single(env_id, args.seconds)
        print(f"\n{name}")
        print(f"  {'implementation':<36}{'env-steps/s':>14}{'vs single':>11}")
        print(f"  {'gymnasium.make(id), Python loop':<36}{single:>14,.0f}{1.0:>10.1f}x")
        for n in (1, 64, 1024):
            rate = bench_core(core_cls, n, args.seconds)
            print(f"  {f'batched core, N={n}':<36}{rate:>14,.0f}{rate / single:>10.1f}x")
        for n in (1, 64):
            k, micros = bench_predict(core_cls, n, args.seconds)
            print(f"  predict_labels, N={n} x {k} joint actions: {micros:,.0f} us/call")
        one = bench_predict_one(core_cls, importlib.import_module(module), 32, args.seconds)
        text = ", ".join(f"{k} {v:,.0f} us" for k, v in one.items())
        print(f"  shield's first check, N=32, one candidate per copy: {text}")


if __name__ == "__main__":
    main()
