"""Bring your own environment: MiniGrid end to end, highway-env through the constraint layer.

Both need the optional ``envs`` extra (``pip install 'ltlsafe[envs]'``) and skip, saying so,
without it. Nothing is downloaded: MiniGrid and highway-env generate their worlds.

* MiniGrid (CI runs it): train a shield run on ``MiniGrid-LavaGapS7-v0`` for a few thousand
  steps (deepcopy shield) → evaluate → verify with the example's abstraction → a sweep of
  two cells (none, penalty) → the generic report.
* highway-env (slow): a few steps of ``highway-fast-v0`` through the constraint layer, the
  ``crashed`` label read from ``info`` by the default labelling.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from ltlsafe.cli import main

EXTRA = "the optional envs extra is not installed (pip install 'ltlsafe[envs]')"
HOOKS = "ltlsafe.envs.examples.minigrid"

BASE = {
    "env": "gym:MiniGrid-LavaGapS7-v0",
    "env_kwargs": {"max_steps": 40},  # short episodes: a test, not a study
    "wrappers": ["minigrid.wrappers:ImgObsWrapper"],
    "labelling": f"{HOOKS}:labels",
    "abstraction": f"{HOOKS}:cell_and_direction",
    "spec": "G !lava & F goal",
    "shield_simulate": True,
    "policy": "MlpPolicy",
    "total_timesteps": 1024,
    "n_envs": 4,
    "n_steps": 64,
    "batch_size": 128,
    "n_epochs": 1,
    "progress_bar": False,
    "tensorboard": False,
}


def test_minigrid_train_evaluate_verify_sweep_report(tmp_path: Path) -> None:
    pytest.importorskip("minigrid", reason=EXTRA)
    run = tmp_path / "shield"
    sets = [f"{k}={json.dumps(v)}" for k, v in {**BASE, "mode": "shield"}.items()]
    assert main(["train", "--out", str(run), *(a for s in sets for a in ("--set", s))]) == 0
    assert main(["evaluate", str(run), "--episodes", "12", "--stochastic"]) == 0
    frame = __import__("pandas").read_parquet(run / "eval" / "trajectories.parquet")
    assert {"obs_0", "obs_146", "action_0", "label:lava", "label:agent_x"} <= set(frame.columns)
    assert "obs_147" not in frame.columns  # the 7x7x3 view, flattened
    assert not frame["label:lava"].any()  # the deepcopy shield never steps into lava

    assert main(["verify", str(run), "--backend", "builtin"]) == 0  # the config's abstraction
    report = json.loads((run / "verify.json").read_text())
    assert report["abstraction"] == f"{HOOKS}:cell_and_direction"
    results = report["results"]
    assert results["ever_lava"]["trajectory"]["builtin"] == 0.0
    for name in ("steps", "cost"):  # flow conservation: the DTMC's totals are the sample means
        assert results[name]["trajectory"]["builtin"] == pytest.approx(results[name]["mc"]["value"])

    sweep = {
        "experiment": "minigrid_test",
        "description": "two cells of the MiniGrid example",
        "base": {**BASE, "total_timesteps": 512},
        "evaluate": {"episodes": 8, "deterministic": False, "seed": 7},
        "verify": {
            "enabled": True,
            "abstraction": f"{HOOKS}:cell_and_direction",
            "backends": ["builtin"],
        },
        "seeds": [0],
        "grid": [{"name": "modes", "product": {"mode": ["none", "penalty"]}}],
    }
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(sweep))
    out = tmp_path / "sweep"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "1", "--no-display"]) == 0
    assert main(["report", str(out)]) == 0
    tables = (out / "tables.md").read_text()
    assert "Outcomes per constraint mode" in tables and "Table 1" not in tables
    claims = json.loads((out / "claims.json").read_text())
    assert [c["claim"] for c in claims] == ["Mode penalty violates the spec less than mode none."]
    html = (out / "report.html").read_text()
    assert "the paper's Tables" not in html and "id='fig-learning_curves'" in html
    assert (out / "figures" / "episode.gif").is_file()  # MiniGrid renders rgb_array


@pytest.mark.slow
def test_subproc_copies_step_as_the_dummy_ones() -> None:
    pytest.importorskip("minigrid", reason=EXTRA)
    from ltlsafe.config import TrainConfig, make_core

    steps = []
    for vec_env in ("dummy", "subproc"):
        config = TrainConfig.from_dict({**BASE, "vec_env": vec_env, "n_envs": 2, "batch_size": 64})
        core = make_core(config)
        obs = [core.reset(seed=3)]
        rng = np.random.default_rng(0)
        for _ in range(50):
            out = core.step(rng.integers(0, 3, size=(2, 1)))
            done = out[2] | out[3]
            obs += [out[0], out[4]["agent_x"], core.reset_where(done)]
        core.close()
        steps.append(obs)
    assert all(np.array_equal(a, b) for a, b in zip(*steps))


@pytest.mark.slow
def test_highway_steps_through_the_constraint_layer() -> None:
    pytest.importorskip("highway_env", reason=EXTRA)
    from ltlsafe.config import TrainConfig
    from ltlsafe.rollout.venv import build_venv

    config = TrainConfig.from_dict(
        {
            "env": "gym:highway-fast-v0",
            "spec": "G !crashed",
            "mode": "penalty",
            "n_envs": 2,
            "batch_size": 64,
        }
    )
    assert {"crashed", "speed"} <= set(config.check_environment())
    venv = build_venv(config, seed=0)
    venv.reset()
    crashes = cost = 0.0
    for _ in range(8):
        venv.step(np.array([3, 4]))  # FASTER, SLOWER: meta-actions of DiscreteMetaAction
        record = venv.record
        crashes += float(np.sum(record.labels["crashed"]))
        cost += float(np.sum(record.cost))
        assert np.allclose(
            record.reward, record.env_reward - config.resolved_penalty_coef * record.cost
        )
    assert cost == crashes  # G !crashed counts one violation per crashed step
    venv.close()


def test_the_minigrid_key_keeps_layouts_apart_and_reads_old_tables() -> None:
    import pandas as pd

    from ltlsafe.envs.examples.minigrid import cell_and_direction

    # Two episodes of two rows each, the agent at one pose; a row's key is the state the
    # previous step led to, so each episode's first row gets the start key -1.
    pose = {
        "episode": [0, 0, 1, 1],
        "label:agent_x": [1.0] * 4,
        "label:agent_y": [2.0] * 4,
        "label:agent_dir": [0.0] * 4,
    }
    two_layouts = pd.DataFrame(
        {**pose, "label:gap_x": [3.0, 3.0, 4.0, 4.0], "label:gap_y": [2.0] * 4}
    )
    same_layout = pd.DataFrame({**pose, "label:gap_x": [3.0] * 4, "label:gap_y": [2.0] * 4})
    keys = cell_and_direction(two_layouts)
    assert keys[0] == keys[2] == -1  # episode starts share the start key
    assert keys[1] != keys[3]  # one pose, two layouts: two states
    assert len(set(cell_and_direction(same_layout))) == 2  # the start and the one pose
    old = cell_and_direction(pd.DataFrame(pose))  # recorded before the gap labels
    assert list(old) == [-1, (1 * 64 + 2) * 4 + 0] * 2
