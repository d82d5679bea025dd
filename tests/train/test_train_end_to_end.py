"""`ltlsafe train` + `ltlsafe evaluate` end to end: both environments, every mode, tiny budgets."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from ltlsafe.cli import main
from ltlsafe.rundir.trajectories import read_trajectories, validate_trajectories

TINY = [
    "total_timesteps=512",
    "n_envs=8",
    "n_steps=32",
    "batch_size=128",
    "n_epochs=1",
    "env_options.max_steps=30",
    "progress_bar=false",
    "tensorboard=false",
]


def _config(tmp_path: Path, env: str, mode: str) -> Path:
    path = tmp_path / f"{env}-{mode}.yaml"
    path.write_text(f"env: {env}\nmode: {mode}\nseed: 3\n")
    return path


def _train(config: Path, out: Path, extra: tuple[str, ...] = ()) -> None:
    args = ["train", "--config", str(config), "--out", str(out)]
    for item in (*TINY, *extra):
        args += ["--set", item]
    assert main(args) == 0


@pytest.mark.parametrize("env", ["serving", "nuclear"])
@pytest.mark.parametrize("mode", ["none", "penalty", "lagrangian", "shield"])
def test_train_and_evaluate_every_mode(tmp_path: Path, env: str, mode: str) -> None:
    run = tmp_path / "run"
    _train(_config(tmp_path, env, mode), run)
    for name in ("config.json", "run.json", "progress.csv", "model.zip"):
        assert (run / name).is_file(), name
    rows = list(csv.DictReader((run / "progress.csv").open()))
    assert len(rows) == 2 and int(rows[-1]["timesteps"]) == 512
    assert {"lambda", "interventions", "ep_cost_mean", "steps_per_s"} <= set(rows[0])
    if mode == "lagrangian":
        assert float(rows[-1]["lambda"]) >= 0.0
    assert json.loads((run / "run.json").read_text())["versions"]["stable-baselines3"]
    assert main(["evaluate", str(run), "--episodes", "4"]) == 0
    summary = json.loads((run / "eval" / "summary.json").read_text())
    assert summary["episodes"] == 4 and summary["mode"] == mode
    df, meta = read_trajectories(run / "eval" / "trajectories.parquet")
    validate_trajectories(df)
    assert sorted(df["episode"].unique()) == [0, 1, 2, 3]
    per_episode_cost = df.groupby("episode")["cost"].sum()
    assert summary["metrics"]["violations_per_episode"]["mean"] == pytest.approx(
        per_episode_cost.mean()
    )
    if mode == "shield":
        assert per_episode_cost.sum() == 0
    if env == "serving":  # G !collision: the cost is the number of collision steps
        np.testing.assert_array_equal(df["cost"] > 0, df["label:collision"])
    assert meta["spec"] == ("G !collision" if env == "serving" else "G !exceed")


def test_trajectory_schema_and_round_trip(tmp_path: Path) -> None:
    run = tmp_path / "run"
    _train(_config(tmp_path, "serving", "penalty"), run)
    assert main(["evaluate", str(run), "--episodes", "3", "--stochastic", "--seed", "7"]) == 0
    df, meta = read_trajectories(run / "eval" / "trajectories.parquet")
    cols = list(df.columns)
    n_obs = sum(c.startswith("obs_") for c in cols)
    assert cols[:2] == ["episode", "t"] and n_obs == 19
    assert cols[2 + n_obs : 2 + n_obs + 3] == ["action_0", "action_1", "action_2"]
    assert cols[5 + n_obs : 9 + n_obs] == ["reward", "env_reward", "cost", "verdict"]
    assert df["episode"].dtype == np.int32 and df["action_0"].dtype == np.int16
    assert df["cost"].dtype == np.float32 and df["verdict"].dtype == np.int8
    # penalty: reward = env_reward − 1.0 × cost, exactly
    np.testing.assert_allclose(df["reward"], df["env_reward"] - 1.0 * df["cost"].astype(float))
    last = df.groupby("episode").tail(1)
    assert (last["terminated"] | last["truncated"]).all()
    assert not (df.drop(last.index)[["terminated", "truncated"]].to_numpy().any())
    assert meta["seed"] == 7 and meta["deterministic"] is False and meta["episodes"] == 3
    assert meta["env_id"] == "ltlsafe/ServingRobots-v0" and meta["policy"] == "run"


def test_same_config_and_seed_give_identical_summary(tmp_path: Path) -> None:
    texts = []
    for name in ("a", "b"):
        run = tmp_path / name / "run"
        _train(_config(tmp_path, "serving", "lagrangian"), run)
        assert main(["evaluate", str(run), "--episodes", "4", "--stochastic"]) == 0
        texts.append((run / "eval" / "summary.json").read_bytes())
    assert texts[0] == texts[1]


def test_random_policy_baseline(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = _config(tmp_path, "serving", "shield")
    run = tmp_path / "random"
    assert (
        main(
            [
                "evaluate",
                str(run),
                "--random",
                "--config",
                str(config),
                "--episodes",
                "5",
                "--set",
                "env_options.max_steps=40",
            ]
        )
        == 0
    )
    summary = json.loads((run / "eval" / "random" / "summary.json").read_text())
    assert summary["policy"] == "random" and not (run / "model.zip").exists()
    assert not (run / "eval" / "summary.json").exists()  # the model's place stays empty
    assert summary["metrics"]["collisions_per_episode"]["mean"] == 0.0  # shield on
    assert "5 episodes (random" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["learning_rate=-0.001"], "learning_rate: must be a finite number > 0"),
        (["mode=magic"], "mode: unknown constraint mode 'magic'"),
        (["no_such_key=1"], "unknown key 'no_such_key'"),
        (["spec=G !explosion"], "'explosion'"),
    ],
)
def test_bad_config_fails_before_training(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], overrides: list[str], message: str
) -> None:
    out = tmp_path / "run"
    args = ["train", "--out", str(out)]
    for item in overrides:
        args += ["--set", item]
    assert main(args) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_lagrangian_evaluation_shapes_with_the_final_lambda(tmp_path: Path) -> None:
    run = tmp_path / "run"
    _train(_config(tmp_path, "serving", "lagrangian"), run, ("lagrangian_lr=5.0",))
    lam = json.loads((run / "run.json").read_text())["final_lambda"]
    assert main(["evaluate", str(run), "--episodes", "4", "--stochastic"]) == 0
    df, _ = read_trajectories(run / "eval" / "trajectories.parquet")
    np.testing.assert_allclose(df["reward"], df["env_reward"] - lam * df["cost"].astype(float))


def test_product_observation_run(tmp_path: Path) -> None:
    run = tmp_path / "run"
    _train(_config(tmp_path, "nuclear", "lagrangian"), run, ("product_obs=true",))
    assert main(["evaluate", str(run), "--episodes", "2"]) == 0
    df, _ = read_trajectories(run / "eval" / "trajectories.parquet")
    # the trajectory keeps the environment's observation; the automaton state has its own columns
    assert sum(c.startswith("obs_") for c in df.columns) == 20
    assert any(c.startswith("monitor_") for c in df.columns)


def test_reference_policies_evaluate_beside_the_model(tmp_path: Path) -> None:
    run = tmp_path / "run"
    _train(_config(tmp_path, "serving", "none"), run, ("env_options.max_steps=200",))
    assert main(["evaluate", str(run), "--episodes", "4"]) == 0
    model_summary = (run / "eval" / "summary.json").read_text()
    assert main(["evaluate", str(run), "--episodes", "16", "--policy", "heuristic"]) == 0
    heuristic = json.loads((run / "eval" / "heuristic" / "summary.json").read_text())
    assert heuristic["policy"] == "heuristic" and heuristic["deterministic"] is True
    assert heuristic["metrics"]["completion_rate"]["rate"] == 1.0
    assert heuristic["metrics"]["collisions_per_episode"]["mean"] == 0.0
    assert (run / "eval" / "summary.json").read_text() == model_summary  # untouched
    assert main(["verify", str(run), "--policy", "heuristic", "--no-intervals"]) == 0
    assert (run / "eval" / "heuristic" / "verify.json").is_file()
    assert not (run / "verify.json").exists()


def test_unknown_reference_policy_names_the_known_ones(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    _train(_config(tmp_path, "nuclear", "none"), run)
    assert main(["evaluate", str(run), "--policy", "heuristic"]) == 2
    err = capsys.readouterr().err
    assert "no reference policy 'heuristic'" in err and "\n" not in err.strip()
    assert main(["evaluate", str(run), "--policy", "../x"]) == 2


def test_a_damaged_model_is_a_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    _train(_config(tmp_path, "nuclear", "none"), run)
    assert main(["evaluate", str(run), "--episodes", "3"]) == 0
    (run / "model.zip").write_bytes(b"PK\x03\x04 not really a zip")
    capsys.readouterr()
    assert main(["evaluate", str(run), "--episodes", "3"]) == 2
    err = capsys.readouterr().err.strip()
    assert "model.zip" in err and "\n" not in err and "Traceback" not in err
    assert main(["verify", str(run), "--induced", "--no-intervals"]) == 2
    err = capsys.readouterr().err.strip()
    assert "model.zip" in err and "Traceback" not in err
