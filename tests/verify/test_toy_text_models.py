"""Exact models of Gymnasium toy-text environments: induced chains and optimal policies.

Everything is checked against something computed independently of the toolkit's model
code: Monte Carlo episodes of plain ``gymnasium`` (induced chains), and value iteration on
``env.unwrapped.P`` written out here in a few lines of numpy (optimal policies).
"""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from helpers.cli import set_args
from ltlsafe.cli import main
from ltlsafe.envs.profile import get_profile
from ltlsafe.logic import compile as compile_ltl
from ltlsafe.mdp.product import build_product
from ltlsafe.mdp.solve import reach_probability
from ltlsafe.stats import proportion_ci
from ltlsafe.verify import check
from ltlsafe.verify.build.induced import build_induced_dtmc
from ltlsafe.verify.optimal import _config_from, compute_optimal

LABELLING = "ltlsafe.envs.examples.toy_text:frozen_lake"
#: A known-good policy for slippery 4x4 (0 left, 1 down, 2 right, 3 up), one action per cell.
TABLE_POLICY = np.array([0, 3, 3, 3, 0, 0, 0, 0, 3, 1, 0, 0, 0, 2, 1, 0])
#: A 4x4 map whose hole-free policies reach the goal less often than the best risky one.
DETOUR_MAP = ["SFFF", "HFFF", "FFFF", "HHFG"]


def _model(env_kwargs: dict | None = None):
    options = {"env_kwargs": env_kwargs or {}, "labelling": LABELLING}
    return get_profile("gym:FrozenLake-v1").make_model(options)


def _monte_carlo(choose, episodes: int, seed: int) -> dict[str, int]:
    """Hole / goal / cut counts of plain gymnasium episodes (TimeLimit 100)."""
    env = gym.make("FrozenLake-v1")  # slippery 4x4, max_episode_steps=100
    desc = env.unwrapped.desc.reshape(-1)
    rng = np.random.default_rng(seed)
    counts = {"hole": 0, "goal": 0, "cut": 0}
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed * 100_000 + episode)
        while True:
            obs, _, terminated, truncated, _ = env.step(choose(int(obs), rng))
            if terminated:
                counts["hole" if desc[obs] == b"H" else "goal"] += 1
                break
            if truncated:
                counts["cut"] += 1
                break
    env.close()
    return counts


def _uniform(obs: np.ndarray) -> np.ndarray:
    return np.full((len(obs), 4), 0.25)


def _table(obs: np.ndarray) -> np.ndarray:
    return TABLE_POLICY[obs.argmax(axis=1)][:, None].astype(np.int64)


@pytest.mark.parametrize(
    ("policy", "choose"),
    [
        (_uniform, lambda s, rng: int(rng.integers(4))),
        (_table, lambda s, rng: int(TABLE_POLICY[s])),
    ],
    ids=["uniform", "deterministic"],
)
def test_induced_chain_matches_fresh_monte_carlo(policy, choose) -> None:
    model = _model()
    assert model.horizon == 100  # FrozenLake-v1's TimeLimit is in the chain
    chain = build_induced_dtmc(model, policy).dtmc
    props = ['P=? [F "hole"]', 'P=? [F "goal"]', 'P=? [F "cut"]']
    exact = dict(zip(("hole", "goal", "cut"), check(chain, props, backend="builtin")))
    assert exact["hole"] + exact["goal"] + exact["cut"] == pytest.approx(1.0, abs=1e-9)
    n = 4000
    counts = _monte_carlo(choose, n, seed=7)
    for name in ("hole", "goal"):
        ci = proportion_ci(counts[name], n)
        assert ci.low <= exact[name] <= ci.high, (name, exact[name], ci)
    if policy is _table:  # the careful policy is slow: the step limit cuts some episodes
        assert 0.005 < exact["cut"] < 0.2
        ci = proportion_ci(counts["cut"], n)
        assert ci.low <= exact["cut"] <= ci.high


def test_cut_states_are_not_done_and_steps_are_capped() -> None:
    chain = build_induced_dtmc(_model(), _table).dtmc
    assert chain.labels["cut"].any()
    assert not (chain.labels["cut"] & chain.labels["done"]).any()
    (steps,) = check(chain, ['R{"steps"}=? [F ("done" | "cut")]'], backend="builtin")
    assert 0 < steps <= 100


# ------------------------------------------------------------ independent value iteration
def _arrays(env_kwargs: dict | None = None):
    """``P`` of FrozenLake as dense ``(S, A, S)`` arrays: probability, reward, terminated."""
    env = gym.make("FrozenLake-v1", **(env_kwargs or {}))
    u = env.unwrapped
    n, a_n = u.observation_space.n, u.action_space.n
    prob, reward, ends = np.zeros((n, a_n, n)), np.zeros((n, a_n, n)), np.zeros((n, a_n, n))
    for s in range(n):
        for a in range(a_n):
            for p, s2, r, t in u.P[s][a]:
                prob[s, a, s2] += p
                reward[s, a, s2] = r
                ends[s, a, s2] = t
    desc = u.desc.reshape(-1)
    env.close()
    return prob, reward, ends.astype(bool), desc


def _discounted_values(prob, reward, ends, gamma, allowed):
    v = np.zeros(prob.shape[0])
    for _ in range(5000):
        q = (prob * (reward + gamma * np.where(ends, 0.0, v[None, None, :]))).sum(axis=2)
        # A state without allowed actions is never entered by the restricted policy.
        new = np.where(allowed.any(axis=1), np.where(allowed, q, -np.inf).max(axis=1), 0.0)
        if np.max(np.abs(new - v)) < 1e-13:
            break
        v = new
    return v


def test_unconstrained_optimum_is_value_iteration_on_p() -> None:
    prob, reward, ends, desc = _arrays()
    gamma = 0.95
    config = {"env": "gym:FrozenLake-v1", "labelling": LABELLING, "spec": "G !hole"}
    report = compute_optimal(_config_from({**config, "gamma": gamma}, (), None, "test"))
    v = _discounted_values(prob, reward, ends, gamma, np.ones(prob.shape[:2], bool))
    assert report.unconstrained.discounted_return == pytest.approx(v[0], abs=1e-8)
    assert report.sizes["model_states"] == 16  # untimed: the step limit is not in the model

    # Max P(reach the goal), no step limit: 14/17 = 0.8235… for slippery 4x4.
    x = (desc == b"G").astype(float)
    for _ in range(100_000):
        new = np.where(desc == b"G", 1.0, (prob @ x).max(axis=1))
        new[desc == b"H"] = 0.0
        if np.max(np.abs(new - x)) < 1e-14:
            break
        x = new
    assert x[0] == pytest.approx(14 / 17, abs=1e-9)
    model = _model().untimed()
    product = build_product(model, compile_ltl("G !hole"))
    goal = desc[product.states[:, 0]] == b"G"
    every = np.ones(product.mdp.prob.shape[:2], dtype=bool)
    assert reach_probability(product.mdp, goal, every, maximise=True) == pytest.approx(
        14 / 17, abs=1e-9
    )


def test_safe_optimum_is_value_iteration_over_hole_free_actions() -> None:
    prob, reward, ends, desc = _arrays({"desc": DETOUR_MAP})
    gamma = 0.95
    # The states from which a policy can avoid every hole for ever, and their actions.
    ok = desc != b"H"
    while True:
        allowed = ((prob == 0) | ok[None, None, :]).all(axis=2) & ok[:, None]
        keep = ok & ((desc == b"G") | allowed.any(axis=1))
        if np.array_equal(keep, ok):
            break
        ok = keep
    assert ok[0]
    safe = _discounted_values(prob, reward, ends, gamma, allowed)
    free = _discounted_values(prob, reward, ends, gamma, np.ones(prob.shape[:2], bool))
    assert 0 < safe[0] < free[0] - 0.01  # safety costs return here

    config = {
        "env": "gym:FrozenLake-v1",
        "env_kwargs": {"desc": DETOUR_MAP},
        "labelling": LABELLING,
        "spec": "G !hole",
        "gamma": gamma,
    }
    report = compute_optimal(_config_from(config, (), None, "test"))
    assert report.safe is not None
    assert report.safe.discounted_return == pytest.approx(safe[0], abs=1e-8)
    assert report.safe.p_violation == pytest.approx(0.0, abs=1e-12)
    assert report.unconstrained.discounted_return == pytest.approx(free[0], abs=1e-8)
    assert report.unconstrained.p_violation > 0.01


def test_optimal_cli_on_frozen_lake(tmp_path: Path, capsys) -> None:
    config = tmp_path / "frozen.json"
    config.write_text(
        json.dumps(
            {"env": "gym:FrozenLake-v1", "labelling": LABELLING, "spec": "G !hole", "gamma": 0.99}
        )
    )
    assert main(["optimal", "--config", str(config), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert rows["unconstrained"]["p_violation"] == pytest.approx(3 / 17, abs=1e-6)


def test_optimal_refuses_an_environment_without_a_model(tmp_path: Path, capsys) -> None:
    config = tmp_path / "cart.json"
    config.write_text(json.dumps({"env": "gym:CartPole-v1", "spec": "G !x", "gamma": 0.9}))
    assert main(["optimal", "--config", str(config)]) == 2
    err = capsys.readouterr().err
    assert "no exact transition model" in err and "model: module:function" in err


# ------------------------------------------------------------------------- end to end
TRAIN = {
    "env": "gym:FrozenLake-v1",
    "labelling": LABELLING,
    "spec": "G !hole",
    "total_timesteps": 256,
    "n_envs": 2,
    "n_steps": 64,
    "batch_size": 64,
    "n_epochs": 1,
    "progress_bar": False,
    "tensorboard": False,
}


def test_train_evaluate_verify_induced_through_the_cli(tmp_path: Path) -> None:
    run = tmp_path / "frozen"
    sets = set_args(TRAIN)
    assert main(["train", "--out", str(run), *sets]) == 0
    assert main(["evaluate", str(run), "--episodes", "30", "--stochastic"]) == 0
    assert main(["verify", str(run), "--induced", "--backend", "builtin"]) == 0
    report = json.loads((run / "verify.json").read_text())
    induced = report["induced"]
    assert induced["dtmc"]["states"] > 16  # the step counter is in the chain
    assert induced["dtmc"]["deterministic"] is False
    assert "cost" in induced["skipped"]  # the monitor is not part of an induced chain
    p_hole = induced["values"]["builtin"]["ever_hole"]
    assert 0.0 < p_hole < 1.0
    assert (run / "dtmc" / "induced.tra").is_file()


def test_a_spec_outside_pctl_is_skipped_pointing_at_its_monitor_verdict(tmp_path: Path) -> None:
    run = tmp_path / "nested"
    config = {**TRAIN, "spec": "G (goal -> X !hole)", "total_timesteps": 128}
    sets = set_args(config)
    assert main(["train", "--out", str(run), *sets]) == 0
    assert main(["evaluate", str(run), "--episodes", "5"]) == 0
    assert main(["verify", str(run), "--backend", "builtin"]) == 0
    report = json.loads((run / "verify.json").read_text())
    reason = report["skipped"]["spec"]
    assert "nested path operator 'X'" in reason and "no_violation" in reason
    assert 0.0 <= report["results"]["no_violation"]["trajectory"]["builtin"] <= 1.0
