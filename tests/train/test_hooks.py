"""The SB3 hooks: λ re-shaping of a rollout, pinned against a fresh GAE computation."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from helpers.scripted import ScriptedCore, scripted_venv
from ltlsafe.safety.lagrangian import LagrangeMultiplier
from ltlsafe.train.hooks import ConstraintCallback


def fresh_gae(
    rewards: np.ndarray,
    values: np.ndarray,
    episode_starts: np.ndarray,
    last_values: np.ndarray,
    dones: np.ndarray,
    gamma: float,
    lam: float,
) -> np.ndarray:
    """GAE(λ) written out from Schulman et al. (2016), with SB3's episode-start convention."""
    n = rewards.shape[0]
    advantages = np.zeros_like(rewards)
    running = np.zeros(rewards.shape[1])
    for t in reversed(range(n)):
        if t == n - 1:
            alive, next_value = 1.0 - dones, last_values
        else:
            alive, next_value = 1.0 - episode_starts[t + 1], values[t + 1]
        delta = rewards[t] + gamma * next_value * alive - values[t]
        running = delta + gamma * lam * alive * running
        advantages[t] = running
    return advantages


def _train_with_spy(spy: type[ConstraintCallback], lam: LagrangeMultiplier, steps: int) -> Any:
    from stable_baselines3 import PPO

    venv = scripted_venv(ScriptedCore(), mode="lagrangian", lagrangian=lam)
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=6,
        batch_size=12,
        n_epochs=1,
        gamma=0.9,
        gae_lambda=0.8,
        seed=0,
        device="cpu",
    )
    callback = spy(venv, None)
    model.learn(total_timesteps=steps, callback=callback)
    return callback


def test_lambda_update_reshapes_the_rollout_before_the_policy_update() -> None:
    seen: list[np.ndarray] = []

    class Spy(ConstraintCallback):
        def _on_rollout_end(self) -> None:
            before = self.model.rollout_buffer.rewards.copy()
            super()._on_rollout_end()
            seen.append(before - self.model.rollout_buffer.rewards)

    callback = _train_with_spy(Spy, LagrangeMultiplier(initial=0.0, lr=0.5, cost_limit=0.0), 24)
    # each episode (3 steps) costs 1 → λ rises by lr·(1 − 0) per rollout
    assert callback.lambda_history == pytest.approx([0.5, 1.0])
    # the first rollout was collected with λ = 0 and re-shaped with λ = 0.5 before the update
    costs = np.tile(np.array([0, 0, 1.0])[:, None], (2, 2))
    np.testing.assert_allclose(seen[0], 0.5 * costs, atol=1e-6)
    assert callback.rows[0]["lambda"] == 0.5 and callback.rows[0]["ep_cost_mean"] == 1.0


def test_advantages_after_reshaping_equal_a_fresh_gae_computation() -> None:
    captured: list[dict[str, np.ndarray]] = []

    class Spy(ConstraintCallback):
        def _on_rollout_end(self) -> None:
            buffer = self.model.rollout_buffer
            before = buffer.advantages.copy()
            super()._on_rollout_end()
            captured.append(
                {
                    "before": before,
                    "rewards": buffer.rewards.copy(),
                    "values": buffer.values.copy(),
                    "starts": buffer.episode_starts.copy(),
                    "advantages": buffer.advantages.copy(),
                    "returns": buffer.returns.copy(),
                    "last_values": self.locals["values"].numpy().reshape(-1),
                    "dones": np.asarray(self.locals["dones"], dtype=np.float32),
                }
            )

    _train_with_spy(Spy, LagrangeMultiplier(initial=0.0, lr=0.5, cost_limit=0.0), 24)
    assert len(captured) == 2
    for c in captured:
        want = fresh_gae(
            c["rewards"], c["values"], c["starts"], c["last_values"], c["dones"], 0.9, 0.8
        )
        np.testing.assert_allclose(c["advantages"], want, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(c["returns"], want + c["values"], rtol=1e-5, atol=1e-6)
        # λ changed in every rollout: the advantages SB3 computed first were replaced
        assert not np.allclose(c["before"], c["advantages"])


def test_lambda_returns_to_zero_when_cost_is_zero() -> None:
    from stable_baselines3 import PPO

    lam = LagrangeMultiplier(initial=1.0, lr=0.4, cost_limit=0.5)
    venv = scripted_venv(ScriptedCore(bad_at=()), mode="lagrangian", lagrangian=lam)
    model = PPO("MlpPolicy", venv, n_steps=6, batch_size=12, n_epochs=1, seed=0, device="cpu")
    callback = ConstraintCallback(venv, None)
    model.learn(total_timesteps=48, callback=callback)
    # cost 0 < limit 0.5: λ falls by lr·0.5 = 0.2 per rollout, then stays clamped at 0
    assert callback.lambda_history == pytest.approx([0.8, 0.6, 0.4, 0.2])
    model.learn(total_timesteps=48, callback=callback, reset_num_timesteps=False)
    assert callback.lambda_history[-4:] == pytest.approx([0.0, 0.0, 0.0, 0.0])
