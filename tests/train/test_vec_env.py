"""ConstrainedVecEnv: SB3 VecEnv semantics over the constraint layer, monitor on the final step."""

from __future__ import annotations

import numpy as np

from helpers.scripted import ScriptedCore, scripted_venv
from ltlsafe.config import TrainConfig
from ltlsafe.rollout.sb3_hooks import action_probabilities
from ltlsafe.rollout.vec_env import ConstrainedVecEnv  # noqa: F401  (scripted_venv builds it)
from ltlsafe.rollout.venv import build_venv


def test_sb3_step_semantics_and_final_step_cost() -> None:
    venv = scripted_venv(ScriptedCore(), mode="penalty", penalty_coef=2.0)
    obs = venv.reset()
    assert obs.shape == (2, 1)
    for _ in range(2):
        obs, rewards, dones, infos = venv.step(np.zeros((2, 1), dtype=np.int64))
        assert not dones.any() and infos == [{}, {}]
        np.testing.assert_allclose(rewards, [1.0, 1.0])
    obs, rewards, dones, infos = venv.step(np.zeros((2, 1), dtype=np.int64))
    assert dones.all()
    np.testing.assert_allclose(rewards, [1.0 - 2.0, 1.0 - 2.0])  # cost on the final step
    np.testing.assert_array_equal(obs[:, 0], [0.0, 0.0])  # already the next episode
    assert infos[0]["TimeLimit.truncated"] is False and infos[1]["TimeLimit.truncated"] is True
    np.testing.assert_array_equal(infos[0]["terminal_observation"], [3.0])
    assert infos[0]["episode"]["cost"] == 1.0 and infos[0]["episode"]["l"] == 3
    assert infos[0]["episode"]["r"] == 3.0 and infos[0]["episode"]["shaped_r"] == 1.0
    assert len(venv.drain_episodes()) == 2 and venv.drain_episodes() == []
    # the record keeps the final step; the monitor of the finished copies was reset after it
    assert venv.record is not None and venv.record.done.all()
    np.testing.assert_array_equal(venv.record.cost, [1.0, 1.0])
    monitor = venv.layer.cost_monitor
    np.testing.assert_array_equal(monitor.state, monitor.monitor.reset(2))


def test_product_observation_carries_the_automaton_state() -> None:
    venv = scripted_venv(ScriptedCore(bad_at=(0,)), product_obs=True)
    obs = venv.reset()
    width = 1 + sum(venv.layer.cost_monitor.n_states)
    assert obs.shape == (2, width) and venv.observation_space.shape == (width,)
    before = obs[:, 1:].copy()
    obs, _, _, _ = venv.step(np.zeros((2, 1), dtype=np.int64))
    assert not np.array_equal(obs[:, 1:], before)  # violated: the automaton moved


def test_build_venv_on_both_cores_has_sb3_spaces() -> None:
    for env in ("serving", "nuclear"):
        venv = build_venv(TrainConfig.from_dict({"env": env, "n_envs": 4, "batch_size": 64}))
        obs = venv.reset()
        assert obs.shape == (4, *venv.observation_space.shape)
        actions = np.stack([venv.action_space.sample() for _ in range(4)])
        obs, rewards, dones, infos = venv.step(actions)
        assert rewards.dtype == np.float32 and dones.dtype == bool and len(infos) == 4


def test_shield_ties_use_the_distribution_predict_samples_from() -> None:
    """The SB3 behaviour the shield's tie-break relies on: ``get_distribution`` at the
    observation gives the probabilities ``predict`` samples from (same policy, same weights)."""
    import torch
    from stable_baselines3 import PPO

    venv = build_venv(TrainConfig.from_dict({"mode": "shield", "n_envs": 4, "batch_size": 64}))
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=32, seed=0, device="cpu")
    venv.set_policy(model.policy)
    obs = venv.reset()
    probs = venv._policy_probs()
    assert probs is not None and len(probs) == 3
    assert all(p.shape == (4, 8) for p in probs)
    np.testing.assert_allclose(sum(p.sum(axis=1) for p in probs), 3.0, rtol=1e-6)
    # argmax of each robot's categorical is predict(deterministic=True)
    greedy, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(np.stack([p.argmax(axis=1) for p in probs], axis=1), greedy)
    # and sampling many times reproduces the probabilities
    torch.manual_seed(0)
    draws = np.stack([model.predict(obs, deterministic=False)[0] for _ in range(4000)])
    freq = (draws[:, 0, 0][:, None] == np.arange(8)).mean(axis=0)
    np.testing.assert_allclose(freq, probs[0][0], atol=0.03)
    assert action_probabilities(model.policy, obs[:2])[0].shape == (2, 8)
