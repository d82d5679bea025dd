"""Sweep folders that stay one sweep's: a folder deleted mid-run stops the sweep, a linked
``runs/<id>`` or ``figures/`` is refused, and a report does not silently merge the runs of
different sweep files."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from ltlsafe.cli import main
from ltlsafe.errors import ConfigError
from ltlsafe.experiments.grid import expand
from ltlsafe.experiments.lock import SweepLock
from ltlsafe.experiments.sweep import check_intact, run_sweep
from ltlsafe.report.results import mixed_sweeps
from ltlsafe.rundir.lock import FolderGone

FAKE = "ltlsafe.experiments.fake:fake_cell"
GRID = {
    "experiment": "serving",
    "seeds": [0, 1],
    "evaluate": {"episodes": 8},
    "grid": [{"product": {"mode": ["none", "penalty"], "total_timesteps": [40000]}}],
}


def _config(tmp_path: Path, grid: dict | None = None, name: str = "grid.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(grid or GRID))
    return path


def _sweep_args(config: Path, out: Path, *extra: str) -> list[str]:
    return ["sweep", str(config), "--out", str(out), "--cell", FAKE, "--no-display", *extra]


def _one_line_error(capsys: pytest.CaptureFixture[str], command: str) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.strip().splitlines() if line.startswith("ltlsafe ")]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"ltlsafe {command}: error: ")
    return lines[0]


def _wait_for(predicate, proc: subprocess.Popen[str], what: str, limit: float = 90) -> None:
    deadline = time.monotonic() + limit
    while not predicate():
        assert proc.poll() is None, f"the sweep ended before {what}"
        assert time.monotonic() < deadline, f"gave up waiting for {what}"
        time.sleep(0.1)


def _tree(folder: Path) -> dict[str, int]:
    return {str(p.relative_to(folder)): p.stat().st_mtime_ns for p in folder.rglob("*")}


# ------------------------------------------------------------ 7: the folder deleted mid-run
def test_a_sweep_whose_folder_is_deleted_stops_with_an_error(tmp_path: Path) -> None:
    config, out = _config(tmp_path), tmp_path / "sweep"
    cells = [c.run_id for c in expand(GRID).cells]
    out.mkdir()
    (out / "fake_control.json").write_text(json.dumps({"hang": [cells[1]]}))
    proc = subprocess.Popen(
        [sys.executable, "-m", "ltlsafe.cli", *_sweep_args(config, out, "--workers", "1")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
        start_new_session=True,
    )
    try:
        _wait_for(lambda: (out / "runs" / cells[0] / "DONE").exists(), proc, "the first cell")
        _wait_for(lambda: (out / "runs" / cells[1] / "worker.pid").exists(), proc, "the second")
        shutil.rmtree(out)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, 9)
            proc.wait(timeout=30)
    assert proc.returncode == 2, stderr
    assert "Traceback" not in stderr
    assert "was removed or replaced while the sweep ran (sweep.lock is gone)" in stderr
    assert " ok," not in stdout  # no success reported
    assert not out.exists()  # and nothing made it again


def test_check_intact_notices_a_missing_sweep_json_or_a_replaced_folder(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    out.mkdir()
    (out / "sweep.json").write_text("{}")
    with SweepLock(out) as lock:
        check_intact(lock, out)  # all there
        (out / "sweep.json").unlink()
        with pytest.raises(FolderGone, match=r"sweep.json is gone"):
            check_intact(lock, out)
        shutil.rmtree(out)
        out.mkdir()  # a new folder by the same name: the lock file is not ours
        (out / "sweep.json").write_text("{}")
        (out / "sweep.lock").write_text("")
        with pytest.raises(FolderGone, match=r"sweep.lock is gone"):
            check_intact(lock, out)


# ------------------------------------------------------------ 8: a linked runs/<id>
def test_resume_over_a_linked_run_folder_is_refused_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config, out = _config(tmp_path), tmp_path / "sweep"
    assert main(_sweep_args(config, out)) == 0
    first = expand(GRID).cells[0].run_id
    elsewhere = tmp_path / "elsewhere"
    shutil.move(out / "runs" / first, elsewhere)
    (elsewhere / "DONE").unlink()  # an incomplete cell: a resume would redo it
    (out / "runs" / first).symlink_to(elsewhere, target_is_directory=True)
    before = _tree(elsewhere)
    capsys.readouterr()
    assert main(_sweep_args(config, out, "--resume")) == 2
    line = _one_line_error(capsys, "sweep")
    assert f"runs/{first}'" in line and "symbolic link" in line
    assert _tree(elsewhere) == before


def test_a_linked_runs_folder_is_refused(tmp_path: Path) -> None:
    out, elsewhere = tmp_path / "sweep", tmp_path / "elsewhere"
    out.mkdir()
    elsewhere.mkdir()
    (out / "runs").symlink_to(elsewhere, target_is_directory=True)
    with pytest.raises(OSError, match="runs'.*symbolic link"):
        run_sweep(expand(GRID), out, cell_fn=FAKE, workers=1, display=False)
    assert list(elsewhere.iterdir()) == []


# ------------------------------------------------------------ 2: figures/ and the report
def test_report_refuses_a_linked_figures_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config, out = _config(tmp_path), tmp_path / "sweep"
    assert main(_sweep_args(config, out)) == 0
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (out / "figures").symlink_to(elsewhere, target_is_directory=True)
    capsys.readouterr()
    assert main(["report", str(out), "--no-media"]) == 2
    assert "figures'" in _one_line_error(capsys, "report")
    assert list(elsewhere.iterdir()) == []
    assert not (out / "report.html").exists()


def test_report_is_refused_while_a_sweep_holds_the_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config, out = _config(tmp_path), tmp_path / "sweep"
    assert main(_sweep_args(config, out)) == 0
    capsys.readouterr()
    with SweepLock(out):  # as a running sweep holds it
        assert main(["report", str(out), "--no-media"]) == 2
        line = _one_line_error(capsys, "report")
        assert f"in use by another sweep (pid {os.getpid()}, lock sweep.lock)" in line


# ------------------------------------------------------------ 9: runs of two sweep files
def test_report_refuses_runs_of_two_sweep_files_unless_allowed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sweep"
    first = {**GRID, "grid": [{"product": {"mode": ["none"], "total_timesteps": [40000]}}]}
    second = {**GRID, "grid": [{"product": {"mode": ["penalty"], "total_timesteps": [20000]}}]}
    assert main(_sweep_args(_config(tmp_path, first, "a.yaml"), out)) == 0
    assert mixed_sweeps(out) is None
    assert main(_sweep_args(_config(tmp_path, second, "b.yaml"), out)) == 0
    capsys.readouterr()
    assert main(["report", str(out), "--no-media"]) == 2
    line = _one_line_error(capsys, "report")
    assert "mixes the runs of different sweep files" in line and "--allow-mixed" in line
    assert "2 of its 4 runs (none_ts40000_s0, none_ts40000_s1)" in line
    assert not (out / "report.html").exists()
    assert main(["report", str(out), "--no-media", "--allow-mixed"]) == 0
    assert (out / "report.html").exists()


def test_runs_with_different_shared_settings_are_mixed(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    run_sweep(expand(GRID), out, cell_fn=FAKE, workers=1, display=False)
    cell_path = out / "runs" / expand(GRID).cells[0].run_id / "cell.json"
    cell = json.loads(cell_path.read_text())
    cell["evaluate"]["episodes"] = 100  # as a sweep file with another evaluation would write
    cell_path.write_text(json.dumps(cell))
    why = mixed_sweeps(out)
    assert why is not None and "2 different sweep settings" in why
    with pytest.raises(ConfigError, match="mixes the runs of different sweep files"):
        from ltlsafe.report.html import build_report

        build_report(out, media=False)
