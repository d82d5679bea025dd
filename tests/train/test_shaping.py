"""Potential-based shaping with PPO's γ: only the learner sees it, and it telescopes."""

from __future__ import annotations

import numpy as np
import pytest

from ltlsafe.config import TrainConfig
from ltlsafe.envs.serving.heuristic import HeuristicPolicy
from ltlsafe.errors import ConfigError
from ltlsafe.rollout.venv import build_venv


def test_shaped_and_unshaped_discounted_returns_differ_by_the_telescoped_potential() -> None:
    gamma, weight = 0.9, 0.5
    config = TrainConfig.from_dict({"env": "serving", "gamma": gamma, "shaping": weight})
    venv = build_venv(config, num_envs=32, seed=11)
    venv.reset()
    phi0 = venv.core.potential()
    policy = HeuristicPolicy()
    alive = np.ones(32, dtype=bool)
    shaped = np.zeros(32)
    unshaped = np.zeros(32)
    completed = np.zeros(32, dtype=bool)
    discount = 1.0
    for _ in range(200):
        _, rewards, dones, _ = venv.step(policy(venv.raw_obs))
        record = venv.record
        shaped += alive * discount * rewards.astype(np.float64)
        unshaped += alive * discount * record.reward
        completed |= alive & record.terminated
        discount *= gamma
        alive &= ~dones
        if not alive.any():
            break
    assert completed.all()  # the heuristic finishes: Φ(s_T) = 0 at every episode's end
    assert (phi0 < 0).all()
    # Σ γ^t F_t = w (γ^T Φ(s_T) − Φ(s_0)) = −w Φ(s_0) for a completed episode; float32 rewards
    np.testing.assert_allclose(shaped - unshaped, -weight * phi0, rtol=1e-5, atol=1e-4)


def test_the_record_and_reports_keep_the_task_reward() -> None:
    shaped = build_venv(TrainConfig.from_dict({"env": "serving", "shaping": 0.5}), 4, seed=1)
    plain = build_venv(TrainConfig.from_dict({"env": "serving", "shaping": 0.0}), 4, seed=1)
    assert shaped.shaping is not None and plain.shaping is None
    shaped.reset()
    plain.reset()
    actions = np.random.default_rng(0).integers(0, 8, (30, 4, 3))
    differ = False
    for a in actions:
        r_shaped = shaped.step(a)[1]
        r_plain = plain.step(a)[1]
        np.testing.assert_array_equal(shaped.record.env_reward, plain.record.env_reward)
        np.testing.assert_allclose(r_plain, plain.record.env_reward.astype(np.float32))
        differ |= not np.allclose(r_shaped, r_plain)
    assert differ


def test_shaping_needs_a_potential() -> None:
    with pytest.raises(ConfigError, match="potential"):
        build_venv(TrainConfig.from_dict({"env": "nuclear", "shaping": 0.5}), 2)
    assert build_venv(TrainConfig.from_dict({"env": "nuclear"}), 2).shaping is None
