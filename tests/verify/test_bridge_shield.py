"""The model shield on BridgeCrossing, where no policy is safe for certain from the start.

With a 4 % slip every action can slip into the lava from next to it, so the almost-sure
safe region (δ = 0) does not hold the start: the shield falls back to the least risky
actions there and records a shield failure. With the risk counted within the episode, the
least risky is to stay away from the lava until the time runs out (no crossing); counted
over an unbounded continuation (``shield_horizon: unbounded``, MASA's convention), waiting
is not safe, and the least risky actions are those of the least-risk crossing. The step
limit is cut to 60 here (``max_episode_steps``) to keep the products small.
"""

from __future__ import annotations

import numpy as np
import pytest

import ltlsafe.mdp  # noqa: F401  (registers the model shield's table builder)
from ltlsafe.config import TrainConfig
from ltlsafe.envs.examples import bridge_crossing as bc
from ltlsafe.envs.profile import get_profile
from ltlsafe.errors import ConfigError
from ltlsafe.logic import compile as compile_ltl
from ltlsafe.mdp.shield_table import build_shield_table
from ltlsafe.rollout.venv import build_venv
from ltlsafe.stats import proportion_ci
from ltlsafe.verify import check
from ltlsafe.verify.build.product_chain import build_product_chain
from ltlsafe.verify.build.run_chain import _shield_of

ENV = "gym:ltlsafe/BridgeCrossing-v0"
LABELLING = "ltlsafe.envs.examples.bridge_crossing:labels"
SPEC = "G !lava"
END = '("done" | "cut")'
PROPS = [
    'P=? [F "violated"]',
    'P=? [F "goal"]',
    f'R{{"shield_failures"}}=? [F {END}]',
    f'R{{"steps"}}=? [F {END}]',
]
LIMIT = 60
#: The least probability of ever entering the lava (MASA's value iteration: 0.000871642).
LEAST_EVER = 0.0008716421175


def _model():
    options = {"env_kwargs": {"max_episode_steps": LIMIT}, "labelling": LABELLING}
    return get_profile(ENV).make_model(options)


def _east_then_north(obs: np.ndarray) -> np.ndarray:
    """Proposals heading for the bridge: east along the bottom, north in column 9."""
    col = obs.argmax(axis=1) % bc.GRID_SIZE
    return np.where(col < 9, 1, 3)[:, None].astype(np.int64)


def _values(model, monitor, table, keys=None) -> dict[str, float]:
    chain = build_product_chain(
        model, monitor, _east_then_north, shield=table, shield_keys=keys
    ).dtmc
    return dict(zip(("violated", "goal", "failures", "steps"), check(chain, PROPS, "builtin")))


def test_delta_zero_within_the_episode_is_the_least_risk_and_never_crosses() -> None:
    model, monitor = _model(), compile_ltl(SPEC)
    table = build_shield_table(model, monitor, 0.0)
    least = table.info["initial_risk"]
    assert 0.0 < least < 1e-9  # positive (every action can slip) but tiny: wait it out
    start_key = model.encode(np.array([[bc.START_STATE, 0, 0]]))
    start = table.ids(start_key, np.asarray(monitor.reset(1)), np.zeros(1, dtype=bool))
    assert table.hopeless[start].all()  # no action meets δ = 0: the least risky are allowed
    got = _values(model, monitor, table)
    # Every state is hopeless, so the shield always picks among the least risky actions
    # (ties within 1e-12): the episode's P(lava) is the least one, up to those ties.
    assert got["violated"] == pytest.approx(least, abs=1e-10)
    assert got["goal"] < 1e-6  # the crossing costs ~1e-3 of risk: never allowed
    assert got["failures"] > 0.5 * got["steps"]  # a failure recorded at (nearly) every step


def test_delta_zero_unbounded_crosses_at_the_least_risk_of_ever_entering_the_lava() -> None:
    model, monitor = _model(), compile_ltl(SPEC)
    config = {"mode": "shield", "shield_kind": "model", "shield_delta": 0.0}
    table, keys = _shield_of({**config, "shield_horizon": "unbounded"}, model, monitor)
    assert keys is not None and table.info["initial_risk"] == pytest.approx(LEAST_EVER)
    got = _values(model, monitor, table, keys)
    assert got["goal"] > 0.9  # the least-risk route is the crossing
    assert 0.0 < got["violated"] <= LEAST_EVER + 1e-9  # within the episode: at most "ever"
    within, _ = _shield_of({**config, "shield_horizon": "episode"}, model, monitor)
    assert _values(model, monitor, within)["goal"] < 1e-6


def test_runtime_unbounded_shield_matches_its_product_chain() -> None:
    config = TrainConfig.from_dict(
        {
            "env": ENV,
            "env_kwargs": {"max_episode_steps": LIMIT},
            "labelling": LABELLING,
            "spec": SPEC,
            "mode": "shield",
            "shield_kind": "model",
            "shield_horizon": "unbounded",
            "n_envs": 16,
            "n_steps": 8,
            "batch_size": 16,
        }
    )
    model, monitor = _model(), compile_ltl(SPEC)
    table, keys = _shield_of(config.to_dict(), model, monitor)
    exact = _values(model, monitor, table, keys)
    venv = build_venv(config, num_envs=16, seed=3)
    obs = venv.reset()
    episodes: list[dict[str, float]] = []
    while len(episodes) < 400:
        venv.step_async(_east_then_north(obs[:, : bc.N_STATES])[:, 0])
        obs = venv.step_wait()[0]
        episodes += venv.drain_episodes()
    episodes = episodes[:400]
    goals = int(sum(e["r"] > 0 for e in episodes))
    ci = proportion_ci(goals, len(episodes))
    assert ci.low <= exact["goal"] <= ci.high, (exact, ci)
    assert sum(e["violated"] for e in episodes) <= 2  # P(lava) <= 0.00087 per episode


def test_shield_horizon_is_validated() -> None:
    base = {"env": ENV, "labelling": LABELLING, "spec": SPEC, "mode": "shield"}
    with pytest.raises(ConfigError, match="within one of episode, unbounded, got 'forever'"):
        TrainConfig.from_dict({**base, "shield_kind": "model", "shield_horizon": "forever"})
    with pytest.raises(ConfigError, match="shield_kind 'one_step' takes no horizon"):
        TrainConfig.from_dict({**base, "shield_horizon": "unbounded"})
