"""A third environment, registered from here, runs train → evaluate → verify unchanged.

The generic layers (safety, train, verify) read an environment's :class:`EnvProfile` and
name no environment; this file proves it by registering a corridor that the library has
never heard of (its batched core, its exact model and its profile all live here) and
running the whole pipeline on it through the command line, the exact induced chain
included.

The corridor: positions ``0 … LENGTH``, starting at ``START``; action 1 moves right, 0 moves
left (clipped at 0); a move fails (the agent stays) with probability ``SLIP``; reaching
``LENGTH`` ends the episode. ``hazard`` holds on position ``HAZARD`` (the pit behind the
start); each step uses ``fuel`` 0.5 (an extra).
"""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from gymnasium import spaces

from ltlsafe.cli import main
from ltlsafe.envs.profile import DefaultProperty, EnvProfile, get_profile, register_profile

LENGTH, START, HAZARD, SLIP, FUEL = 4, 1, 0, 0.25, 0.5


class CorridorCore:
    """The batched core: ``N`` corridors (the ``ltlsafe.envs`` core contract)."""

    label_names = ("hazard", "at_end")
    extra_names = ("fuel",)

    def __init__(self, num_envs: int, max_steps: int = 30) -> None:
        self.num_envs = num_envs
        self.max_steps = max_steps
        self.single_observation_space = spaces.Box(0.0, float(LENGTH), (1,), np.float32)
        self.single_action_space = spaces.MultiDiscrete([2])
        self.pos = np.zeros(num_envs, dtype=np.int64)
        self.t = np.zeros(num_envs, dtype=np.int64)
        self.rng = np.random.default_rng(0)

    def _obs(self) -> np.ndarray:
        return self.pos[:, None].astype(np.float32)

    def reset(self, seed: Any = None) -> np.ndarray:
        first = seed[0] if isinstance(seed, (list, tuple)) else seed
        self.rng = np.random.default_rng(first)
        self.pos[:] = START
        self.t[:] = 0
        return self._obs()

    def reset_where(self, mask: np.ndarray) -> np.ndarray:
        self.pos[mask] = START
        self.t[mask] = 0
        return self._obs()

    def step(self, actions: np.ndarray) -> tuple[Any, ...]:
        moved = self.rng.random(self.num_envs) >= SLIP
        step = np.where(np.asarray(actions).reshape(-1) == 1, 1, -1)
        self.pos = np.where(moved, np.clip(self.pos + step, 0, LENGTH), self.pos)
        self.t += 1
        terminated = self.pos == LENGTH
        truncated = (self.t >= self.max_steps) & ~terminated
        labels = {"hazard": self.pos == HAZARD, "at_end": terminated}
        reward = terminated.astype(np.float64) - 0.01
        return (
            self._obs(),
            reward,
            terminated,
            truncated,
            labels,
            {"fuel": np.full(self.num_envs, FUEL)},
        )

    def predict_labels(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        # The shield's hook: the worst case over the slip outcome (staying or moving).
        step = np.where(np.asarray(actions)[..., 0] == 1, 1, -1)
        moved = np.clip(self.pos[:, None] + step, 0, LENGTH)
        stay = np.broadcast_to(self.pos[:, None], moved.shape)
        return {"hazard": (moved == HAZARD) | (stay == HAZARD), "at_end": moved == LENGTH}


class CorridorModel:
    """The exact model (the induced-DTMC contract of ``ltlsafe.verify.build.induced``)."""

    actions = [(0,), (1,)]
    n_index = LENGTH + 1

    def __init__(self, max_steps: int = 30) -> None:
        self.max_steps = max_steps

    def initial_batch(self) -> tuple[np.ndarray, np.ndarray]:
        return np.ones(1), np.full((1, 1), START, dtype=np.int64)

    def is_terminal_batch(self, states: np.ndarray) -> np.ndarray:
        return states[:, 0] == LENGTH

    def successors_batch(self, states: np.ndarray, actions: np.ndarray) -> Any:
        pos = states[:, 0]
        moved = np.clip(pos + np.where(actions[:, 0] == 1, 1, -1), 0, LENGTH)
        nxt = np.stack([moved, pos], axis=1)  # (B, 2 outcomes)
        probs = np.tile([1.0 - SLIP, SLIP], (len(pos), 1))
        labels = {"hazard": nxt == HAZARD, "at_end": nxt == LENGTH}
        return SimpleNamespace(
            probs=probs,
            next_states=nxt[:, :, None],
            labels=labels,
            extras={"fuel": np.full(nxt.shape, FUEL)},
        )

    def observation_batch(self, states: np.ndarray) -> np.ndarray:
        return states.astype(np.float32)

    def encode(self, states: np.ndarray) -> np.ndarray:
        return np.asarray(states, dtype=np.int64).reshape(-1, 1)[:, 0]


CORRIDOR = EnvProfile(
    name="corridor",
    gym_id="tests/Corridor-v0",
    core=f"{__name__}:CorridorCore",
    default_spec="G !hazard",
    penalty_coef=0.5,
    safety_labels=("hazard",),
    rewards={"fuel": "fuel", "hazards": "label:hazard"},
    properties=(
        DefaultProperty("steps", 'R{"steps"}=? [F $end]'),
        DefaultProperty("fuel", 'R{"fuel"}=? [F $end]'),
        DefaultProperty("no_hazard", 'P=? [G !"hazard"]'),
        DefaultProperty("done_within_k", 'P=? [F<=$horizon "done"]'),
        # What a step-limited episode measures, on a chain without a step limit (induced).
        DefaultProperty("steps_k", 'R{"steps"}=? [C<=$horizon]'),
        DefaultProperty("no_hazard_k", 'P=? [G<=$horizon !"hazard"]'),
    ),
    summary_metrics={"fuel_per_episode": "fuel", "hazards_per_episode": "label:hazard"},
    model=f"{__name__}:CorridorModel",
    default_horizon=30,
)


@pytest.fixture(autouse=True)
def corridor() -> EnvProfile:
    return register_profile(CORRIDOR)


def test_the_profile_is_found_by_name_and_id() -> None:
    assert get_profile("corridor") is CORRIDOR and get_profile("tests/Corridor-v0") is CORRIDOR
    assert CORRIDOR.make_core(3).num_envs == 3


@pytest.mark.parametrize("mode", ["none", "penalty", "shield"])
def test_train_evaluate_verify_on_a_third_environment(tmp_path: Path, mode: str) -> None:
    run = tmp_path / mode
    sets = [
        "env=corridor",
        f"mode={mode}",
        "total_timesteps=512",
        "n_envs=8",
        "n_steps=32",
        "batch_size=128",
        "n_epochs=1",
        "progress_bar=false",
        "tensorboard=false",
    ]
    assert main(["train", "--out", str(run), *(a for s in sets for a in ("--set", s))]) == 0
    assert main(["evaluate", str(run), "--episodes", "200", "--stochastic"]) == 0
    summary = json.loads((run / "eval" / "summary.json").read_text())
    metrics = summary["metrics"]
    assert metrics["fuel_per_episode"]["mean"] == pytest.approx(FUEL * metrics["steps"]["mean"])
    if mode == "shield":  # the pit is never entered: the worst case over slips is avoided
        assert metrics["hazards_per_episode"]["mean"] == 0.0
    assert metrics["violations_per_episode"]["mean"] == pytest.approx(
        metrics["hazards_per_episode"]["mean"]
    )

    induced = [] if mode == "shield" else ["--induced", "--stochastic"]
    assert main(["verify", str(run), "--backend", "builtin", *induced]) == 0
    report = json.loads((run / "verify.json").read_text())
    assert list(report["properties"]) == [
        "steps",
        "fuel",
        "no_hazard",
        "done_within_k",
        "steps_k",
        "no_hazard_k",
        "spec",
    ]
    results = report["results"]
    # flow conservation: the trajectory DTMC's expected totals are the sample means
    for name in ("steps", "fuel"):
        assert results[name]["trajectory"]["builtin"] == pytest.approx(results[name]["mc"]["value"])
    assert results["no_hazard"]["mc"]["method"] == "wilson"
    if induced:
        # the exact chain of the stochastic policy lies within the Monte Carlo interval
        for name in ("steps_k", "no_hazard_k", "done_within_k"):
            exact, mc = results[name]["induced"]["builtin"], results[name]["mc"]
            assert mc["low"] <= exact <= mc["high"], (name, exact, mc)
