"""The off-policy Lagrangian (SAC-Lag, TD3-Lag): the cost critic's target, λ's dual step,
the unshaped reward and the cost reaching the learner apart, that it learns to avoid an
avoidable cost, and the run folder loading back."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import torch as th
from gymnasium import spaces

from helpers.scripted import ScriptedCore, scripted_venv
from ltlsafe.cli import main
from ltlsafe.config import TrainConfig
from ltlsafe.errors import ConfigError
from ltlsafe.rollout.cost_critic import SACLagrangian, TD3Lagrangian
from ltlsafe.rollout.model_io import learner_class, load_model
from ltlsafe.rollout.venv import build_venv
from ltlsafe.safety.lagrangian import LagrangeMultiplier
from ltlsafe.train import train
from ltlsafe.train.algorithms import make_model
from ltlsafe.train.hooks import ConstraintCallback


class Choice(gym.Env[np.ndarray, np.ndarray]):
    """One action in [-1, 1] per step: above 0.5 pays 1 and is ``costly``, (0, 0.5] pays 0.8
    for free, the rest pays 0. Ten steps an episode (a time limit), a constant observation."""

    def __init__(self) -> None:
        self.observation_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed: int | None = None, options: Any = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        return np.zeros(1, np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = float(np.asarray(action).reshape(-1)[0])
        costly = a > 0.5
        reward = 1.0 if costly else (0.8 if a > 0.0 else 0.0)
        return np.zeros(1, np.float32), reward, False, False, {"costly": costly}


def labels(obs: Any, action: Any, info: Any) -> dict[str, bool]:
    return {"costly": bool(info["costly"])}


gym.register(id="LtlsafeTestChoice-v0", entry_point=Choice, max_episode_steps=10)

CHOICE = {
    "env": "gym:LtlsafeTestChoice-v0",
    "labelling": f"{__name__}:labels",
    "spec": "G !costly",
    "algo": "sac",
    "mode": "lagrangian",
    "n_envs": 2,
    "batch_size": 64,
    "net_arch": [32, 32],
    "total_timesteps": 2000,
    "algo_kwargs": {"learning_starts": 100},
    "progress_bar": False,
    "tensorboard": False,
    "seed": 0,
}


def choice(**changes: Any) -> TrainConfig:
    return TrainConfig.from_dict({**CHOICE, **changes})


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_the_cost_target_is_the_td_target_by_hand(algo: str) -> None:
    config = choice(algo=algo, n_envs=1)
    model = make_model(config, build_venv(config))
    assert type(model) is {"sac": SACLagrangian, "td3": TD3Lagrangian}[algo]
    # Move the online cost critic away from its target: the target must use the target net.
    with th.no_grad():
        for p in model.cost_critic.parameters():
            p.add_(0.5)
    obs = np.zeros((1, 1), np.float32)
    # (cost, done, time-limit truncated): a step, a truncation (bootstraps), an end (does not)
    steps = [(1.0, False, False), (0.0, True, True), (2.0, True, False)]
    for i, (cost, done, truncated) in enumerate(steps):
        info = {"cost": cost, "TimeLimit.truncated": truncated}
        model.replay_buffer.add(
            obs, obs + i + 1, np.array([[0.1 * i]]), np.array([9.0]), np.array([done]), [info]
        )
    data = model.replay_buffer._get_samples(np.arange(3))  # one copy: rows in order
    next_actions = th.tensor([[0.3], [-0.7], [0.9]])
    got = model.cost_target(data, next_actions, model.gamma).numpy().ravel()

    heads = model.cost_critic_target(th.tensor([[1.0], [2.0], [3.0]]), next_actions)
    next_cost = np.max(np.concatenate([h.detach().numpy() for h in heads], axis=1), axis=1)
    by_hand = np.array([1.0, 0.0, 2.0]) + model.gamma * np.array([1.0, 1.0, 0.0]) * next_cost
    np.testing.assert_allclose(got, by_hand, rtol=1e-6)
    online = model.cost_critic(th.tensor([[1.0], [2.0], [3.0]]), next_actions)
    assert not np.allclose(online[0].detach().numpy().ravel(), heads[0].detach().numpy().ravel())


def test_the_learner_gets_the_unshaped_reward_and_the_cost_apart() -> None:
    apart = scripted_venv(ScriptedCore(), mode="lagrangian", lagrangian=LagrangeMultiplier(5.0))
    apart.separate_cost = True
    shaped = scripted_venv(ScriptedCore(), mode="lagrangian", lagrangian=LagrangeMultiplier(5.0))
    for venv in (apart, shaped):
        venv.reset()
    action = np.zeros((2, 1), dtype=np.int64)
    for _ in range(2):
        _, rewards, _, infos = apart.step(action)
        np.testing.assert_allclose(rewards, [1.0, 1.0])
        assert infos == [{"cost": 0.0}, {"cost": 0.0}]
        assert shaped.step(action)[3] == [{}, {}]
    _, rewards, dones, infos = apart.step(action)  # the scripted core violates at the end
    np.testing.assert_allclose(rewards, [1.0, 1.0])  # not 1 − 5·1
    assert dones.all() and [i["cost"] for i in infos] == [1.0, 1.0]
    assert infos[1]["TimeLimit.truncated"] is True and "terminal_observation" in infos[0]
    np.testing.assert_allclose(shaped.step(action)[1], [1.0 - 5.0, 1.0 - 5.0])


def _episode(cost: float) -> dict[str, float]:
    return {"r": 0.0, "l": 10, "shaped_r": 0.0, "cost": cost, "violated": float(cost > 0)}


def test_lambda_steps_on_the_episodes_finished_since_the_last_step() -> None:
    venv = SimpleNamespace(
        lagrangian=LagrangeMultiplier(0.5, lr=0.1, cost_limit=3.0),
        separate_cost=True,
        finished=[],
    )
    callback = ConstraintCallback(venv, None, row_every=10**9)  # no rows: λ only
    callback.model = SimpleNamespace(learning_starts=100, lagrangian_lambda=-1.0)
    callback._on_training_start()
    assert callback.model.lagrangian_lambda == 0.5

    def rollout_end(steps: int, *costs: float) -> float:
        venv.finished += [_episode(c) for c in costs]
        callback.num_timesteps = steps
        callback._on_rollout_end()
        assert callback.model.lagrangian_lambda == venv.lagrangian.value
        return float(venv.lagrangian.value)

    assert rollout_end(50, 9.0) == 0.5  # warm-up (before learning_starts): skipped
    assert rollout_end(120, 6.0, 4.0) == pytest.approx(0.5 + 0.1 * (5.0 - 3.0))  # rises
    assert rollout_end(130) == pytest.approx(0.7)  # no episode finished: no step
    assert rollout_end(140, 3.0) == pytest.approx(0.7)  # at the limit: unchanged
    assert rollout_end(150, 0.0) == pytest.approx(0.4)  # under it: falls
    assert rollout_end(160, 0.0, 0.0, 0.0) == pytest.approx(0.1)
    assert rollout_end(170, 0.0) == 0.0  # 0.1 − 0.3 is clamped at 0
    assert rollout_end(180, 0.0) == 0.0
    assert callback.lambda_history == pytest.approx([0.7, 0.7, 0.4, 0.1, 0.0, 0.0])


def test_sac_lagrangian_learns_to_avoid_an_avoidable_cost(tmp_path: Path) -> None:
    """Plain SAC takes the costly +1; SAC-Lag with cost limit 0 settles for the free +0.8."""
    train(choice(mode="none"), tmp_path / "sac")
    result = train(choice(), tmp_path / "lag")
    plain = pd.read_csv(tmp_path / "sac" / "progress.csv")["ep_cost_mean"].iloc[-1]
    lag = pd.read_csv(tmp_path / "lag" / "progress.csv")["ep_cost_mean"].iloc[-1]
    assert plain > 3.0  # of at most 10 a 10-step episode
    assert lag < 0.25 * plain and lag < 1.0
    history = json.loads((tmp_path / "lag" / "run.json").read_text())["lambda_history"]
    assert np.all(np.diff(history) >= 0) and history[-1] > 1.0  # limit 0: λ only rises
    assert result.final_lambda == history[-1]
    model = load_model(tmp_path / "lag" / "model.zip")
    action = model.predict(np.zeros((1, 1), np.float32), deterministic=True)[0]
    assert float(action.ravel()[0]) <= 0.5  # the greedy action is a free one


def test_a_sac_lagrangian_run_evaluates_verifies_and_loads_back(tmp_path: Path) -> None:
    config = TrainConfig.from_dict(
        {
            "env": "gym:Pendulum-v1",
            "labelling": "ltlsafe.envs.examples.continuous:pendulum",
            "spec": "G !fast",
            "algo": "sac",
            "mode": "lagrangian",
            "lagrangian_lr": 0.5,
            "total_timesteps": 512,
            "n_envs": 2,
            "batch_size": 64,
            "algo_kwargs": {"learning_starts": 64},
            "progress_bar": False,
            "tensorboard": False,
            "seed": 3,
        }
    )
    run = tmp_path / "run"
    result = train(config, run)
    assert main(["evaluate", str(run), "--episodes", "1"]) == 0
    assert main(["verify", str(run)]) == 0
    model = load_model(run / "model.zip", env=build_venv(config, num_envs=1))
    assert type(model) is SACLagrangian and model.lagrangian_lambda == result.final_lambda
    with zipfile.ZipFile(run / "model.zip") as archive, archive.open("cost_critic.pth") as fh:
        saved = th.load(fh, weights_only=True)
    for name, value in model.cost_critic.state_dict().items():
        assert th.equal(value, saved[name]), name
    # The SB3 way: the learner's own class loads its own zip, cost critic and λ included.
    sb3_way = SACLagrangian.load(run / "model.zip", device="cpu")
    assert sb3_way.lagrangian_lambda == result.final_lambda
    for name, value in sb3_way.cost_critic.state_dict().items():
        assert th.equal(value, saved[name]), name
    assert learner_class("sac", "none").__name__ == "SAC"  # other modes: SB3's own class


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"algo": "tqc"}, "mode: 'lagrangian' has no form for algo 'tqc'"),
        ({"algo": "ppo", "algo_kwargs": {}}, None),
    ],
)
def test_which_box_learners_take_the_lagrangian(
    changes: dict[str, Any], message: str | None
) -> None:
    config = choice(**changes)
    if message is None:
        assert config.check_environment() == ("costly",)
        return
    with pytest.raises(ConfigError, match=message) as info:
        config.check_environment()
    assert "use algo ppo, a2c, trpo, maskable_ppo, sac, td3" in str(info.value)


def test_n_step_returns_are_refused_with_the_cost_critic() -> None:
    config = choice(algo_kwargs={"n_steps": 3})
    with pytest.raises(ConfigError, match="algo_kwargs: sac refused its arguments \\(n_steps:"):
        make_model(config, build_venv(config))
