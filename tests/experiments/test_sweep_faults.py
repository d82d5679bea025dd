"""Sweeps under damage and abuse: unreadable run files, a second sweep, a killed driver,
cells that run too long, a full disk, a bad Ray address. Exit status 2, one line, and a
resume that loses nothing."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import types
from pathlib import Path

import pandas as pd
import pytest
import yaml

from ltlsafe.cli import main
from ltlsafe.errors import ConfigError
from ltlsafe.experiments import ray_engine
from ltlsafe.experiments.chain import Task
from ltlsafe.experiments.grid import expand, load_sweep
from ltlsafe.experiments.lock import SweepLock
from ltlsafe.experiments.progress import SweepProgress
from ltlsafe.experiments.protocol import CellOutcome
from ltlsafe.experiments.sweep import run_sweep

FAKE = "ltlsafe.experiments.fake:fake_cell"
GRID = {
    "experiment": "serving",
    "seeds": [0, 1],
    "evaluate": {"episodes": 8},
    "grid": [{"product": {"mode": ["none", "penalty"], "total_timesteps": [40000]}}],
}


def _spec():
    return expand(GRID)


def _config(tmp_path: Path, grid: dict | None = None) -> Path:
    path = tmp_path / "grid.yaml"
    path.write_text(yaml.safe_dump(grid or GRID))
    return path


def _calls(out: Path) -> list[str]:
    path = out / "fake_calls.log"
    return path.read_text().split() if path.exists() else []


def _control(out: Path, **lists: list[str]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "fake_control.json").write_text(json.dumps(lists))


def _values(out: Path) -> pd.DataFrame:
    df = pd.read_csv(out / "results.csv")
    drop = [c for c in df.columns if c == "elapsed_s" or c.startswith("time_")]
    return df.drop(columns=drop).sort_values("run_id").reset_index(drop=True)


def _one_line_error(capsys: pytest.CaptureFixture[str], command: str) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.strip().splitlines() if line.startswith("ltlsafe ")]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"ltlsafe {command}: error: ")
    return lines[0]


def _sweep_args(config: Path, out: Path, *extra: str) -> list[str]:
    return ["sweep", str(config), "--out", str(out), "--cell", FAKE, "--no-display", *extra]


# ---------------------------------------------------------------- item 6: damaged run files
@pytest.mark.parametrize(
    ("name", "content"),
    [
        ("cell.json", "{broken"),
        ("cell.json", b"\xff\xfe binary"),
        ("result.json", "{broken"),
        ("result.json", "[1, 2, 3]"),
        ("result.json", '{"status": "failed"}'),  # DONE beside a failed result
    ],
)
def test_resume_redoes_a_cell_with_an_unreadable_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, content: str | bytes
) -> None:
    out = tmp_path / "sweep"
    config = _config(tmp_path)
    assert main(_sweep_args(config, out, "--workers", "1")) == 0
    victim = _spec().cells[1].run_id
    path = out / "runs" / victim / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    assert (out / "runs" / victim / "DONE").exists()

    # Until it is redone the run stays in results.csv, not as a finished run.
    from ltlsafe.report.results import write_results_csv

    table = pd.read_csv(write_results_csv(out)).set_index("run_id")
    assert table.loc[victim, "status"] in ("incomplete", "failed")
    capsys.readouterr()

    before = len(_calls(out))
    assert main(_sweep_args(config, out, "--workers", "1", "--resume")) == 0
    assert _calls(out)[before:] == [victim]
    assert "3 of 4 cells already complete" in capsys.readouterr().out
    reference = tmp_path / "reference"
    run_sweep(_spec(), reference, cell_fn=FAKE, workers=1, display=False)
    pd.testing.assert_frame_equal(_values(out), _values(reference))


# ---------------------------------------------------------------- item 7 and 9: report
def test_report_refuses_damaged_run_files_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run_sweep(_spec(), tmp_path, cell_fn=FAKE, workers=1, display=False)
    victim = tmp_path / "runs" / _spec().cells[0].run_id
    (victim / "result.json").write_text("[1, 2]")
    assert main(["report", str(tmp_path), "--no-media"]) == 2
    line = _one_line_error(capsys, "report")
    assert f"{str(victim / 'result.json')!r} cannot be read" in line and "--resume" in line
    assert not (tmp_path / "report.html").exists()


def test_a_run_id_that_leaves_the_sweep_is_never_followed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sweep = tmp_path / "sweep"
    run_sweep(_spec(), sweep, cell_fn=FAKE, workers=1, display=False)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "model.zip").write_bytes(b"would be unpickled")
    victim = sweep / "runs" / _spec().cells[0].run_id
    cell = json.loads((victim / "cell.json").read_text())
    cell["run_id"] = "../../elsewhere"
    (victim / "cell.json").write_text(json.dumps(cell))

    from ltlsafe.report.results import collect

    table = collect(sweep).set_index("run_id")
    assert "../../elsewhere" not in table.index
    assert table.loc[victim.name, "status"] == "incomplete"
    assert "names run '../../elsewhere'" in table.loc[victim.name, "error"]
    assert main(["report", str(sweep), "--no-media"]) == 2
    assert "names run '../../elsewhere', not its folder" in _one_line_error(capsys, "report")


def test_best_json_names_only_models_inside_the_sweep(tmp_path: Path) -> None:
    from ltlsafe.report.select import SelectionRule, select_best

    sweep = tmp_path / "sweep"
    (sweep / "runs").mkdir(parents=True)
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "model.zip").write_bytes(b"x")
    (sweep / "runs" / "linked").symlink_to(outside)  # a folder that leads out of the sweep
    (sweep / "runs" / "inside").mkdir()
    (sweep / "runs" / "inside" / "model.zip").write_bytes(b"x")
    rows = pd.DataFrame(
        [
            {"run_id": "linked", "status": "ok", "reward_mean": 2.0, "collisions_mean": 0.0},
            {"run_id": "inside", "status": "ok", "reward_mean": 1.0, "collisions_mean": 0.0},
        ]
    )
    best = select_best(rows, SelectionRule(), sweep_dir=sweep)
    assert best["best"]["run_id"] == "linked" and best["best"]["model"] is None
    assert best["pareto_front"][0]["model"] is None or best["pareto_front"][0]["run_id"] != "linked"
    bad = rows.assign(run_id=["../../elsewhere", "inside"])
    with pytest.raises(ConfigError, match="is not a run folder name"):
        select_best(bad, SelectionRule(), sweep_dir=sweep)


# ---------------------------------------------------------------- item 11: one sweep a folder
def test_a_second_sweep_in_the_same_folder_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sweep"
    out.mkdir()
    with SweepLock(out):  # as another running sweep would hold it
        with pytest.raises(ConfigError, match=rf"in use by another sweep \(pid {os.getpid()}"):
            run_sweep(_spec(), out, cell_fn=FAKE, workers=1, display=False)
        assert main(_sweep_args(_config(tmp_path), out)) == 2
        assert f"(pid {os.getpid()}, lock sweep.lock)" in _one_line_error(capsys, "sweep")
    assert not (out / "runs").exists() or not any((out / "runs").iterdir())
    summary = run_sweep(_spec(), out, cell_fn=FAKE, workers=1, display=False)  # lock released
    assert summary.count("ok") == 4


def _start_sweep(config: Path, out: Path, *extra: str) -> subprocess.Popen[bytes]:
    args = [sys.executable, "-m", "ltlsafe.cli", *_sweep_args(config, out, *extra)]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.Popen(
        args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, start_new_session=True
    )


def _wait_for(predicate, proc: subprocess.Popen[bytes] | None, what: str, limit: float = 90):
    deadline = time.monotonic() + limit
    while not predicate():
        assert proc is None or proc.poll() is None, f"the sweep ended before {what}"
        assert time.monotonic() < deadline, f"gave up waiting for {what}"
        time.sleep(0.1)


def test_a_second_sweep_process_is_refused_with_the_holders_pid(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config, out = _config(tmp_path), tmp_path / "sweep"
    first = _spec().cells[0].run_id
    _control(out, hang=[first])
    proc = _start_sweep(config, out, "--workers", "1")
    try:
        _wait_for(lambda: (out / "runs" / first / "cell.json").exists(), proc, "the first cell")
        assert main(_sweep_args(config, out, "--resume")) == 2
        line = _one_line_error(capsys, "sweep")
        assert f"in use by another sweep (pid {proc.pid}" in line
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)


# ---------------------------------------------------------------- item 10: orphans
def _running(pid: int) -> bool:
    """Alive and not a zombie (a dead child of a non-reaping init stays a zombie)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")


def _children(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except (OSError, IndexError):
                continue
            if int(fields[1]) == pid:
                found.append(int(entry.name))
    return found


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
def test_killing_only_the_driver_leaves_no_process_behind(tmp_path: Path) -> None:
    config, out = _config(tmp_path), tmp_path / "sweep"
    cells = [c.run_id for c in _spec().cells[:2]]
    _control(out, hang=cells)
    proc = _start_sweep(config, out, "--workers", "2")
    pids: list[int] = []
    try:
        started = [out / "runs" / c / "worker.pid" for c in cells]
        _wait_for(lambda: all(p.exists() for p in started), proc, "both cells")
        workers = [int(p.read_text()) for p in started]
        helpers = _children(proc.pid)  # the forkserver and the resource tracker
        pids = workers + helpers
        assert len(helpers) >= 1 and all(_running(p) for p in pids)
        os.kill(proc.pid, signal.SIGKILL)  # the driver alone, not its process group
        proc.wait(timeout=30)
        _wait_for(lambda: not any(_running(p) for p in pids), None, "the orphans to exit", 60)
    finally:
        for pid in [proc.pid, *pids]:
            if _running(pid):
                os.kill(pid, signal.SIGKILL)
    assert all(not (out / "runs" / c / "DONE").exists() for c in cells)


# ---------------------------------------------------------------- item 12: --cell-timeout
def test_a_cell_that_runs_too_long_is_stopped_and_recorded(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config, out = _config(tmp_path), tmp_path / "sweep"
    slow = _spec().cells[1].run_id
    _control(out, hang=[slow])
    status = main(_sweep_args(config, out, "--workers", "2", "--cell-timeout", "1"))
    assert status == 1  # a failed cell, as for any failure
    assert f"{slow}: failed" in capsys.readouterr().out
    result = json.loads((out / "runs" / slow / "result.json").read_text())
    assert result["status"] == "failed"
    assert result["error"] == "cell timed out after 1 s (--cell-timeout)"
    assert not (out / "runs" / slow / "DONE").exists()
    assert sorted(_calls(out)) == sorted(c.run_id for c in _spec().cells)  # no retry
    _control(out)
    assert main(_sweep_args(config, out, "--resume", "--cell-timeout", "30")) == 0
    assert _calls(out)[-1] == slow


@pytest.mark.slow
def test_a_cell_deaf_to_the_alarm_is_killed_by_the_driver(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    stuck = _spec().cells[0].run_id
    _control(out, hang_unstoppable=[stuck])
    summary = run_sweep(_spec(), out, cell_fn=FAKE, workers=2, display=False, cell_timeout=1.0)
    status = {o.run_id: o.status for o in summary.outcomes}
    assert status.pop(stuck) == "failed" and set(status.values()) == {"ok"}
    result = json.loads((out / "runs" / stuck / "result.json").read_text())
    assert result["error"] == "cell timed out after 1 s (--cell-timeout)"
    assert _calls(out).count(stuck) == 1  # killed on purpose: not retried


@pytest.mark.parametrize("value", ["0", "-3", "nan", "inf"])
def test_cell_timeout_must_be_positive(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], value: str
) -> None:
    assert main(_sweep_args(_config(tmp_path), tmp_path / "s", "--cell-timeout", value)) == 2
    assert "--cell-timeout must be a number of seconds > 0" in _one_line_error(capsys, "sweep")


# ---------------------------------------------------------------- item 9: paths, disks, Ray
def test_sweep_out_is_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    assert main(_sweep_args(_config(tmp_path), blocker)) == 2
    assert f"{str(blocker)!r} is a file, not a folder" in _one_line_error(capsys, "sweep")
    assert main(_sweep_args(_config(tmp_path), blocker / "deeper")) == 2
    assert "is a file, not a folder" in _one_line_error(capsys, "sweep")


def test_binary_sweep_config(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = tmp_path / "grid.yaml"
    config.write_bytes(bytes(range(256)) * 4)
    assert main(_sweep_args(config, tmp_path / "out")) == 2
    assert "is not a text file" in _one_line_error(capsys, "sweep")
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_a_full_disk_stops_the_sweep_in_one_line_and_resume_recovers(
    small_fs, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    grid = {**GRID, "seeds": [0, 1, 2, 3], "grid": [{"product": {"mode": ["none", "penalty"]}}]}
    config = _config(tmp_path, grid)
    disk = small_fs.mount(64)  # room for a few cells only
    out = disk / "sweep"
    assert main(_sweep_args(config, out, "--workers", "2")) == 2
    line = _one_line_error(capsys, "sweep")
    assert "No space left on device" in line and "--resume" in line
    small_fs.remount(disk, 8192)
    assert main(_sweep_args(config, out, "--workers", "2", "--resume")) == 0
    reference = tmp_path / "reference"
    run_sweep(load_sweep(config), reference, cell_fn=FAKE, workers=1, display=False)
    pd.testing.assert_frame_equal(_values(out), _values(reference))


def _closed_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def test_an_unreachable_ray_address_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("ray")
    address = f"127.0.0.1:{_closed_port()}"
    args = _sweep_args(_config(tmp_path), tmp_path / "out", "--engine", "ray")
    assert main([*args, "--address", address]) == 2
    line = _one_line_error(capsys, "sweep")
    assert f"--address {address!r}: cannot reach a Ray cluster there" in line
    assert main([*args, "--address", "head:notaport"]) == 2
    assert "expected HOST:PORT" in _one_line_error(capsys, "sweep")


class _OneCpuRay:
    """Ray as the engine's driver loop sees it, with one CPU and a virtual clock: tasks run
    one at a time for ``duration`` s each, the others wait in the queue. A task's worker
    writes its pid to its cells' folders when it begins (as ``begin_cell`` does)."""

    def __init__(self, duration: float) -> None:
        self.now = 0.0
        self.duration = duration
        self.queue: list[tuple[object, list[str], list[dict]]] = []
        self.began: float | None = None
        self.done: dict[object, list[dict]] = {}
        self.cancelled: list[object] = []

    def remote(self, **options: object):
        return lambda fn: types.SimpleNamespace(remote=self._submit)

    def _submit(self, cell_fn: str, cells: list[dict], dirs: list[str], timeout: float):
        ref = object()
        self.queue.append((ref, dirs, cells))
        self._begin()
        return ref

    def _begin(self) -> None:
        if self.began is None and self.queue:
            self.began = self.now
            for path in self.queue[0][1]:
                Path(path).mkdir(parents=True, exist_ok=True)
                (Path(path) / "worker.pid").write_text(f"{1000 + len(self.done)}\n")

    def available_resources(self) -> dict[str, float]:
        return {"CPU": 1.0}

    def wait(self, refs: list[object], num_returns: int, timeout: float):
        self.now += timeout
        if self.began is None or self.now - self.began < self.duration:
            return [], refs
        ref, _, cells = self.queue.pop(0)
        self.done[ref] = cells
        self.began = None
        self._begin()
        return [ref], [r for r in refs if r is not ref]

    def get(self, ref: object) -> list[CellOutcome]:
        return [CellOutcome(c["run_id"], "ok", self.duration) for c in self.done[ref]]

    def cancel(self, ref: object, force: bool = False) -> None:
        self.cancelled.append(ref)


@pytest.mark.parametrize(("duration", "cancelled"), [(9.0, 0), (16.0, 2)])
def test_ray_deadline_runs_from_the_start_of_a_task_not_its_submission(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, duration: float, cancelled: int
) -> None:
    # Two cells, --cell-timeout 10 (the driver's deadline: 10 + 5 s after a task began), two
    # in flight on one CPU: the second waits in Ray's queue while the first runs. 9 s cells
    # are within their time, however long they waited; 16 s cells are not, both cancelled.
    fake = _OneCpuRay(duration)
    monkeypatch.setattr(ray_engine, "time", types.SimpleNamespace(monotonic=lambda: fake.now))
    cells = _spec().cells[:2]
    progress = SweepProgress(len(cells), enabled=False, workers=2)
    results: dict[str, CellOutcome] = {}
    todo = [Task((cell,)) for cell in cells]
    ray_engine._run_tasks(fake, todo, tmp_path, FAKE, 2, progress, 10.0, results)
    assert len(fake.cancelled) == cancelled
    assert sorted(results) == sorted(cell.run_id for cell in cells)
