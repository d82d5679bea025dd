"""Bad input and faults in ``train`` / ``evaluate``: exit status 2, one line, no partial run."""

from __future__ import annotations

import json
import os
import shutil
import zipfile
from pathlib import Path

import pytest

from ltlsafe.cli import main
from ltlsafe.config import MAX_SEED, TrainConfig
from ltlsafe.errors import ConfigError
from ltlsafe.rundir import MODEL_FILES, RunDir

TINY = [
    "total_timesteps=64",
    "n_envs=2",
    "n_steps=16",
    "batch_size=32",
    "n_epochs=1",
    "env_options.max_steps=20",
    "progress_bar=false",
    "tensorboard=false",
]


def _train_args(out: Path, *extra: str) -> list[str]:
    args = ["train", "--out", str(out)]
    for item in (*TINY, *extra):
        args += ["--set", item]
    return args


def _one_line_error(capsys: pytest.CaptureFixture[str], command: str) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"ltlsafe {command}: error: ")
    return lines[0]


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One tiny trained and evaluated run (copied by the tests that change it)."""
    run = tmp_path_factory.mktemp("trained") / "run"
    assert main(_train_args(run)) == 0
    assert main(["evaluate", str(run), "--episodes", "2"]) == 0
    return run


def _copy(run: Path, tmp_path: Path, name: str = "run") -> Path:
    target = tmp_path / name
    shutil.copytree(run, target)
    return target


# ---------------------------------------------------------------- item 2: train --out RUN
def test_train_into_an_existing_run_is_refused(
    trained: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = _copy(trained, tmp_path)
    (run / "dtmc").mkdir()
    (run / "verify.json").write_text("{}")
    before = {p.name: p.stat().st_mtime_ns for p in run.iterdir()}
    assert main(_train_args(run)) == 2
    line = _one_line_error(capsys, "train")
    assert str(run) in line and "--force" in line and "another folder" in line
    assert {p.name: p.stat().st_mtime_ns for p in run.iterdir()} == before  # untouched


def test_train_force_clears_the_old_runs_results(
    trained: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = _copy(trained, tmp_path)
    (run / "dtmc").mkdir()
    (run / "dtmc" / "trajectory.tra").write_text("1 1\n0 0 1\n")
    (run / "verify.json").write_text("{}")
    (run / "DONE").write_text("old\n")
    (run / "notes.txt").write_text("mine")  # not a run file: stays
    assert main([*_train_args(run, "seed=5"), "--force"]) == 0
    names = {p.name for p in run.iterdir()}
    assert {"config.json", "run.json", "progress.csv", "model.zip", "notes.txt"} <= names
    assert not names & {"eval", "dtmc", "verify.json", "DONE"}
    assert json.loads((run / "config.json").read_text())["seed"] == 5


def test_an_empty_folder_or_a_sweeps_cell_folder_is_not_a_run(tmp_path: Path) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "cell.json").write_text("{}")  # a sweep writes this before the cell trains
    assert RunDir(empty).model_files() == []
    assert RunDir(empty).prepare() is False
    assert "DONE" in MODEL_FILES and "cell.json" not in MODEL_FILES


# ---------------------------------------------------------------- item 9: output paths
def test_train_out_is_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    assert main(_train_args(blocker)) == 2
    assert f"{str(blocker)!r} is a file, not a run folder" in _one_line_error(capsys, "train")
    assert main(_train_args(blocker / "run")) == 2
    assert f"{str(blocker)!r} is a file, not a folder" in _one_line_error(capsys, "train")
    assert blocker.read_text() == "x"


@pytest.mark.slow
def test_train_on_a_full_disk_leaves_no_run(
    small_fs, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    disk = small_fs.mount(40)  # room for config.json and progress.csv, not for model.zip
    run = disk / "run"
    assert main(_train_args(run)) == 2
    line = _one_line_error(capsys, "train")
    assert "No space left on device" in line and "run/" in line
    assert not run.exists()


@pytest.mark.slow
def test_train_on_a_read_only_disk(small_fs, capsys: pytest.CaptureFixture[str]) -> None:
    disk = small_fs.mount(1024, read_only=True)
    assert main(_train_args(disk / "run")) == 2
    assert "Read-only file system" in _one_line_error(capsys, "train")
    assert list(disk.iterdir()) == []


@pytest.mark.slow
def test_evaluate_on_a_full_disk_leaves_no_eval_folder(
    trained: Path, small_fs, capsys: pytest.CaptureFixture[str]
) -> None:
    disk = small_fs.mount(64)
    run = disk / "run"
    run.mkdir()
    for name in ("config.json", "run.json"):
        shutil.copy(trained / name, run / name)
    os.symlink(trained / "model.zip", run / "model.zip")  # the model needs no room here
    small_fs.fill(disk)
    assert main(["evaluate", str(run), "--episodes", "20"]) == 2
    line = _one_line_error(capsys, "evaluate")
    assert "No space left on device" in line and "eval/trajectories.parquet" in line
    assert not (run / "eval").exists()


# ---------------------------------------------------------------- item 9: config files
def test_binary_config_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = tmp_path / "binary.yaml"
    config.write_bytes(bytes(range(256)) * 4)
    assert main(["train", "--config", str(config), "--out", str(tmp_path / "run")]) == 2
    assert "binary.yaml is not a text file" in _one_line_error(capsys, "train")
    assert not (tmp_path / "run").exists()


def test_batch_size_one_is_a_config_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(_train_args(tmp_path / "run", "batch_size=1")) == 2
    assert "batch_size: must be an integer >= 2, got 1" in _one_line_error(capsys, "train")
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ('{"env": "serving", "seed": ', "config.json' is not valid JSON"),
        ("[1, 2]", "config.json' must hold a JSON object"),
        ('{"env": 5}', "env: expected str, got 5"),
        ('{"seed": 1e400}', "seed: expected int, got inf"),
        ('{"net_arch": [64, "a"]}', "net_arch: expected list[int]"),
    ],
)
def test_evaluate_with_a_corrupt_config_json(
    trained: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str, message: str
) -> None:
    run = _copy(trained, tmp_path)
    (run / "config.json").write_text(content)
    assert main(["evaluate", str(run), "--episodes", "2"]) == 2
    assert message in _one_line_error(capsys, "evaluate")


def test_binary_config_json_in_evaluate(
    trained: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = _copy(trained, tmp_path)
    (run / "config.json").write_bytes(b"\xff\xfe\x00garbage" * 10)
    assert main(["evaluate", str(run), "--episodes", "2"]) == 2
    assert "config.json' is not valid JSON" in _one_line_error(capsys, "evaluate")


# ---------------------------------------------------------------- item 9: seeds
def test_seed_above_32_bits_in_train(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(_train_args(tmp_path / "run", f"seed={MAX_SEED + 1}")) == 2
    assert f"seed: must lie in [0, {MAX_SEED}]" in _one_line_error(capsys, "train")
    assert not (tmp_path / "run").exists()


def test_negative_evaluation_seed(
    trained: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = _copy(trained, tmp_path)
    assert main(["evaluate", str(run), "--episodes", "2", "--seed", "-1"]) == 2
    assert "seed: must be >= 0, got -1" in _one_line_error(capsys, "evaluate")


def test_default_evaluation_seed_of_the_largest_training_seed(tmp_path: Path) -> None:
    # The default evaluation seed is the training seed + 10^6, above 2^32 - 1 here.
    run = tmp_path / "run"
    assert main(_train_args(run, f"seed={MAX_SEED}")) == 0
    assert main(["evaluate", str(run), "--episodes", "2"]) == 0
    summary = json.loads((run / "eval" / "summary.json").read_text())
    assert summary["seed"] == MAX_SEED + 1_000_000


# ---------------------------------------------------------------- item 9: model.zip
def _damaged_models(good: Path, tmp_path: Path) -> dict[str, Path]:
    data = good.read_bytes()
    out = {}
    for name, content in (
        ("empty", b""),
        ("garbage", b"not a zip at all\n" * 50),
        ("truncated", data[: len(data) // 2]),
        ("tail-cut", data[:-100]),
    ):
        out[name] = tmp_path / f"{name}.zip"
        out[name].write_bytes(content)
    flipped = bytearray(data)
    flipped[200] ^= 0xFF  # inside the first member: its checksum fails
    out["flipped"] = tmp_path / "flipped.zip"
    out["flipped"].write_bytes(bytes(flipped))
    other = tmp_path / "other.zip"
    with zipfile.ZipFile(other, "w") as archive:
        archive.writestr("hello.txt", "a zip, but not a model")
    out["other"] = other
    return out


def test_load_model_rejects_damaged_files_in_one_line(trained: Path, tmp_path: Path) -> None:
    from ltlsafe.rollout.model_io import load_model

    for name, path in _damaged_models(trained / "model.zip", tmp_path).items():
        with pytest.raises(ConfigError) as info:
            load_model(path)
        message = str(info.value)
        assert "\n" not in message and str(path) in message, (name, message)
        assert "train the run again" in message, (name, message)
    with pytest.raises(ConfigError, match="does not exist"):
        load_model(tmp_path / "missing.zip")


def test_load_model_checks_the_spaces(trained: Path) -> None:
    from ltlsafe.rollout.model_io import load_model
    from ltlsafe.rollout.venv import build_venv

    config = TrainConfig.from_dict(json.loads((trained / "config.json").read_text()))
    assert load_model(trained / "model.zip", env=build_venv(config, num_envs=2)) is not None
    product = build_venv(config.replace(product_obs=True), num_envs=2)
    with pytest.raises(ConfigError, match=r"trained on observations Box\(19,\).*Box\(22,\)"):
        load_model(trained / "model.zip", env=product)


# ---------------------------------------------------------------- item 12: the env key
@pytest.mark.parametrize("env", ["serving", "ltlsafe/ServingRobots-v0"])
def test_env_key_takes_the_name_or_the_gymnasium_id(env: str) -> None:
    config = TrainConfig.from_dict({"env": env})
    assert config.profile.name == "serving" and config.env_id == "ltlsafe/ServingRobots-v0"
    config.check_environment()
