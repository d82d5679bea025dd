"""``ltlsafe verify RUN`` and ``verify_run``: files, layout, errors, the induced chain."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from ltlsafe.cli import main
from ltlsafe.rundir.trajectories import write_trajectories
from ltlsafe.testing import synthetic_random_walk
from ltlsafe.verify.model import prism_io
from ltlsafe.verify.pipeline import verify_run


def _serving_like_run(tmp_path, episodes: int = 80):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(
        json.dumps({"env": "serving", "env_options": {"max_steps": 25}, "spec": "G !collision"})
    )
    df = synthetic_random_walk(episodes, length=6, max_steps=25, seed=7)
    meta = {"env_id": "ltlsafe/ServingRobots-v0", "spec": "G !collision", "policy": "random"}
    write_trajectories(df, run / "eval" / "trajectories.parquet", meta)
    return run, df


def test_cli_writes_verify_json_and_dtmc_files(tmp_path, capsys):
    run, df = _serving_like_run(tmp_path)
    status = main(["verify", str(run), "--backend", "builtin", "--prop", 'P=? [F<=5 "done"]'])
    assert status == 0
    out = capsys.readouterr().out
    assert "steps" in out and "trajectory DTMC (exact)" in out
    result = json.loads((run / "verify.json").read_text())
    assert result["abstraction"] == "exact"
    assert result["backends"] == ["builtin"]
    assert set(result["properties"]) >= {"steps", "collisions", "battery", "no_collision", "spec"}
    assert "prop1" in result["properties"]
    steps = result["results"]["steps"]
    mean_len = df.groupby("episode").size().mean()
    assert steps["trajectory"]["builtin"] == pytest.approx(mean_len, rel=1e-9)
    assert steps["mc"]["value"] == pytest.approx(mean_len)
    assert steps["mc"]["low"] < mean_len < steps["mc"]["high"]
    assert "interval" not in steps["trajectory"]  # totals keep their Monte Carlo interval
    no_collision = result["results"]["no_collision"]
    lo, hi = no_collision["trajectory"]["interval"]
    assert 0.0 <= lo <= no_collision["trajectory"]["builtin"] <= hi <= 1.0
    assert result["trajectory"]["dtmc"]["episodes"] == 80
    assert result["induced"] is None
    files = result["trajectory"]["files"]
    for name in (files["tra"], files["lab"], files["pm"], files["props"], *files["srew"].values()):
        assert (run / "dtmc" / name).is_file()
    assert result["timings"]["total_seconds"] > 0


def test_backends_agree_and_abstraction_is_used(tmp_path):
    run, _ = _serving_like_run(tmp_path)
    result = verify_run(run, abstraction="grid:2@0", backends=("storm", "builtin")).to_json()
    assert result["abstraction"] == "grid:2@0"
    for name, entry in result["results"].items():
        storm, builtin = entry["trajectory"]["storm"], entry["trajectory"]["builtin"]
        assert storm == pytest.approx(builtin, rel=1e-6, abs=1e-9), name


def test_dtmc_files_load_back(tmp_path):
    from ltlsafe.verify import check

    run, _ = _serving_like_run(tmp_path)
    result = verify_run(run, backends=("builtin",), intervals=False).to_json()
    files = result["trajectory"]["files"]
    d = run / "dtmc"
    back = prism_io.read_prism_explicit(
        d / files["tra"], d / files["lab"], d / files["srew"]["steps"]
    )
    (steps,) = check(back, ['R{"steps"}=? [F ("done" | "cut")]'], backend="builtin")
    assert steps == pytest.approx(result["results"]["steps"]["trajectory"]["builtin"])


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--abstraction", "nonsense"], "allowed forms"),
        (["--prop", "P=? [F done]"], "quoted"),
        (["--induced"], "transition model"),
    ],
)
def test_cli_errors_exit_2(tmp_path, capsys, args, message):
    run, _ = _serving_like_run(tmp_path, episodes=10)
    assert main(["verify", str(run), "--backend", "builtin", *args]) == 2
    assert message in capsys.readouterr().err


def test_missing_trajectories(tmp_path, capsys):
    run = tmp_path / "empty"
    run.mkdir()
    (run / "config.json").write_text("{}")
    assert main(["verify", str(run)]) == 2
    assert "evaluate" in capsys.readouterr().err
    assert main(["verify", str(tmp_path / "nope")]) == 2


def _nuclear_random_run(tmp_path, episodes: int = 150, seed: int = 3):
    """A nuclear run evaluated with a uniformly random policy, written in the schema."""
    from ltlsafe.envs.nuclear.core import NuclearPlantCore

    core = NuclearPlantCore(episodes, max_steps=200, visit_target=2)
    rng = np.random.default_rng(seed)
    obs = core.reset(seed=seed)
    alive = np.ones(episodes, dtype=bool)
    rows = []
    for t in range(200):
        acts = rng.integers(0, 5, size=(episodes, 2))
        new_obs, reward, term, trunc, labels, extras = core.step(acts)
        idx = np.flatnonzero(alive)
        rows.append(
            pd.DataFrame(
                {
                    "episode": idx,
                    "t": t,
                    **{f"obs_{j}": obs[idx, j] for j in range(obs.shape[1])},
                    "action_0": acts[idx, 0],
                    "action_1": acts[idx, 1],
                    "reward": reward[idx],
                    "env_reward": reward[idx],
                    "cost": labels["exceed"][idx].astype(np.float32),
                    "verdict": np.zeros(idx.size, dtype=np.int8),
                    "monitor_0": np.zeros(idx.size, dtype=np.int32),
                    "terminated": term[idx],
                    "truncated": trunc[idx],
                    "intervened": False,
                    **{f"label:{k}": v[idx] for k, v in labels.items()},
                    **{k: v[idx] for k, v in extras.items()},
                }
            )
        )
        alive &= ~(term | trunc)
        obs = new_obs
        if not alive.any():
            break
    df = pd.concat(rows).sort_values(["episode", "t"], kind="stable").reset_index(drop=True)
    run = tmp_path / "nuclear"
    run.mkdir()
    (run / "config.json").write_text(
        json.dumps({"env": "nuclear", "env_options": {"visit_target": 2}})
    )
    meta = {"env_id": "ltlsafe/NuclearPlant-v0", "spec": "G !exceed", "policy": "random"}
    write_trajectories(df, run / "eval" / "random" / "trajectories.parquet", meta)
    return run


def test_induced_nuclear_run_matches_its_monte_carlo(tmp_path):
    run = _nuclear_random_run(tmp_path)
    result = verify_run(
        run, backends=("builtin",), induced=True, intervals=False, policy="random"
    ).to_json()
    induced = result["induced"]
    assert induced["dtmc"]["states"] > 1000
    assert induced["dtmc"]["deterministic"] is False
    assert (run / "eval" / "random" / "dtmc" / induced["files"]["tra"]).is_file()
    assert (run / "eval" / "random" / "verify.json").is_file() and not (
        run / "verify.json"
    ).exists()
    for name in ("steps", "battery", "radiation", "exceed"):
        entry = result["results"][name]
        value, mc = entry["induced"]["builtin"], entry["mc"]
        assert mc["low"] <= value <= mc["high"], (name, value, mc)
