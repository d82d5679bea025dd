"""Run folders that cannot be clobbered: locks that follow no link and name their holder,
linked folders inside a run refused before any write, one writer per run folder, and
``evaluate --config`` that leaves a trained run's config alone."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from ltlsafe import atomic
from ltlsafe.cli import main
from ltlsafe.errors import ConfigError, OutputError
from ltlsafe.rundir import RUN_LOCK, RunDir
from ltlsafe.rundir.lock import FolderLock, check_real_tree, run_lock, sweep_lock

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

# A process that holds a folder's lock until its stdin closes (a second writer, elsewhere).
HOLDER = """
import sys
from ltlsafe.rundir.lock import run_lock, sweep_lock
take = run_lock if sys.argv[1] == "run" else sweep_lock
with take(sys.argv[2], role=sys.argv[3]):
    print("held", flush=True)
    sys.stdin.read()
"""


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


@contextmanager
def _held(folder: Path, role: str, kind: str = "run") -> Iterator[subprocess.Popen[str]]:
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLDER, kind, str(folder), role],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "held"
        yield proc
    finally:
        if proc.stdin is not None:
            proc.stdin.close()
        proc.wait(timeout=30)


def _take(lock: FolderLock) -> None:
    with lock:
        pass


def _snapshot(folder: Path) -> dict[str, int]:
    return {
        str(p.relative_to(folder)): p.stat().st_mtime_ns for p in folder.rglob("*") if p.is_file()
    }


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One tiny trained and evaluated run (tests that change it work on a copy)."""
    run = tmp_path_factory.mktemp("trained") / "run"
    assert main(_train_args(run)) == 0
    assert main(["evaluate", str(run), "--episodes", "2"]) == 0
    return run


def _copy(run: Path, tmp_path: Path) -> Path:
    import shutil

    target = tmp_path / "run"
    shutil.copytree(run, target)
    return target


# ------------------------------------------------------------ 1: the lock file itself
def test_a_linked_sweep_lock_is_refused_and_its_target_kept(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    victim = tmp_path / "precious.txt"
    victim.write_text("keep me\n")
    out = tmp_path / "out"
    out.mkdir()
    (out / "sweep.lock").symlink_to(victim)
    config = tmp_path / "grid.yaml"
    config.write_text("experiment: serving\nseeds: [0]\ngrid: [{product: {mode: [none]}}]\n")
    fake = "ltlsafe.experiments.fake:fake_cell"
    assert main(["sweep", str(config), "--out", str(out), "--cell", fake, "--no-display"]) == 2
    line = _one_line_error(capsys, "sweep")
    assert "sweep.lock" in line and "symbolic link" in line
    assert victim.read_text() == "keep me\n"
    assert not (out / "runs").exists() or not any((out / "runs").iterdir())


def test_a_linked_run_lock_is_refused_by_train(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    victim = tmp_path / "precious.txt"
    victim.write_text("keep me\n")
    run = tmp_path / "run"
    run.mkdir()
    (run / RUN_LOCK).symlink_to(victim)
    assert main(_train_args(run)) == 2
    assert "run.lock" in _one_line_error(capsys, "train")
    assert victim.read_text() == "keep me\n"
    assert sorted(p.name for p in run.iterdir()) == [RUN_LOCK]


@pytest.mark.parametrize("kind", ["hardlink", "fifo", "folder"])
def test_a_lock_that_is_not_a_plain_file_of_its_own_is_refused(tmp_path: Path, kind: str) -> None:
    victim = tmp_path / "precious.txt"
    victim.write_text("keep me\n")
    run = tmp_path / "run"
    run.mkdir()
    lock = run / RUN_LOCK
    if kind == "hardlink":
        os.link(victim, lock)
    elif kind == "fifo":
        os.mkfifo(lock)
    else:
        lock.mkdir()
    with pytest.raises(OutputError, match="run.lock"):
        _take(run_lock(run, role="test"))
    assert victim.read_text() == "keep me\n"


def test_the_holder_is_named_and_a_dead_holders_lock_is_taken_over(tmp_path: Path) -> None:
    run = tmp_path / "run"
    with _held(run, "train") as proc:
        with pytest.raises(ConfigError, match=rf"in use by another train \(pid {proc.pid}, "):
            _take(run_lock(run, role="evaluate"))
        proc.send_signal(signal.SIGKILL)  # dies holding it: the kernel drops the flock
        proc.wait(timeout=30)
        with run_lock(run, role="evaluate"):  # the stale lock is taken over
            assert (run / RUN_LOCK).read_text() == f"{os.getpid()} evaluate\n"
    # A file naming a pid that holds nothing (a crashed holder's leftovers) is no lock.
    (run / RUN_LOCK).write_text("999999999 train\n")
    with run_lock(run, role="verify"):
        assert (run / RUN_LOCK).read_text() == f"{os.getpid()} verify\n"


def test_a_run_lock_is_reentrant_in_one_process_a_sweep_lock_is_not(tmp_path: Path) -> None:
    with run_lock(tmp_path / "run", role="sweep cell"):
        with run_lock(tmp_path / "run", role="train"):  # the cell's own train()
            pass
        assert (tmp_path / "run" / RUN_LOCK).read_text().endswith(" sweep cell\n")
    with sweep_lock(tmp_path, role="sweep"), pytest.raises(ConfigError, match="another sweep"):
        _take(sweep_lock(tmp_path, role="report"))


# ------------------------------------------------------------ 2: linked folders in a run
@pytest.mark.parametrize("name", ["eval", "dtmc", "tb", "eval/random"])
def test_a_linked_folder_inside_a_run_is_refused_before_any_write(
    tmp_path: Path, name: str
) -> None:
    run = tmp_path / "run"
    (run / name).parent.mkdir(parents=True, exist_ok=True)
    (run / "config.json").write_text("{}")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (run / name).symlink_to(elsewhere, target_is_directory=True)
    with pytest.raises(OutputError, match=rf"{name}'.*symbolic link"):
        _take(run_lock(run, role="evaluate"))
    assert list(elsewhere.iterdir()) == []


def test_a_dangling_link_inside_a_run_is_refused(tmp_path: Path) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "dtmc").symlink_to(tmp_path / "nowhere")
    with pytest.raises(OutputError, match="dtmc"):
        check_real_tree(run)


def test_every_atomic_write_inside_a_held_run_refuses_links(tmp_path: Path) -> None:
    run = tmp_path / "run"
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    victim = elsewhere / "summary.json"
    victim.write_text("mine")
    with run_lock(run, role="evaluate"):
        # Links made after the lock was granted: the writes themselves refuse them.
        (run / "eval").symlink_to(elsewhere, target_is_directory=True)
        with pytest.raises(OutputError, match="eval'.*symbolic link"):
            atomic.write_json(run / "eval" / "summary.json", {})
        (run / "eval").unlink()
        (run / "eval").mkdir()
        (run / "eval" / "summary.json").symlink_to(victim)
        with pytest.raises(OutputError, match="summary.json'.*symbolic link"):
            atomic.write_json(run / "eval" / "summary.json", {})
    assert victim.read_text() == "mine"
    # Outside any held folder a write is unchanged (it replaces the link, never its target).
    atomic.write_text(run / "eval" / "summary.json", "{}")
    assert victim.read_text() == "mine"


def test_a_held_folder_deleted_under_its_holder_is_not_made_again(tmp_path: Path) -> None:
    import shutil

    run = tmp_path / "runs" / "cell"
    with run_lock(run, role="sweep cell"):
        shutil.rmtree(tmp_path / "runs")
        with pytest.raises(OutputError, match="was removed while ltlsafe was writing it"):
            atomic.write_text(run / "eval" / "summary.json", "{}")
    assert not (tmp_path / "runs").exists()


def test_the_named_run_folder_itself_may_be_a_link(tmp_path: Path) -> None:
    real = tmp_path / "big-disk" / "run"
    real.mkdir(parents=True)
    (tmp_path / "run").symlink_to(real, target_is_directory=True)
    with run_lock(tmp_path / "run", role="train"):
        atomic.write_text(tmp_path / "run" / "config.json", "{}")
    assert (real / "config.json").read_text() == "{}"
    with pytest.raises(OutputError, match="symbolic link"):  # not so a sweep's runs/<id>
        _take(FolderLock(tmp_path / "run", allow_link=False))


def test_evaluate_and_verify_refuse_a_linked_folder_in_one_line(
    trained: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = _copy(trained, tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (run / "dtmc").symlink_to(elsewhere, target_is_directory=True)
    before = _snapshot(run)
    assert main(["verify", str(run), "--backend", "builtin"]) == 2
    assert "dtmc" in _one_line_error(capsys, "verify")
    assert main(["evaluate", str(run), "--episodes", "2"]) == 2
    assert "symbolic link" in _one_line_error(capsys, "evaluate")
    assert list(elsewhere.iterdir()) == []
    assert _snapshot(run) == before


# ------------------------------------------------------------ 3: one writer per run folder
@pytest.mark.parametrize("holder", ["train", "evaluate"])
def test_a_second_writer_is_refused_naming_the_holder(
    trained: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], holder: str
) -> None:
    run = _copy(trained, tmp_path)
    with _held(run, holder) as proc:
        before = _snapshot(run)
        assert main([*_train_args(run, "seed=5"), "--force"]) == 2
        line = _one_line_error(capsys, "train")
        assert f"in use by another {holder} (pid {proc.pid}, lock run.lock)" in line
        assert main(["evaluate", str(run), "--episodes", "2"]) == 2
        assert f"pid {proc.pid}" in _one_line_error(capsys, "evaluate")
        assert main(["verify", str(run), "--backend", "builtin"]) == 2
        assert f"pid {proc.pid}" in _one_line_error(capsys, "verify")
        assert _snapshot(run) == before
    assert main(["evaluate", str(run), "--episodes", "2"]) == 0  # released
    capsys.readouterr()


def test_a_refused_train_makes_no_lock_file(
    trained: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = _copy(trained, tmp_path)
    (run / RUN_LOCK).unlink(missing_ok=True)
    assert main(_train_args(run)) == 2  # holds a run, no --force
    assert "--force" in _one_line_error(capsys, "train")
    assert not (run / RUN_LOCK).exists()


def test_a_cell_whose_folder_another_process_holds_fails_untouched(tmp_path: Path) -> None:
    from ltlsafe.experiments.grid import expand
    from ltlsafe.experiments.protocol import execute_cell

    cell = expand({"experiment": "serving", "seeds": [0]}).cells[0]
    folder = tmp_path / "runs" / cell.run_id
    folder.mkdir(parents=True)
    (folder / "notes.txt").write_text("theirs")
    with _held(folder, "evaluate") as proc:
        outcome = execute_cell("ltlsafe.experiments.fake:fake_cell", cell.to_dict(), str(folder))
    assert outcome.status == "failed" and f"pid {proc.pid}" in outcome.error
    assert sorted(p.name for p in folder.iterdir()) == ["notes.txt", RUN_LOCK]


# ------------------------------------------------------------ 4: evaluate --config
def test_evaluate_config_keeps_a_trained_runs_config(
    trained: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = _copy(trained, tmp_path)
    config = (run / "config.json").read_text()
    other = tmp_path / "other.yaml"
    other.write_text("env: serving\nmode: penalty\nseed: 7\n")
    args = ["evaluate", str(run), "--policy", "random", "--episodes", "2"]
    assert main([*args, "--config", str(other)]) == 2
    line = _one_line_error(capsys, "evaluate")
    assert "model.zip" in line and "without --config" in line
    assert (run / "config.json").read_text() == config
    assert not (run / "eval" / "random").exists()
    assert main(["evaluate", str(run), "--episodes", "2"]) == 0  # the model still loads
    capsys.readouterr()


def test_a_baseline_folder_keeps_its_config(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = tmp_path / "baseline"
    first = tmp_path / "a.yaml"
    first.write_text("env: serving\nenv_options: {max_steps: 20}\n")
    second = tmp_path / "b.yaml"
    second.write_text("env: serving\nenv_options: {max_steps: 30}\n")
    args = ["evaluate", str(base), "--policy", "random", "--episodes", "2", "--config"]
    assert main([*args, str(first)]) == 0
    assert main([*args, str(first)]) == 0  # the same config: evaluated again
    capsys.readouterr()
    saved = (base / "config.json").read_text()
    assert main([*args, str(second)]) == 2
    assert "another config.json" in _one_line_error(capsys, "evaluate")
    assert (base / "config.json").read_text() == saved
    assert json.loads(saved)["env_options"]["max_steps"] == 20


def test_run_dir_lock_names_its_folder(tmp_path: Path) -> None:
    run = RunDir(tmp_path / "run")
    with run.lock("train") as held:
        assert held.intact()
        assert (run.root / RUN_LOCK).read_text() == f"{os.getpid()} train\n"
    (tmp_path / "afile").write_text("x")
    with pytest.raises(ConfigError, match="is a file, not a run folder"):
        _take(RunDir(tmp_path / "afile").lock("train"))
