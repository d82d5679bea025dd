"""Exact models of Gymnasium toy-text environments: reading ``P`` and building induced chains.

Run::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_models.py --repeat 5

For FrozenLake 8x8 (``FrozenLake8x8-v1``: slippery, step limit 200) and Taxi (step limit 200) it times, best of
``--repeat``: reading the model from ``env.unwrapped.P`` (labels from the example labelling
hook for FrozenLake, none for Taxi), and building the induced DTMC with the step counter
under a uniform random policy (every action with probability 1/A; the largest chain a policy
can induce) and under a deterministic one (always action 1); the untimed chain under the
uniform policy is shown beside for the counter's cost. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

CASES = {
    "FrozenLake 8x8": (
        "FrozenLake8x8-v1",
        {"labelling": "ltlsafe.envs.examples.toy_text:frozen_lake"},
    ),
    "Taxi": ("Taxi-v4", {}),
}


def best(fn: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    """Smallest wall time of ``repeat`` calls, and the last result."""
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main() -> None:
    """Time every case and print the table."""
    from ltlsafe.envs.explicit_model import ExplicitTransitionModel
    from ltlsafe.envs.generic.models import gym_model
    from ltlsafe.verify.build.induced import build_induced_dtmc

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    print(
        "| environment | model (S × A × K) | read P | policy | chain | states | transitions | build |"
    )
    print("|---|---|---:|---|---|---:|---:|---:|")
    for name, (env_id, options) in CASES.items():
        read, made = best(lambda: gym_model(env_id, options), args.repeat)  # noqa: B023
        model = ExplicitTransitionModel(made)
        n_act = made.n_actions

        def uniform(obs: np.ndarray, n: int = n_act) -> np.ndarray:
            return np.full((len(obs), n), 1.0 / n)

        def one(obs: np.ndarray) -> np.ndarray:
            return np.ones((len(obs), 1), dtype=np.int64)

        shape = "×".join(str(v) for v in made.probs.shape)
        runs = [("uniform", model, uniform), ("action 1", model, one)]
        runs.append(("uniform", model.untimed(), uniform))
        for policy, m, fn in runs:
            seconds, result = best(lambda: build_induced_dtmc(m, fn), args.repeat)  # noqa: B023
            kind = f"step counter (H = {m.horizon})" if m.horizon else "untimed"
            print(
                f"| {name} | {shape} | {read * 1e3:.1f} ms | {policy} | {kind} | "
                f"{result.info['states']:,} | {result.info['transitions']:,} | "
                f"{seconds * 1e3:.1f} ms |"
            )


if __name__ == "__main__":
    main()
