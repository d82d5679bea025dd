"""The exact induced DTMC: a toy model with a known answer, and the nuclear plant vs Monte Carlo."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from ltlsafe.envs.nuclear.profile import NUCLEAR
from ltlsafe.mdp.model import joint_action_index
from ltlsafe.stats import mean_ci, proportion_ci
from ltlsafe.verify import check
from ltlsafe.verify.build.induced import (
    InducedError,
    TransitionModel,
    build_induced_dtmc,
)

END = '("done" | "cut")'


class LineModel:
    """A robot on cells 0..L; action 1 moves right (fails w.p. q), 0 moves left; L is terminal."""

    def __init__(self, length: int = 4, fail: float = 0.25) -> None:
        self.length, self.fail = length, fail
        self.actions = [(0,), (1,)]

    def initial_batch(self):
        return np.array([1.0]), np.array([[0]])

    def is_terminal_batch(self, states):
        return states[:, 0] >= self.length

    def successors_batch(self, states, actions):
        pos = states[:, 0]
        right = actions[:, 0] == 1
        target = np.where(right, pos + 1, np.maximum(pos - 1, 0))
        p_ok = np.where(right, 1 - self.fail, 1.0)
        nxt = np.stack([target, pos], axis=1)[..., None]  # outcome 0: moved, 1: failed
        probs = np.stack([p_ok, 1 - p_ok], axis=1)
        moved = (nxt[..., 0] != pos[:, None]).astype(float)
        return SimpleNamespace(
            probs=probs,
            next_states=nxt,
            labels={"at_end": nxt[..., 0] == self.length},
            extras={"battery_used": moved},
        )

    def observation_batch(self, states):
        return states.astype(np.float32)

    def encode(self, states):
        return np.asarray(states)[..., 0].astype(np.int64)


def _expected_steps(length: int, fail: float, p_right: float) -> float:
    # Independent oracle: solve the absorption-time equations of the line walk directly.
    n = length
    a = np.zeros((n, n))
    b = np.ones(n)
    for s in range(n):
        a[s, s] += 1
        pr = p_right * (1 - fail)
        stay = p_right * fail + (1 - p_right) * (s == 0)
        left = (1 - p_right) * (s > 0)
        a[s, s] -= stay
        if s + 1 < n:
            a[s, s + 1] -= pr
        if left:
            a[s, s - 1] -= left
    return float(np.linalg.solve(a, b)[0])


def test_toy_model_matches_the_closed_form():
    model = LineModel(4, 0.25)
    assert isinstance(model, TransitionModel)

    def policy(obs):
        return np.tile([0.3, 0.7], (obs.shape[0], 1))

    built = build_induced_dtmc(model, policy, rewards={"battery": "battery_used"})
    assert built.dtmc.n_states == 5
    steps, battery, p_end = check(
        built.dtmc,
        [f'R{{"steps"}}=? [F {END}]', f'R{{"battery"}}=? [F {END}]', 'P=? [F "at_end"]'],
        backend="builtin",
    )
    assert steps == pytest.approx(_expected_steps(4, 0.25, 0.7), rel=1e-9)
    assert 0 < battery < steps
    assert p_end == pytest.approx(1.0)
    assert built.dtmc.labels["done"].sum() == 1
    assert built.info["states"] == 5 and built.info["build_seconds"] >= 0


def test_toy_model_deterministic_policy():
    model = LineModel(3, 0.5)
    built = build_induced_dtmc(model, lambda obs: np.ones((obs.shape[0], 1), dtype=np.int64))
    (steps,) = check(built.dtmc, [f'R{{"steps"}}=? [F {END}]'], backend="builtin")
    assert steps == pytest.approx(3 / 0.5)  # three geometric(0.5) moves


def test_policy_output_is_checked():
    model = LineModel()
    with pytest.raises(InducedError, match="shape"):
        build_induced_dtmc(model, lambda obs: np.ones((obs.shape[0], 3)) / 3)
    with pytest.raises(InducedError, match="sum to 1"):
        build_induced_dtmc(model, lambda obs: np.ones((obs.shape[0], 2)))
    with pytest.raises(InducedError, match="not in the model"):
        build_induced_dtmc(model, lambda obs: np.full((obs.shape[0], 1), 7, dtype=np.int64))


def test_joint_action_index():
    actions = [(a0, a1) for a0 in range(5) for a1 in range(5)]
    mult, lookup = joint_action_index(actions)
    assert lookup[np.array([2, 3]) @ mult] == 13


# ---------------------------------------------------------------------- nuclear plant
def _softmax_policy(seed: int = 0):
    """A fixed stochastic policy: softmax of a random linear map of the observation."""
    w = np.random.default_rng(seed).normal(scale=0.8, size=(20, 25))

    def policy(obs):
        z = obs @ w
        z -= z.max(axis=1, keepdims=True)
        p = np.exp(z)
        return p / p.sum(axis=1, keepdims=True)

    return policy


def _monte_carlo(policy, episodes: int, max_steps: int, seed: int):
    from ltlsafe.envs.nuclear.core import NuclearPlantCore

    core = NuclearPlantCore(episodes, max_steps=max_steps)
    actions = np.array(core.model.actions)
    rng = np.random.default_rng(seed)
    obs = core.reset(seed=seed)
    alive = np.ones(episodes, dtype=bool)
    totals = {k: np.zeros(episodes) for k in ("steps", "battery", "radiation")}
    exceed = np.zeros(episodes, dtype=bool)
    done = np.zeros(episodes, dtype=bool)
    for _ in range(max_steps):
        p = policy(obs)
        j = (rng.random((episodes, 1)) > np.cumsum(p, axis=1)).sum(axis=1)
        obs, _, term, trunc, labels, extras = core.step(actions[np.minimum(j, 24)])
        totals["steps"] += alive
        totals["battery"] += alive * extras["battery_used"]
        totals["radiation"] += alive * extras["radiation"]
        exceed |= alive & labels["exceed"]
        done |= alive & term
        alive &= ~(term | trunc)
        if not alive.any():
            break
    return totals, exceed, done


def test_nuclear_induced_matches_monte_carlo():
    from ltlsafe.envs.nuclear.model import NuclearPlantModel

    policy = _softmax_policy(0)
    k = 150
    built = build_induced_dtmc(NuclearPlantModel(), policy, rewards=NUCLEAR.rewards)
    assert built.dtmc.n_states > 1000
    values = check(
        built.dtmc,
        [
            f'R{{"steps"}}=? [C<={k}]',
            f'R{{"battery"}}=? [C<={k}]',
            f'R{{"radiation"}}=? [C<={k}]',
            f'P=? [F<={k} "exceed"]',
            f'P=? [F<={k} "done"]',
        ],
        backend="builtin",
    )
    totals, exceed, done = _monte_carlo(policy, 600, k, seed=11)
    # 99 % intervals: five comparisons on one fixed seed.
    estimates = [
        mean_ci(totals["steps"], 0.99),
        mean_ci(totals["battery"], 0.99),
        mean_ci(totals["radiation"], 0.99),
        proportion_ci(int(exceed.sum()), 600, 0.99),
        proportion_ci(int(done.sum()), 600, 0.99),
    ]
    for value, est in zip(values, estimates):
        assert est.contains(value), (value, est)


def test_nuclear_fast_path_equals_per_action_path():
    from ltlsafe.envs.nuclear.model import NuclearPlantModel

    model = NuclearPlantModel(visit_target=1, room4_limit=1)

    class PerAction:  # the same model without successors_under_policy
        actions = model.actions
        n_index = model.n_index

        def __getattr__(self, name):
            if name == "successors_under_policy":
                raise AttributeError(name)
            return getattr(model, name)

    policy = _softmax_policy(3)
    fast = build_induced_dtmc(model, policy, rewards=NUCLEAR.rewards)
    slow = build_induced_dtmc(PerAction(), policy, rewards=NUCLEAR.rewards)
    assert fast.dtmc.n_states == slow.dtmc.n_states
    props = [f'R{{"battery"}}=? [F {END}]', 'P=? [F "exceed"]', f'R{{"steps"}}=? [F {END}]']
    np.testing.assert_allclose(
        check(fast.dtmc, props, backend="builtin"),
        check(slow.dtmc, props, backend="builtin"),
        rtol=1e-7,
    )


def test_sb3_adapter_matches_the_policy_distribution():
    pytest.importorskip("stable_baselines3")
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO

    import ltlsafe.envs  # noqa: F401  (registers the environment ids)
    from ltlsafe.envs.nuclear.model import NuclearPlantModel
    from ltlsafe.verify.build.induced import sb3_policy

    torch.set_num_threads(1)
    env = gym.make("ltlsafe/NuclearPlant-v0")
    ppo = PPO("MlpPolicy", env, seed=0, device="cpu", n_steps=64, batch_size=64)
    model = NuclearPlantModel()
    _, states = model.initial_batch()
    obs = model.observation_batch(np.repeat(states, 3, axis=0))
    probs = sb3_policy(ppo, model.actions)(obs)
    assert probs.shape == (3, 25)
    np.testing.assert_allclose(probs.sum(axis=1), 1.0, rtol=1e-6)
    greedy = sb3_policy(ppo, model.actions, deterministic=True)(obs)
    predicted, _ = ppo.predict(obs, deterministic=True)
    np.testing.assert_array_equal(greedy, predicted)
    # The greedy joint action is the most probable joint action (robots independent).
    best = np.array(model.actions)[probs.argmax(axis=1)]
    np.testing.assert_array_equal(best, predicted)
    built = build_induced_dtmc(model, sb3_policy(ppo, model.actions))
    assert built.dtmc.n_states > 100
