"""ServingPolicy: a standard SB3 policy (save/load, distributions, shield), and it learns."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from ltlsafe.cli import main
from ltlsafe.envs.serving.core import ServingRobotsCore
from ltlsafe.envs.serving.options import ServingOptions
from ltlsafe.envs.serving.policy import ServingNetwork, ServingPolicy, SharedMultiCategorical

TINY = [
    "total_timesteps=1024",
    "n_envs=8",
    "n_steps=64",
    "batch_size=256",
    "n_epochs=1",
    "progress_bar=false",
    "tensorboard=false",
]


def _train(tmp_path: Path, *extra: str) -> Path:
    run = tmp_path / "run"
    args = ["train", "--out", str(run)]
    for item in (*TINY, *extra):
        args += ["--set", item]
    assert main(args) == 0
    return run


def test_it_is_the_default_and_round_trips_through_ppo_load(tmp_path: Path) -> None:
    from stable_baselines3 import PPO

    run = _train(tmp_path, "env=serving", "env_options.max_steps=60")
    info = json.loads((run / "run.json").read_text())
    assert info["policy"] == "ltlsafe.envs.serving.policy:ServingPolicy"
    assert info["policy_kwargs"]["env_options"] == {"max_steps": 60}
    model = PPO.load(run / "model.zip", device="cpu")
    assert isinstance(model.policy, ServingPolicy) and isinstance(
        model.policy.action_net, nn.Identity
    )
    core = ServingRobotsCore(16, max_steps=60)
    obs = core.reset(seed=3)
    again = PPO.load(run / "model.zip", device="cpu")
    np.testing.assert_array_equal(
        model.predict(obs, deterministic=True)[0], again.predict(obs, deterministic=True)[0]
    )
    with torch.no_grad():
        dist = model.policy.get_distribution(model.policy.obs_to_tensor(obs)[0])
    probs = [p.probs.numpy() for p in dist.distribution]
    assert len(probs) == 3 and all(np.allclose(p.sum(axis=1), 1.0) for p in probs)


def test_the_mlp_stays_available(tmp_path: Path) -> None:
    from stable_baselines3 import PPO
    from stable_baselines3.common.policies import ActorCriticPolicy

    run = _train(tmp_path, "env=serving", "policy=MlpPolicy", "net_arch=[32, 32]")
    model = PPO.load(run / "model.zip", device="cpu")
    assert type(model.policy) is ActorCriticPolicy
    assert json.loads((run / "config.json").read_text())["policy"] == "MlpPolicy"


@pytest.mark.parametrize(
    "extra", [("mode=shield",), ("product_obs=true", "spec=G (collision -> X !collision)")]
)
def test_shield_and_product_observation_work_with_it(
    tmp_path: Path, extra: tuple[str, ...]
) -> None:
    run = _train(tmp_path, "env=serving", "env_options.max_steps=40", *extra)
    assert main(["evaluate", str(run), "--episodes", "4"]) == 0


def test_geometry_steps_towards_the_only_open_request() -> None:
    net = ServingNetwork(19, ServingOptions())
    for p in net.scorer.parameters():
        nn.init.zeros_(p)  # no preference: the open seat and the wait target tie
    with torch.no_grad():
        net.scorer[-1].bias.fill_(0.0)
        net.scorer[0].weight[:, 4] = -5.0  # the wait target scores low
        net.scorer[-1].weight.fill_(1.0)
        net.scorer[0].bias.fill_(1.0)
    obs = np.zeros(19, dtype=np.float32)
    obs[:6] = [5.0, 2.0, 1.0, 1.0, 9.0, 9.5]  # robot 0 below seat 5, the others far away
    obs[6 + 5] = 1.0  # seat 5 at (5.0, 5.5) is the only open request
    logits = net.forward_actor(torch.as_tensor(obs[None]))[0].reshape(3, 8)
    assert int(logits[0].argmax()) == 0  # +y, straight towards the seat


def test_bad_policy_names_are_config_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for bad in ("CnnPolicyy", "ltlsafe.nowhere:Policy"):
        code = main(
            [
                "train",
                "--out",
                str(tmp_path / "x"),
                "--set",
                f"policy={bad}",
                *sum((["--set", t] for t in TINY), []),
            ]
        )
        assert code == 2
        assert "policy" in capsys.readouterr().err


@pytest.mark.slow
def test_it_learns_to_serve_close_to_the_heuristic(tmp_path: Path) -> None:
    """40k steps (≈ 15 s): greedy completion ≥ 0.9 and steps to finish ≤ 1.5× the heuristic."""
    run = tmp_path / "run"
    sets = [
        "env=serving",
        "seed=0",
        "total_timesteps=40000",
        "progress_bar=false",
        "tensorboard=false",
    ]
    assert main(["train", "--out", str(run), *sum((["--set", s] for s in sets), [])]) == 0
    assert main(["evaluate", str(run), "--episodes", "32"]) == 0
    assert main(["evaluate", str(run), "--episodes", "32", "--policy", "heuristic"]) == 0
    learned = json.loads((run / "eval" / "summary.json").read_text())["metrics"]
    scripted = json.loads((run / "eval" / "heuristic" / "summary.json").read_text())["metrics"]
    assert learned["completion_rate"]["rate"] >= 0.9
    assert learned["steps_to_finish"]["mean"] <= 1.5 * scripted["steps_to_finish"]["mean"]


def test_shield_ties_reuse_the_rollouts_own_distribution(tmp_path: Path) -> None:
    from stable_baselines3 import PPO

    from ltlsafe.config import TrainConfig
    from ltlsafe.rollout.sb3_hooks import action_probabilities
    from ltlsafe.rollout.venv import build_venv

    venv = build_venv(
        TrainConfig.from_dict({"env": "serving", "mode": "shield", "n_envs": 4, "batch_size": 64})
    )
    model = PPO(ServingPolicy, venv, n_steps=8, batch_size=32, seed=0, device="cpu")
    obs = venv.reset()
    with torch.no_grad():
        model.policy(model.policy.obs_to_tensor(obs)[0])  # what collect_rollouts does
    kept = model.policy.last_distribution[1]
    probs = action_probabilities(model.policy, obs)
    assert probs is not None
    for j, got in enumerate(probs):  # the kept one, bit for bit
        np.testing.assert_array_equal(got, kept.joint.probs[:, j].numpy())
    other = obs + 0.5  # another observation: computed afresh
    fresh = action_probabilities(model.policy, other)
    with torch.no_grad():
        want = model.policy.get_distribution(model.policy.obs_to_tensor(other)[0])
    for got, part in zip(fresh, want.distribution):
        np.testing.assert_allclose(got, part.probs.numpy(), rtol=1e-6)


def test_the_shared_distribution_is_sb3s_multicategorical_batched() -> None:
    from stable_baselines3.common.distributions import MultiCategoricalDistribution

    torch.manual_seed(0)
    logits = torch.randn(64, 24) * 3
    logits[0, :8] = 0.0  # a tie: both take the first of the tied moves
    actions = torch.randint(0, 8, (64, 3)).float()  # the rollout buffer stores floats
    ours = SharedMultiCategorical(3, 8).proba_distribution(logits)
    sb3 = MultiCategoricalDistribution([8, 8, 8]).proba_distribution(logits)
    torch.testing.assert_close(ours.log_prob(actions), sb3.log_prob(actions))
    torch.testing.assert_close(ours.entropy(), sb3.entropy())
    assert torch.equal(ours.mode(), sb3.mode())
    draws = torch.stack([ours.sample() for _ in range(4000)])  # (4000, 64, 3)
    assert draws.shape == (4000, 64, 3)
    # Each sub-action's frequencies follow its own softmax (4000 draws: within 0.05).
    freq = torch.nn.functional.one_hot(draws[:, 5, 1], 8).float().mean(0)
    torch.testing.assert_close(freq, torch.softmax(logits[5, 8:16], 0), atol=0.05, rtol=0)


def test_the_policy_uses_the_shared_distribution_and_the_shield_reads_it() -> None:
    from gymnasium import spaces

    from ltlsafe.rollout.sb3_hooks import action_probabilities

    policy = ServingPolicy(
        spaces.Box(-1, 20, (19,), np.float32), spaces.MultiDiscrete([8, 8, 8]), lambda _: 1e-3
    )
    assert isinstance(policy.action_dist, SharedMultiCategorical)
    obs = ServingRobotsCore(5).reset(seed=1).astype(np.float32)
    with torch.no_grad():
        policy(torch.as_tensor(obs))  # the rollout's pass, kept for the shield
    probs = action_probabilities(policy, obs)
    assert probs is not None and [p.shape for p in probs] == [(5, 8)] * 3
    logits = policy.mlp_extractor.forward_actor(torch.as_tensor(obs)).reshape(5, 3, 8)
    np.testing.assert_allclose(
        probs[1], torch.softmax(logits[:, 1], -1).detach().numpy(), rtol=1e-5
    )
