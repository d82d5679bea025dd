"""The product chain (model × monitor) of shielded policies, and the model-based shield.

The chain is checked against the toolkit's other exact chain (no shield: the plain induced
DTMC), against the runtime shield (Monte Carlo episodes through the constraint layer the
runs use), and the model shield's guarantee (δ = 0: the safe region is invariant, so no
episode violates) on the chain.
"""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import ltlsafe.mdp  # noqa: F401  (registers the model shield's table builder)
from helpers.cli import set_args
from ltlsafe.cli import main
from ltlsafe.config import TrainConfig
from ltlsafe.envs.profile import get_profile
from ltlsafe.errors import ConfigError
from ltlsafe.logic import compile as compile_ltl
from ltlsafe.mdp.shield_table import build_shield_table
from ltlsafe.rollout.shield_source import model_shield_source
from ltlsafe.rollout.venv import build_venv
from ltlsafe.safety.constraint import CostMonitor
from ltlsafe.safety.model_shield import ModelShield
from ltlsafe.safety.shield import Shield
from ltlsafe.stats import describe_mean, proportion_ci
from ltlsafe.verify import check
from ltlsafe.verify.build.induced import InducedError, build_induced_dtmc
from ltlsafe.verify.build.product_chain import LookaheadReplay, build_product_chain
from ltlsafe.verify.build.run_chain import _shield_of

LABELLING = "ltlsafe.envs.examples.toy_text:frozen_lake"
SPEC = "G !hole"
END = '("done" | "cut")'
PROPS = ['P=? [F "violated"]', f'R{{"steps"}}=? [F {END}]', 'P=? [F "goal"]']


def _model(**env_kwargs):
    options = {"env_kwargs": env_kwargs, "labelling": LABELLING}
    return get_profile("gym:FrozenLake-v1").make_model(options)


def _uniform(obs: np.ndarray) -> np.ndarray:
    return np.full((len(obs), 4), 0.25)


def _values(chain) -> dict[str, float]:
    return dict(zip(("violated", "steps", "goal"), check(chain, PROPS, backend="builtin")))


def test_without_a_shield_the_product_chain_is_the_induced_chain() -> None:
    model = _model()
    plain = build_induced_dtmc(model, _uniform).dtmc
    (p_hole, steps) = check(plain, ['P=? [F "hole"]', f'R{{"steps"}}=? [F {END}]'], "builtin")
    product = build_product_chain(model, compile_ltl(SPEC), _uniform).dtmc
    values = _values(product)
    assert 0.5 < p_hole < 1.0
    assert values["violated"] == pytest.approx(p_hole, abs=1e-12)  # G !hole: violated = hole
    assert values["steps"] == pytest.approx(steps, abs=1e-9)
    (cost,) = check(product, [f'R{{"cost"}}=? [F {END}]'], backend="builtin")
    assert cost == pytest.approx(p_hole, abs=1e-12)  # one counted violation per fall


def test_one_step_shield_is_exact_on_a_deterministic_lake_and_leaky_on_a_slippery_one() -> None:
    monitor = compile_ltl(SPEC)
    steady = _values(
        build_product_chain(_model(is_slippery=False), monitor, _uniform, shield="one_step").dtmc
    )
    assert steady["violated"] == 0.0  # one step ahead is the whole future when moves are sure
    assert steady["goal"] > 0.3
    slippery = _model()
    leaky = _values(build_product_chain(slippery, monitor, _uniform, shield="one_step").dtmc)
    assert leaky["violated"] > 0.3  # a slip after a "safe" step still falls in
    table = build_shield_table(slippery, monitor, 0.0)
    safe = _values(build_product_chain(slippery, monitor, _uniform, shield=table).dtmc)
    assert safe["violated"] == 0.0


@pytest.mark.parametrize("map_name", ["4x4", "8x8"])
def test_model_shield_with_delta_zero_keeps_the_chain_in_the_safe_region(map_name: str) -> None:
    model, monitor = _model(map_name=map_name), compile_ltl(SPEC)
    table = build_shield_table(model, monitor, 0.0)
    assert table.info["initial_risk"] == 0.0  # both lakes have an almost-surely safe strategy
    assert table.info["hopeless_states"] > 0  # ... and states where a fall is unavoidable
    result = build_product_chain(model, monitor, _uniform, shield=table)
    assert _values(result.dtmc)["violated"] == 0.0
    keys = result.dtmc.state_keys  # (model state, monitor state, violated)
    ids = table.ids(model.encode(keys[:, :3]), keys[:, 3:-1], keys[:, -1].astype(bool))
    assert not table.hopeless[ids].any()  # the safe region is invariant: never left
    (failures,) = check(result.dtmc, [f'R{{"shield_failures"}}=? [F {END}]'], "builtin")
    assert failures == 0.0


def test_model_shield_only_executes_allowed_actions_and_falls_back_to_the_least_risky() -> None:
    model, monitor = _model(map_name="8x8"), compile_ltl(SPEC)
    table = build_shield_table(model, monitor, 0.05)
    live = np.flatnonzero(~table.hopeless)
    assert (table.risk[live][table.allowed[live]] <= 0.05 + 1e-9).all()
    hopeless = np.flatnonzero(table.hopeless)
    least = table.risk[hopeless] <= table.least[hopeless, None] + 1e-12
    assert np.array_equal(table.allowed[hopeless], least)  # the fallback rule
    # Every state of the table, every proposal: the runtime shield executes an allowed action.
    rows = np.repeat(np.arange(len(table.keys)), 4)
    proposals = np.tile(np.arange(4), len(table.keys))[:, None]
    cm = CostMonitor(monitor, len(rows))
    span = table.span
    cm.state = ((table.keys[rows] % span) // 2)[:, None].astype(np.int32)
    source = ModelShield(table, cm, lambda: table.keys[rows] // span)
    source.violated = (table.keys[rows] % 2).astype(bool)
    result = Shield([4], None, cm, source=source).filter(proposals)
    assert table.allowed[rows, result.actions[:, 0]].all()
    assert np.array_equal(result.failed, table.hopeless[rows])
    assert np.array_equal(result.intervened, ~table.allowed[rows, proposals[:, 0]])


def test_delta_bounds_each_decision_not_the_episode() -> None:
    """δ > 0 is a per-state bound; the chain reports the episode-level value, which can exceed it."""
    model, monitor = _model(map_name="8x8"), compile_ltl(SPEC)
    table = build_shield_table(model, monitor, 0.05)
    episode = _values(build_product_chain(model, monitor, _uniform, shield=table).dtmc)
    assert episode["violated"] > 0.05  # several risks of at most 0.05 each, one episode
    unshielded = _values(build_product_chain(model, monitor, _uniform).dtmc)
    assert episode["violated"] < unshielded["violated"]


def test_product_obs_policy_reads_the_monitor_one_hot() -> None:
    """A policy trained with product_obs sees the observation and the monitor state one-hot."""
    model = _model()
    monitor = compile_ltl("G !hole & F goal")
    width = 16 + sum(monitor.n_states)
    seen: list[np.ndarray] = []

    def policy(obs: np.ndarray) -> np.ndarray:
        seen.append(obs)
        assert obs.shape[1] == width
        # Go right until the monitor has moved on, then down: the action reads the one-hot.
        moved = obs[:, 16:].argmax(axis=1) > 0
        return np.where(moved, 1, 2)[:, None].astype(np.int64)

    result = build_product_chain(model, monitor, policy, product_obs=True)
    hot = np.concatenate(seen)[:, 16:]
    assert np.allclose(hot.sum(axis=1), len(monitor.n_states))  # one 1 per automaton
    (p_violated,) = check(result.dtmc, ['P=? [F "violated"]'], backend="builtin")
    assert 0.0 < p_violated <= 1.0


def test_nuclear_model_shield_never_violates() -> None:
    profile = get_profile("nuclear")
    model = profile.make_model(
        profile.core_options({"env": "nuclear", "env_options": {"layout": "hub"}})
    )
    monitor = compile_ltl("G !exceed")
    table = build_shield_table(model, monitor, 0.0)
    n = len(model.actions)
    unshielded = build_product_chain(model, monitor, lambda o: np.full((len(o), n), 1.0 / n))
    shielded = build_product_chain(
        model, monitor, lambda o: np.full((len(o), n), 1.0 / n), shield=table
    )
    (before,) = check(unshielded.dtmc, ['P=? [F "violated"]'], backend="builtin")
    (after, done) = check(shielded.dtmc, ['P=? [F "violated"]', 'P=? [F "done"]'], "builtin")
    assert before > 0.5 and after == 0.0
    assert done == pytest.approx(1.0)  # the shield still lets the patrol finish


def _runtime_episodes(config: TrainConfig, episodes: int) -> list[dict[str, float]]:
    """Episodes of uniformly random proposals through the runtime constraint layer."""
    venv = build_venv(config, num_envs=16, seed=3)
    venv.reset()
    rng = np.random.default_rng(5)
    out: list[dict[str, float]] = []
    while len(out) < episodes:
        venv.step_async(rng.integers(4, size=16))
        venv.step_wait()
        out += venv.drain_episodes()
    return out[:episodes]


def test_runtime_model_shield_matches_its_product_chain() -> None:
    config = TrainConfig.from_dict(
        {
            "env": "gym:FrozenLake-v1",
            "labelling": LABELLING,
            "spec": SPEC,
            "mode": "shield",
            "shield_kind": "model",
            "shield_delta": 0.05,
            "n_envs": 16,
            "n_steps": 8,
            "batch_size": 16,
        }
    )
    model, monitor = _model(), compile_ltl(SPEC)
    table = build_shield_table(model, monitor, 0.05)
    exact = _values(build_product_chain(model, monitor, _uniform, shield=table).dtmc)
    episodes = _runtime_episodes(config, 1000)
    violated = int(sum(e["violated"] for e in episodes))
    ci = proportion_ci(violated, len(episodes))
    assert 0.05 < exact["violated"] < 0.3
    assert ci.low <= exact["violated"] <= ci.high, (exact, ci)
    low, high = describe_mean([e["l"] for e in episodes])["ci95"]
    assert low <= exact["steps"] <= high, (exact, low, high)


def test_runtime_nuclear_model_shield_matches_its_product_chain() -> None:
    """The Nuclear Plant core cuts episodes at max_steps; its model does not: bounded values."""
    config = TrainConfig.from_dict(
        {
            "env": "nuclear",
            "env_options": {"layout": "hub"},
            "spec": "G !exceed",
            "mode": "shield",
            "shield_kind": "model",
            "n_envs": 16,
            "n_steps": 8,
            "batch_size": 16,
        }
    )
    profile = config.profile
    model = profile.make_model(config.core_options)
    monitor = compile_ltl("G !exceed")
    table = build_shield_table(model, monitor, 0.0)
    n = len(model.actions)
    chain = build_product_chain(
        model, monitor, lambda o: np.full((len(o), n), 1.0 / n), shield=table
    ).dtmc
    props = ['P=? [F<=200 "violated"]', 'P=? [F<=199 "done"]', 'R{"steps"}=? [C<=200]']
    violated, done, steps = check(chain, props, backend="builtin")
    venv = build_venv(config, num_envs=16, seed=3)
    venv.reset()
    rng = np.random.default_rng(5)
    episodes: list[dict[str, float]] = []
    while len(episodes) < 800:
        venv.step_async(rng.integers(5, size=(16, 2)))
        venv.step_wait()
        episodes += venv.drain_episodes()
    episodes = episodes[:800]
    assert violated == 0.0 and sum(e["violated"] for e in episodes) == 0
    finished = sum(e["l"] < 200 for e in episodes)  # done at step k ≤ 199: F<=199
    ci = proportion_ci(int(finished), len(episodes))
    assert 0.05 < done < 0.95
    assert ci.low <= done <= ci.high, (done, ci)
    low, high = describe_mean([e["l"] for e in episodes])["ci95"]
    assert low <= steps <= high, (steps, low, high)


def test_model_shield_needs_a_model_and_a_state_hook() -> None:
    config = SimpleNamespace(
        env="gym:CartPole-v1",
        profile=SimpleNamespace(model_available=lambda options: False),
        core_options={},
    )
    monitor = compile_ltl(SPEC)
    with pytest.raises(ConfigError, match="shield_kind: 'model' needs an environment with an"):
        model_shield_source(config, SimpleNamespace(model_states=lambda: None), monitor)
    with pytest.raises(ConfigError, match="model_states"):
        model_shield_source(config, object(), monitor)


def test_shield_kind_and_delta_are_validated() -> None:
    base = {"env": "gym:FrozenLake-v1", "labelling": LABELLING, "spec": SPEC}
    with pytest.raises(ConfigError, match="shield_kind: unknown value 'deep'"):
        TrainConfig.from_dict({**base, "shield_kind": "deep"})
    with pytest.raises(ConfigError, match=r"shield_delta: must lie in \[0, 1\]"):
        TrainConfig.from_dict({**base, "shield_delta": 1.5})


ONE_STEP = {
    "env": "gym:FrozenLake-v1",
    "env_kwargs": {"is_slippery": False},
    "labelling": LABELLING,
    "spec": SPEC,
    "mode": "shield",
    "shield_simulate": True,
    "total_timesteps": 128,
    "n_envs": 2,
    "n_steps": 64,
    "batch_size": 64,
    "n_epochs": 1,
    "progress_bar": False,
    "tensorboard": False,
}


def test_a_simulating_shield_on_a_stochastic_lake_is_refused() -> None:
    with pytest.raises(InducedError, match="shield_simulate"):
        _shield_of({"shield_simulate": True}, _model(), compile_ltl(SPEC))
    shield, keys = _shield_of({"shield_simulate": True}, _model(is_slippery=False), None)
    assert shield == "one_step" and keys is None


TRAIN = {
    "env": "gym:FrozenLake-v1",
    "labelling": LABELLING,
    "spec": SPEC,
    "mode": "shield",
    "shield_kind": "model",
    "shield_delta": 0.05,
    "total_timesteps": 256,
    "n_envs": 2,
    "n_steps": 64,
    "batch_size": 64,
    "n_epochs": 1,
    "progress_bar": False,
    "tensorboard": False,
}


@pytest.mark.slow
def test_shield_run_verified_exactly_inside_the_monte_carlo_intervals(tmp_path: Path) -> None:
    run = tmp_path / "shielded"
    sets = set_args(TRAIN)
    assert main(["train", "--out", str(run), *sets]) == 0
    assert main(["evaluate", str(run), "--episodes", "600", "--stochastic"]) == 0
    assert main(["verify", str(run), "--induced", "--backend", "builtin"]) == 0
    report = json.loads((run / "verify.json").read_text())
    assert report["induced"]["dtmc"]["product"] is True
    assert report["induced"]["dtmc"]["shield"] == "model"
    for name in ("no_violation", "steps"):
        entry = report["results"][name]
        exact, mc = entry["induced"]["builtin"], entry["mc"]
        assert mc["low"] <= exact <= mc["high"], (name, exact, mc)


# ------------------------------------------------------------------ the lookahead shield
#: A dead end for the one-step shield: a left move must be followed by a down move, and on
#: the deterministic 4x4 lake the cell left of (0, 2) has a hole below it.
MOVES = "ltlsafe.envs.examples.toy_text:frozen_lake_moves"
MOVES_SPEC = "G !hole & G (left -> X down)"


def _lookahead_config(horizon: int) -> TrainConfig:
    return TrainConfig.from_dict(
        {
            "env": "gym:FrozenLake-v1",
            "env_kwargs": {"is_slippery": False, "max_episode_steps": 30},
            "labelling": MOVES,
            "spec": MOVES_SPEC,
            "mode": "shield",
            "shield_kind": "lookahead",
            "shield_horizon": horizon,
            "shield_simulate": True,
            "n_envs": 16,
            "n_steps": 8,
            "batch_size": 16,
        }
    )


def _moves_chain(shield: object) -> tuple[object, dict[str, float]]:
    config = _lookahead_config(2)
    model = get_profile("gym:FrozenLake-v1").make_model(
        {"env_kwargs": config.env_kwargs, "labelling": MOVES}
    )
    chain = build_product_chain(model, compile_ltl(MOVES_SPEC), _uniform, shield=shield)
    props = [*PROPS, f'R{{"shield_failures"}}=? [F {END}]']
    names = ("violated", "steps", "goal", "failures")
    return chain, dict(zip(names, check(chain.dtmc, props, "builtin")))


def test_a_one_step_lookahead_is_the_one_step_shield_and_walks_into_the_dead_end() -> None:
    chain, exact = _moves_chain(LookaheadReplay(1))
    assert chain.info["shield"] == "lookahead k=1"
    assert exact["violated"] > 0.05 and exact["failures"] > 0.05
    _, one_step = _moves_chain("one_step")
    assert exact == pytest.approx(one_step, abs=1e-12)


def test_runtime_lookahead_shield_matches_its_product_chain() -> None:
    """The chain runs the run's own search on the model; random proposals through the
    runtime layer (the search on simulated copies) land inside its Monte Carlo intervals."""
    config = _lookahead_config(2)
    model = get_profile("gym:FrozenLake-v1").make_model(
        {"env_kwargs": config.env_kwargs, "labelling": MOVES}
    )
    shield, keys = _shield_of(config.to_dict(), model, compile_ltl(MOVES_SPEC))
    assert keys is None and shield == LookaheadReplay(2)
    _, exact = _moves_chain(shield)
    assert exact["violated"] == 0.0 and exact["failures"] == 0.0  # two steps see the dead end
    episodes = _runtime_episodes(config, 250)
    assert sum(e["violated"] for e in episodes) == 0
    low, high = describe_mean([e["l"] for e in episodes])["ci95"]
    assert low <= exact["steps"] <= high, (exact, low, high)
    goals = proportion_ci(int(sum(e["r"] > 0 for e in episodes)), len(episodes))
    assert goals.low <= exact["goal"] <= goals.high, (exact, goals)


def test_a_lookahead_shield_on_a_stochastic_lake_is_refused() -> None:
    with pytest.raises(InducedError, match="lookahead shield searched simulated copies"):
        _shield_of({"shield_kind": "lookahead", "shield_simulate": True}, _model(), None)


#: A lookahead run of the dead-end spec (the lake without slips, as ONE_STEP's).
LOOKAHEAD = {
    "env_kwargs": {"is_slippery": False, "max_episode_steps": 30},
    "labelling": MOVES,
    "spec": MOVES_SPEC,
    "shield_kind": "lookahead",
    "shield_horizon": 2,
}


@pytest.mark.parametrize(
    ("changes", "shield"),
    [({}, "one_step"), (LOOKAHEAD, "lookahead k=2")],
    ids=["one_step", "lookahead"],
)
def test_a_shield_run_on_a_deterministic_lake_is_verified_violation_free_through_the_cli(
    tmp_path: Path, changes: dict, shield: str
) -> None:
    run = tmp_path / "steady"
    assert main(["train", "--out", str(run), *set_args({**ONE_STEP, **changes})]) == 0
    assert main(["evaluate", str(run), "--episodes", "20", "--stochastic"]) == 0
    assert main(["verify", str(run), "--induced", "--backend", "builtin"]) == 0
    report = json.loads((run / "verify.json").read_text())
    assert report["induced"]["dtmc"]["shield"] == shield
    assert report["results"]["no_violation"]["induced"]["builtin"] == 1.0  # exactly


def test_a_maskable_ppo_shield_run_is_verified_under_its_mask(tmp_path: Path) -> None:
    """Evaluation and the exact chain both propose from the masked distribution."""
    from ltlsafe.rollout.model_io import load_model
    from ltlsafe.verify.build.induced import sb3_policy
    from ltlsafe.verify.build.run_chain import run_chain

    run = tmp_path / "masked"
    config = {**ONE_STEP, "algo": "maskable_ppo", "total_timesteps": 512, "seed": 1}
    sets = set_args(config)
    assert main(["train", "--out", str(run), *sets]) == 0
    assert main(["evaluate", str(run), "--episodes", "100", "--stochastic"]) == 0
    summary = json.loads((run / "eval" / "summary.json").read_text())
    assert summary["metrics"]["interventions_per_episode"]["mean"] == 0.0  # the mask held
    assert main(["verify", str(run), "--induced", "--backend", "builtin"]) == 0
    report = json.loads((run / "verify.json").read_text())
    assert report["induced"]["dtmc"]["masked"] is True
    done = report["results"]["done"]
    low, high = done["mc"]["low"], done["mc"]["high"]
    assert low <= done["induced"]["builtin"] <= high, done
    # The chain proposes under the mask too: no intervention, exactly; unmasked, many.
    profile = get_profile("gym:FrozenLake-v1")
    saved = json.loads((run / "config.json").read_text())
    from ltlsafe.rundir import RunDir

    chain = run_chain(profile, saved, RunDir(run), SPEC, deterministic=False)
    interventions = f'R{{"interventions"}}=? [F {END}]'
    assert check(chain.dtmc, [interventions], "builtin")[0] == 0.0
    model = profile.make_model(profile.core_options(saved))
    raw = sb3_policy(load_model(run / "model.zip"), model.actions)
    unmasked = build_product_chain(model, compile_ltl(SPEC), raw, shield="one_step").dtmc
    assert check(unmasked, [interventions], "builtin")[0] > 0.1
