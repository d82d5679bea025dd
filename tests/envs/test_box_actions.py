"""Box (continuous) actions on the generic path: Pendulum and MuJoCo's HalfCheetah."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from ltlsafe.cli import main
from ltlsafe.config import TrainConfig
from ltlsafe.envs.examples.continuous import CHEETAH_FAST
from ltlsafe.errors import ConfigError
from ltlsafe.rollout.venv import build_venv
from ltlsafe.rundir.trajectories import (
    TrajectoryError,
    normalize_trajectories,
    read_trajectories,
    validate_trajectories,
)
from ltlsafe.train import train

HOOKS = "ltlsafe.envs.examples.continuous"
PENDULUM = {
    "env": "gym:Pendulum-v1",
    "labelling": f"{HOOKS}:pendulum",
    "spec": "G !fast",
    "total_timesteps": 256,
    "n_envs": 2,
    "n_steps": 64,
    "batch_size": 64,
    "progress_bar": False,
    "tensorboard": False,
    "seed": 2,
}


def pendulum(**changes: Any) -> TrainConfig:
    return TrainConfig.from_dict({**PENDULUM, **changes})


def _trajectories(run: Path) -> pd.DataFrame:
    df, _ = read_trajectories(run / "eval" / "trajectories.parquet")
    validate_trajectories(df)
    return df


@pytest.mark.parametrize("mode", ["none", "penalty", "lagrangian"])
def test_ppo_trains_evaluates_and_verifies_on_pendulum(tmp_path: Path, mode: str) -> None:
    run = tmp_path / "run"
    train(pendulum(mode=mode), run)
    assert main(["evaluate", str(run), "--episodes", "2"]) == 0
    df = _trajectories(run)
    assert df["action_0"].dtype == np.float32 and "action_1" not in df
    assert df["action_0"].between(-2.0, 2.0).all()  # SB3 clips PPO's Gaussian to the bounds
    assert len(df) == 400  # Pendulum's 200-step limit, two episodes
    assert main(["verify", str(run)]) == 0  # the default abstraction on continuous obs
    first = df["action_0"].to_numpy()
    assert main(["evaluate", str(run), "--episodes", "2"]) == 0
    # Greedy evaluation is the policy's mean action: the same episodes again.
    assert np.array_equal(_trajectories(run)["action_0"].to_numpy(), first)


@pytest.mark.parametrize("algo", ["sac", "td3", "tqc"])
def test_off_policy_continuous_learners_train_on_pendulum(tmp_path: Path, algo: str) -> None:
    config = pendulum(algo=algo, mode="penalty", n_steps=32, algo_kwargs={"learning_starts": 64})
    run = tmp_path / algo
    result = train(config, run)
    assert result.timesteps >= 256
    assert main(["evaluate", str(run), "--episodes", "1"]) == 0
    assert _trajectories(run)["action_0"].between(-2.0, 2.0).all()
    assert json.loads((run / "run.json").read_text())["algo"] == algo


def test_a_random_policy_acts_within_the_bounds(tmp_path: Path) -> None:
    from ltlsafe.rollout.actors import make_actor
    from ltlsafe.rollout.episodes import rollout

    config = pendulum()
    venv = build_venv(config, num_envs=2)
    actor = make_actor(config, venv, "random", seed=0)
    df, per_episode = rollout(venv, actor, 2)
    assert df["action_0"].dtype == np.float32 and df["action_0"].between(-2, 2).all()
    assert df["action_0"].std() > 0.5  # uniform on [-2, 2]
    assert per_episode["length"].tolist() == [200, 200]


@pytest.mark.parametrize("algo", ["dqn", "qrdqn", "maskable_ppo"])
def test_discrete_only_learners_are_refused_on_box(tmp_path: Path, algo: str) -> None:
    config = pendulum(algo=algo, n_steps=32 if algo != "maskable_ppo" else 64)
    with pytest.raises(ConfigError, match=f"'{algo}' acts in .*learners for Box: ppo, a2c"):
        train(config, tmp_path / algo)


def test_half_cheetah_labels_its_speed_and_stores_six_float_actions(tmp_path: Path) -> None:
    pytest.importorskip("mujoco")
    run = tmp_path / "cheetah"
    config = TrainConfig.from_dict(
        {
            **PENDULUM,
            "env": "gym:HalfCheetah-v5",
            "env_kwargs": {"max_episode_steps": 50},
            "labelling": f"{HOOKS}:half_cheetah",
            "mode": "lagrangian",
        }
    )
    train(config, run)
    assert main(["evaluate", str(run), "--episodes", "2"]) == 0
    df = _trajectories(run)
    actions = [f"action_{j}" for j in range(6)]
    assert all(df[c].dtype == np.float32 for c in actions) and "action_6" not in df
    assert df[actions].abs().max().max() <= 1.0
    assert (df["label:fast"] == (df["label:x_velocity"] > CHEETAH_FAST)).all()
    assert df["obs_16"].dtype == np.float32 and "obs_17" not in df  # 17 numbers, flattened
    assert main(["verify", str(run)]) == 0


def test_the_schema_keeps_float_actions_float_and_discrete_ones_int16() -> None:
    base = {
        "episode": np.zeros(2, np.int32),
        "t": np.arange(2, dtype=np.int32),
        "obs_0": np.zeros(2, np.float32),
    }
    rest = {
        "reward": np.zeros(2),
        "env_reward": np.zeros(2),
        "cost": np.zeros(2, np.float32),
        "verdict": np.zeros(2, np.int8),
        "terminated": np.array([False, True]),
        "truncated": np.zeros(2, bool),
        "intervened": np.zeros(2, bool),
    }
    box = pd.DataFrame({**base, "action_0": [0.25, -1.5], "action_1": [1e5, 0.0], **rest})
    out = normalize_trajectories(box)
    assert out["action_0"].dtype == np.float32 and out["action_1"].tolist() == [1e5, 0.0]
    discrete = pd.DataFrame({**base, "action_0": np.array([1, 2], np.int64), **rest})
    assert normalize_trajectories(discrete)["action_0"].dtype == np.int16
    mixed = pd.DataFrame({**base, "action_0": [1, 2], "action_1": [0.5, 0.5], **rest})
    with pytest.raises(TrajectoryError, match="action_1"):
        validate_trajectories(mixed)
