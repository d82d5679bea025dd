"""The learners (``algo``): a tiny run of each on a toy environment, loading, and the refusals."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ltlsafe.cli import main
from ltlsafe.config import TrainConfig
from ltlsafe.errors import ConfigError
from ltlsafe.learners import ALGORITHMS, algorithm_class
from ltlsafe.rollout.model_io import load_model
from ltlsafe.rollout.venv import build_venv
from ltlsafe.train import train

#: A non-slippery FrozenLake: Discrete actions, a shield by simulation, episodes of a few steps.
LAKE = {
    "env": "gym:FrozenLake-v1",
    "env_kwargs": {"is_slippery": False},
    "labelling": "ltlsafe.envs.examples.toy_text:frozen_lake",
    "spec": "G !hole",
    "total_timesteps": 256,
    "n_envs": 4,
    "n_steps": 16,
    "batch_size": 32,
    "n_epochs": 1,
    "progress_bar": False,
    "tensorboard": False,
    "seed": 1,
}

#: What each Discrete learner needs changed from LAKE (the PPO fields it lacks at default).
DISCRETE: dict[str, dict[str, Any]] = {
    "ppo": {},
    "maskable_ppo": {},
    "a2c": {"batch_size": 512, "n_epochs": 5},
    "trpo": {"n_epochs": 5},
    "dqn": {"n_steps": 32, "n_epochs": 5, "algo_kwargs": {"learning_starts": 32}},
    "qrdqn": {"n_steps": 32, "n_epochs": 5, "algo_kwargs": {"learning_starts": 32}},
}


def lake(algo: str, **changes: Any) -> TrainConfig:
    return TrainConfig.from_dict({**LAKE, **DISCRETE[algo], "algo": algo, **changes})


@pytest.mark.parametrize("algo", sorted(DISCRETE))
def test_each_discrete_learner_trains_evaluates_verifies_and_loads(
    tmp_path: Path, algo: str
) -> None:
    run = tmp_path / algo
    result = train(lake(algo, mode="shield", shield_simulate=True), run)
    assert result.timesteps >= 256
    info = json.loads((run / "run.json").read_text())
    assert info["algo"] == algo and info["versions"]["sb3-contrib"] != "not installed"
    assert json.loads((run / "config.json").read_text())["algo"] == algo
    assert main(["evaluate", str(run), "--episodes", "3"]) == 0
    summary = json.loads((run / "eval" / "summary.json").read_text())
    assert summary["metrics"]["violations_per_episode"]["mean"] == 0.0  # shielded
    assert main(["verify", str(run)]) == 0
    model = load_model(run / "model.zip", env=build_venv(lake(algo), num_envs=1))
    assert type(model) is algorithm_class(algo)
    # The SB3 way works too: the file is the learner's own format.
    assert type(algorithm_class(algo).load(run / "model.zip", device="cpu")) is type(model)


def test_maskable_ppo_learns_from_the_shield_mask(tmp_path: Path) -> None:
    """A pre-shield: the mask is the safe set, so the post-shield never has to step in."""
    masked = train(lake("maskable_ppo", mode="shield", shield_simulate=True), tmp_path / "m")
    plain = train(lake("ppo", mode="shield", shield_simulate=True), tmp_path / "p")
    assert masked.interventions == 0 and masked.shield_failures == 0
    assert plain.interventions > 0  # the same budget unmasked does propose unsafe moves


def test_the_mask_is_the_safe_set() -> None:
    venv = build_venv(lake("maskable_ppo", mode="shield", shield_simulate=True), num_envs=2)
    venv.reset()
    masks = venv.action_masks()
    # From the start cell (0) of the 4x4 lake every move is safe (left/up stay, H is at 5).
    assert masks.shape == (2, 4) and masks.all()
    venv.step(np.array([1, 1]))  # down to cell 4: right (2) leads to the hole at 5
    assert venv.action_masks()[:, 2].tolist() == [False, False]
    assert venv.env_method("action_masks", indices=[1])[0].tolist() == [True, True, False, True]
    unshielded = build_venv(lake("maskable_ppo"), num_envs=2)  # MaskablePPO still asks
    unshielded.reset()
    assert unshielded.action_masks().all()


@pytest.mark.parametrize("algo", ["a2c", "trpo", "maskable_ppo"])
def test_the_lagrangian_runs_with_every_on_policy_learner(tmp_path: Path, algo: str) -> None:
    result = train(lake(algo, mode="lagrangian", lagrangian_lr=0.5), tmp_path / algo)
    info = json.loads((tmp_path / algo / "run.json").read_text())
    assert result.final_lambda is not None and len(info["lambda_history"]) >= 2
    assert max(info["lambda_history"]) > 0  # random moves fall in: λ grew


def test_off_policy_progress_is_one_row_per_thousand_steps(tmp_path: Path) -> None:
    train(lake("dqn", total_timesteps=2100), tmp_path / "dqn")
    rows = (tmp_path / "dqn" / "progress.csv").read_text().splitlines()[1:]
    steps = [int(row.split(",")[0]) for row in rows]
    # DQN ends a "rollout" every train_freq (4) steps of the 4 copies: 16 timesteps.
    assert len(steps) == 3 and 1000 <= steps[0] < 1016 and 2000 <= steps[1] < 2032
    assert steps[-1] >= 2100  # the steps after the last full row, written at the end


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"algo": "a2c", "n_epochs": 3}, "n_epochs: algo 'a2c' has no n_epochs"),
        ({"algo": "a2c", "clip_range": 0.1}, "clip_range: algo 'a2c'"),
        ({"algo": "trpo", "ent_coef": 0.01}, "ent_coef: algo 'trpo'"),
        ({"algo": "dqn", "gae_lambda": 0.9}, "gae_lambda: algo 'dqn'"),
        ({"algo": "sac", "n_steps": 64}, "n_steps: algo 'sac'"),
        ({"algo": "adam"}, "algo: unknown learner 'adam'; allowed: ppo, a2c"),
        ({"algo_kwargs": {"n_steps": 8}}, "algo_kwargs.n_steps: use the config key"),
        ({"algo_kwargs": {"seed": 8}}, "algo_kwargs.seed: set by ltlsafe"),
        ({"algo_kwargs": [1]}, "algo_kwargs: expected dict"),
    ],
)
def test_fields_a_learner_lacks_are_refused_by_name(changes: dict[str, Any], message: str) -> None:
    with pytest.raises(ConfigError, match=message.replace("(", r"\(")):
        TrainConfig.from_dict(changes)


def test_a2c_takes_its_fields_and_no_rollout_size_check() -> None:
    config = TrainConfig.from_dict({"algo": "a2c", "n_steps": 5, "n_envs": 4, "gae_lambda": 0.9})
    assert config.batch_size == 512  # A2C has no minibatch: PPO's size check does not apply
    with pytest.raises(ConfigError, match="batch_size"):
        TrainConfig.from_dict({"algo": "ppo", "n_steps": 5, "n_envs": 4})


@pytest.mark.parametrize(
    ("algo", "mode", "message"),
    [
        (
            "sac",
            "none",
            "'sac' acts in Box action spaces, and this environment's actions are "
            "Discrete; learners for Discrete: ppo, a2c, trpo, maskable_ppo, dqn, qrdqn",
        ),
        ("td3", "none", "'td3' acts in Box"),
        (
            "dqn",
            "lagrangian",
            "mode: 'lagrangian' has no form for algo 'dqn' .*; use algo ppo, a2c, trpo, "
            "maskable_ppo, sac, td3, or mode penalty/shield with this learner",
        ),
        ("qrdqn", "lagrangian", "mode: 'lagrangian' has no form for algo 'qrdqn'"),
    ],
)
def test_unsupported_combinations_are_one_line_errors(
    tmp_path: Path, algo: str, mode: str, message: str
) -> None:
    config = TrainConfig.from_dict(
        {**LAKE, "algo": algo, "mode": mode, "n_steps": 32, "n_epochs": 5}
    )
    with pytest.raises(ConfigError, match=message.replace("(", r"\(")) as info:
        train(config, tmp_path / "run")
    assert "\n" not in str(info.value)
    assert not (tmp_path / "run" / "model.zip").exists()


def test_an_argument_the_learner_refuses_is_a_config_error(tmp_path: Path) -> None:
    config = lake("dqn", algo_kwargs={"learning_startz": 3})
    with pytest.raises(ConfigError, match="algo_kwargs: dqn refused its arguments"):
        train(config, tmp_path / "run")


def test_off_policy_learners_take_no_checkpoints(tmp_path: Path) -> None:
    from ltlsafe.train.run import Checkpoint

    config = lake("dqn")
    short = Checkpoint(config.replace(total_timesteps=128), tmp_path / "short")
    with pytest.raises(ConfigError, match="checkpoints: only on-policy learners"):
        train(config, tmp_path / "run", checkpoints=[short])


def test_a_model_loads_by_the_algo_beside_it(tmp_path: Path) -> None:
    train(lake("a2c"), tmp_path / "run")
    assert type(load_model(tmp_path / "run" / "model.zip")).__name__ == "A2C"
    with pytest.raises(ConfigError, match="cannot be loaded as a DQN model"):
        load_model(tmp_path / "run" / "model.zip", algo="dqn")


def test_every_learner_is_in_the_table_with_a_class() -> None:
    assert {"ppo", "a2c", "sac", "td3", "dqn", "trpo", "maskable_ppo", "qrdqn", "tqc"} == set(
        ALGORITHMS
    )
    for name in ALGORITHMS:
        assert hasattr(algorithm_class(name), "load")


def test_maskable_ppo_evaluates_under_its_mask(tmp_path: Path) -> None:
    """It trained on the masked distribution; acting unmasked would evaluate another policy."""
    from ltlsafe.rollout.actors import MaskedModelActor, ModelActor, make_actor
    from ltlsafe.rollout.episodes import rollout

    config = lake("maskable_ppo", mode="shield", shield_simulate=True)
    train(config, tmp_path / "m")
    model = load_model(tmp_path / "m" / "model.zip")
    venv = build_venv(config, num_envs=40, seed=5)
    actor = make_actor(config, venv, "model", seed=0, deterministic=False, model=model)
    assert isinstance(actor, MaskedModelActor)
    _, masked = rollout(venv, actor, 40)
    assert masked["interventions"].sum() == 0  # Discrete: the mask is the safe set
    venv = build_venv(config, num_envs=40, seed=5)
    _, unmasked = rollout(venv, ModelActor(model, False), 40)
    assert unmasked["interventions"].sum() > 0  # its raw network proposes holes
    assert isinstance(make_actor(lake("ppo"), venv, "model", seed=0, model=model), ModelActor)
