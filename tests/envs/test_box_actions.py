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
from ltlsafe.errors import ActionError, ConfigError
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


def test_validation_picks_a_number_of_bins_on_pendulum(tmp_path: Path, capsys: Any) -> None:
    """Pendulum's observation (cos θ, sin θ, θ̇) is continuous: the default ``exact`` chain
    restates the sample and says so, and ``--validate`` scores ``bins:N`` candidates."""
    run = tmp_path / "run"
    train(pendulum(total_timesteps=2048, n_steps=256, batch_size=128, n_epochs=2), run)
    assert main(["evaluate", str(run), "--episodes", "10"]) == 0
    capsys.readouterr()
    assert main(["verify", str(run), "--validate", "40", "--no-intervals"]) == 0
    out = capsys.readouterr().out
    assert "trajectory DTMC (exact)" in out and "the observations are continuous" in out
    saved = json.loads((run / "verify.json").read_text())
    assert saved["trajectory"]["dtmc"]["continuous_observations"] is True
    block = saved["validation"]
    assert block["continuous_observations"] is True
    scored = {k for k, c in block["chains"].items() if "score" in c}
    assert {"bins:2", "bins:5:obs", "bins:8:obs+labels"} <= scored
    best = block["best"]
    assert best is not None and block["chains"][best]["visited_once_fraction"] < 0.5
    assert f"best: {best} (" in out
    bins = [k for k in scored if k.startswith("bins:")]
    assert any(block["chains"][k]["visited_once_fraction"] < 0.5 for k in bins)
    # --smc and a bins abstraction run on it unchanged.
    args = ["verify", str(run), "--abstraction", "bins:5:obs+labels", "--smc", "--epsilon", "0.2"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "trajectory DTMC (bins:5:obs+labels)" in out and "SMC: epsilon 0.2" in out
    saved = json.loads((run / "verify.json").read_text())
    assert saved["smc"]["estimates"]["no_violation"]["episodes"] >= 40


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


def torque_seen(obs: Any, action: Any, info: Any) -> dict[str, Any]:
    """Pendulum's labels, and ``torque``: the action the environment received."""
    from ltlsafe.envs.examples.continuous import pendulum as labels

    return {**labels(obs, action, info), "torque": float(np.asarray(action).reshape(-1)[0])}


def test_actions_outside_the_bounds_are_clipped_as_sb3_clips_them() -> None:
    from ltlsafe.rollout.episodes import rollout

    venv = build_venv(pendulum(labelling=f"{__name__}:torque_seen"), num_envs=2)
    far = np.array([[5.0], [-7.5]], dtype=np.float32)  # bounds [-2, 2]
    df, _ = rollout(venv, lambda obs: far[: len(obs)], 2)
    by_copy = df.groupby("episode")["action_0"].unique()
    assert by_copy[0].tolist() == [2.0] and by_copy[1].tolist() == [-2.0]
    assert (df["label:torque"] == df["action_0"]).all()  # the stored action is the executed one


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_a_non_finite_action_from_the_policy_is_one_line_error_naming_the_step(bad: float) -> None:
    from ltlsafe.rollout.episodes import rollout

    venv = build_venv(pendulum(), num_envs=2)
    calls = {"n": 0}

    def actor(obs: np.ndarray) -> np.ndarray:
        calls["n"] += 1
        out = np.zeros((len(obs), 1), dtype=np.float32)
        if calls["n"] == 3:
            out[1, 0] = bad
        return out

    with pytest.raises(ActionError) as caught:
        rollout(venv, actor, 2)
    message = str(caught.value)
    assert "\n" not in message
    assert message.startswith(f"the policy gave the action [{bad}], with NaN or infinite values")
    assert "(copy 1, step 3 of its episode)" in message and "learning_rate" in message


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


def test_the_trajectory_width_counts_one_column_per_box_action_entry() -> None:
    from ltlsafe.limits import BOOKKEEPING_COLUMNS
    from ltlsafe.rollout.episodes import trajectory_width

    # Pendulum: 3 observation numbers, 1 torque, the labels fast and upright.
    assert trajectory_width(pendulum()) == (200, 3 + 1 + 2 + BOOKKEEPING_COLUMNS)
