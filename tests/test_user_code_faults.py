"""Bad input from the command line fails cleanly: one line, exit 2, nothing half-written.

Each case used to end in a traceback, an allocation of hundreds of GiB, or a silently wrong
result: oversized counts (``--episodes``, ``n_envs``, ``--validate``, ``@DIMS``), names too
long for the file system, a SIGTERM during ``train``, coerced or unchecked fields
(``net_arch``, ``policy_kwargs``, ``abstraction``, ``render_mode``, ``--epsilon``), a sweep
whose verification settings were only read after training, ``reproduce`` with another
experiment's file, a PRISM reward file blamed on the wrong file, ``verify --policy`` naming a
policy the environment has not, and ``optimal`` on a model with an impossible move.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import yaml

from helpers.cli import set_args
from ltlsafe.cli import main
from ltlsafe.errors import ConfigError
from ltlsafe.experiments.grid import expand
from ltlsafe.limits import MAX_COPIES, MAX_ROLLOUT, check_recorded_episodes

ROOT = Path(__file__).resolve().parents[1]
FROZEN_LAKE = {
    "env": "gym:FrozenLake-v1",
    "labelling": "ltlsafe.envs.examples.toy_text:frozen_lake",
    "spec": "G !hole",
    "policy": "MlpPolicy",
    "total_timesteps": 64,
    "n_envs": 2,
    "n_steps": 32,
    "batch_size": 32,
    "n_epochs": 1,
    "progress_bar": False,
    "tensorboard": False,
}


def _one_line(capsys: Any, command: str) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"ltlsafe {command}: error: "), err
    return lines[0]


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny trained FrozenLake run (about 5 s)."""
    out = tmp_path_factory.mktemp("fl") / "run"
    assert main(["train", "--out", str(out), *set_args(FROZEN_LAKE)]) == 0
    return out


# --------------------------------------------------------------------------- sizes


def test_an_evaluation_that_cannot_fit_in_memory_is_refused(run: Path, capsys: Any) -> None:
    assert main(["evaluate", str(run), "--episodes", "10000000000"]) == 2
    line = _one_line(capsys, "evaluate")
    assert "episodes: 10,000,000,000 episodes of up to 100 steps" in line
    assert "more than this machine's memory" in line and "use at most" in line
    assert not (run / "eval").exists()


def test_a_validation_that_cannot_fit_in_memory_is_refused(run: Path, capsys: Any) -> None:
    assert main(["verify", str(run), "--validate", "1000000000000"]) == 2
    assert "--validate: 1,000,000,000,000 episodes" in _one_line(capsys, "verify")


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        (
            {"n_envs": 100_000_000},
            f"n_envs: 100,000,000 environment copies is more than the {MAX_COPIES:,}",
        ),
        ({"n_envs": 100_000, "n_steps": 1000}, f"more than the {MAX_ROLLOUT:,} allowed"),
        ({"net_arch": [1.7, 2.2]}, "net_arch: expected list[int] (whole numbers), got [1.7, 2.2]"),
    ],
)
def test_config_values_refused_before_anything_is_built(
    tmp_path: Path, capsys: Any, changes: dict[str, Any], message: str
) -> None:
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), *set_args({**FROZEN_LAKE, **changes})]) == 2
    assert message in _one_line(capsys, "train")
    assert not out.exists()


def test_the_memory_estimate_is_episodes_times_steps_times_columns() -> None:
    check_recorded_episodes("--episodes", 1000, 100, 20)  # 16 MB: fine anywhere
    with pytest.raises(ConfigError, match=r"--episodes: .* would need up to 1\.4 PiB"):
        check_recorded_episodes("--episodes", 10**9, 10_000, 20)


def test_integral_floats_still_give_a_net_arch() -> None:
    from ltlsafe.config import TrainConfig

    assert TrainConfig.from_dict({**FROZEN_LAKE, "net_arch": [64.0, "32"]}).net_arch == [64, 32]


# --------------------------------------------------------------------------- fields checked before training


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        (
            {"policy_kwargs": {"bogus": 1}},
            "policy_kwargs: the policy MlpPolicy refused {'bogus': 1}",
        ),
        ({"abstraction": "grid:1@"}, "abstraction 'grid:1@': '@' needs the observation dimensions"),
        (
            {"abstraction": "no_such_module:keys"},
            "abstraction: cannot import module 'no_such_module'",
        ),
        (
            {"env_kwargs": {"render_mode": "human"}},
            "env_kwargs: render_mode 'human' draws every step",
        ),
    ],
)
def test_fields_read_later_are_checked_before_training(
    tmp_path: Path, capsys: Any, changes: dict[str, Any], message: str
) -> None:
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), *set_args({**FROZEN_LAKE, **changes})]) == 2
    assert message in _one_line(capsys, "train")
    assert not (out / "model.zip").exists() and not (out / "config.json").exists()


@pytest.mark.parametrize(
    ("verify", "message"),
    [
        ({"backends": ["stormy"]}, "cell 'none_s0': verify: backend 'stormy' is unknown"),
        ({"abstraction": "grid:x"}, "cell 'none_s0': verify: abstraction 'grid:x': grid:CELL"),
        ({"validate": -3}, "verify: validate: must be a number of episodes >= 0, got -3"),
    ],
)
def test_a_sweep_checks_what_its_cells_verify_before_training(
    tmp_path: Path, capsys: Any, verify: dict[str, Any], message: str
) -> None:
    sweep = {
        "experiment": "fl",
        "base": FROZEN_LAKE,
        "evaluate": {"episodes": 3},
        "verify": {"backends": ["builtin"], **verify},
        "grid": [{"product": {"mode": ["none"]}}],
    }
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(sweep))
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--no-display"]) == 2
    assert message in _one_line(capsys, "sweep")
    assert not (out / "runs").exists()


def test_smc_options_without_smc_are_refused(run: Path, capsys: Any) -> None:
    for option in ("--epsilon", "--delta", "--indifference"):
        assert main(["verify", str(run), option, "-5"]) == 2
        assert f"{option} needs --smc" in _one_line(capsys, "verify")


def test_reproduce_refuses_another_experiments_file(tmp_path: Path, capsys: Any) -> None:
    config = str(ROOT / "configs" / "nuclear.yaml")
    assert main(["reproduce", "serving", "--config", config, "--out", str(tmp_path / "o")]) == 2
    assert "trains env 'nuclear'" in _one_line(capsys, "reproduce")
    assert not (tmp_path / "o").exists()


def test_values_that_print_alike_name_the_values() -> None:
    grid = {"grid": [{"product": {"learning_rate": [0.0001, 0.00010000001]}}]}
    with pytest.raises(ConfigError) as info:
        expand(grid)
    message = str(info.value)
    assert "appears twice in block 'block0': learning_rate: 0.0001 and 0.00010000001" in message
    assert "'block0' and 'block0'" not in message


def test_verify_names_the_policies_an_environment_has(tmp_path: Path, capsys: Any) -> None:
    out = tmp_path / "nuclear"
    config = str(ROOT / "configs" / "nuclear_single.yaml")
    argv = ["evaluate", str(out), "--policy", "random", "--config", config, "--episodes", "2"]
    assert main([*argv, "--set", "env_options.max_steps=10"]) == 0
    capsys.readouterr()
    assert main(["verify", str(out), "--policy", "heuristic"]) == 2
    line = _one_line(capsys, "verify")
    assert "environment 'nuclear' has no policy 'heuristic'" in line
    assert "ltlsafe evaluate" not in line  # no hint to run what cannot run


# --------------------------------------------------------------------------- files and paths


def test_a_name_too_long_is_an_output_error_naming_the_path(
    run: Path, tmp_path: Path, capsys: Any
) -> None:
    long = tmp_path / ("x" * 300)
    assert main(["train", "--out", str(long), *set_args(FROZEN_LAKE)]) == 2
    line = _one_line(capsys, "train")
    assert str(long) in line and "has 300 bytes, more than the 255" in line
    for argv in (["evaluate", str(long)], ["report", str(long)], ["verify", str(long)]):
        assert main(argv) == 2
        assert "has 300 bytes" in _one_line(capsys, argv[0])


def test_a_negative_reward_is_blamed_on_the_srew_file(tmp_path: Path, capsys: Any) -> None:
    (tmp_path / "m.tra").write_text("2 2\n0 1 1\n1 1 1\n")
    (tmp_path / "m.lab").write_text('0="init" 1="done"\n0: 0\n1: 1\n')
    (tmp_path / "m.steps.srew").write_text("2 1\n0 -1.5\n")
    argv = ["mc", "--tra", str(tmp_path / "m.tra"), "--lab", str(tmp_path / "m.lab")]
    argv += ["--srew", str(tmp_path / "m.steps.srew"), "--prop", 'R{"steps"}=? [F "done"]']
    assert main(argv) == 2
    line = _one_line(capsys, "mc")
    assert "m.steps.srew: state 0 has reward -1.5" in line and "m.tra" not in line


# --------------------------------------------------------------------------- models


def test_optimal_on_a_move_that_always_fails(capsys: Any) -> None:
    config = str(ROOT / "configs" / "nuclear_single.yaml")
    argv = ["optimal", "--config", config, "--set", "env_options.move_failure_prob=1.0"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "model states 1, product states 2" in out  # the robot never leaves its start


# --------------------------------------------------------------------------- signals


def test_sigterm_during_train_leaves_no_half_run(tmp_path: Path) -> None:
    out = tmp_path / "run"
    config = {**FROZEN_LAKE, "total_timesteps": 10_000_000}
    argv = [sys.executable, "-m", "ltlsafe.cli", "train", "--out", str(out), *set_args(config)]
    proc = subprocess.Popen(
        argv,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    try:
        deadline = time.monotonic() + 120
        while not (out / "progress.csv").exists() and time.monotonic() < deadline:
            assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
            time.sleep(0.2)
        assert (out / "progress.csv").exists()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert b"interrupted" in err
    assert not out.exists()  # nothing a later train into the folder would refuse
    assert main(["train", "--out", str(out), *set_args(FROZEN_LAKE)]) == 0
