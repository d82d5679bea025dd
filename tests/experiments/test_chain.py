"""Training chains: cells that differ only in ``total_timesteps`` share one training, and
each gets exactly the run (model, evaluation, verification) it would have trained alone."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
import torch
import yaml

from helpers.model_files import model_parts
from ltlsafe.cli import main
from ltlsafe.errors import ConfigError
from ltlsafe.experiments.chain import (
    Task,
    chain_timeout_message,
    execute_chain,
    execute_task,
    member_dirs,
    plan_tasks,
)
from ltlsafe.experiments.grid import expand, load_sweep
from ltlsafe.experiments.pool import _LocalRun
from ltlsafe.experiments.progress import SweepProgress, fit_cost
from ltlsafe.experiments.protocol import begin_cell, execute_cell, write_ok
from ltlsafe.experiments.sweep import DEFAULT_CELL_FN, run_sweep

FAKE = "ltlsafe.experiments.fake:fake_cell"
#: A tiny Nuclear study: 4 × 64 = 256 samples a rollout, the paper's hub and penalty.
TINY = {
    "experiment": "nuclear",
    "base": {
        "env": "nuclear",
        "env_options": {"layout": "hub"},
        "spec": "G !exceed",
        "penalty_coef": 5.0,
        "progress_bar": False,
        "tensorboard": False,
        "n_envs": 4,
        "n_steps": 64,
        "batch_size": 128,
        "n_epochs": 2,
    },
    "evaluate": {"episodes": 5},
    "verify": {"abstraction": "exact", "backends": ["storm", "builtin"], "induced": True},
    "grid": [{"product": {"total_timesteps": [1024, 2048], "mode": ["lagrangian"]}}],
}
STUDY = {  # the Nuclear grid's shape: 5 budgets × 2 learning rates × 2 modes × 2 seeds
    "experiment": "nuclear",
    "base": {"env": "nuclear"},
    "seeds": [0, 1],
    "grid": [
        {
            "product": {
                "total_timesteps": [20000, 40000, 60000, 80000, 100000],
                "learning_rate": [0.0002, 0.001],
                "mode": ["penalty", "none"],
            }
        }
    ],
}


def _tiny(**changes: Any) -> dict[str, Any]:
    return {**TINY, **changes}


def _dirs(task: Task, root: Path) -> list[str]:
    return [str(root / c.run_id) for c in task.cells]


# ----------------------------------------------------------------------------- comparisons
def _untimed(value: Any) -> Any:
    """A JSON value without wall-clock figures and absolute paths (``seconds``, ``run``)."""
    if isinstance(value, dict):
        return {
            k: _untimed(v)
            for k, v in value.items()
            if "second" not in k
            and not k.startswith("time_")
            and not k.endswith("_s")
            and k not in ("run", "finished", "train_steps_per_s", "steps_per_s", "chain")
        }
    if isinstance(value, list):
        return [_untimed(v) for v in value]
    return value


def _json(path: Path) -> Any:
    return json.loads(path.read_text())


def assert_same_cell(chained: Path, alone: Path) -> None:
    """Two run directories of one cell agree in everything but timings."""
    data, policy, optimizer = model_parts(chained)
    data_a, policy_a, optimizer_a = model_parts(alone)
    assert data == data_a
    assert (
        all(torch.equal(policy[k], policy_a[k]) for k in policy_a)
        and policy.keys() == policy_a.keys()
    )
    for state, state_a in zip(optimizer["state"].values(), optimizer_a["state"].values()):
        assert all(torch.equal(state[k], state_a[k]) for k in state_a)
    for name in ("cell.json", "config.json", "run.json", "verify.json", "result.json"):
        assert _untimed(_json(chained / name)) == _untimed(_json(alone / name)), name
    for name in ("eval/summary.json", "eval/trajectories.parquet"):
        assert (chained / name).read_bytes() == (alone / name).read_bytes(), name
    dtmc = sorted(p.relative_to(alone) for p in (alone / "dtmc").rglob("*") if p.is_file())
    assert dtmc and dtmc == sorted(
        p.relative_to(chained) for p in (chained / "dtmc").rglob("*") if p.is_file()
    )
    assert all((chained / p).read_bytes() == (alone / p).read_bytes() for p in dtmc)

    def rows(run: Path) -> list[dict[str, str]]:
        with open(run / "progress.csv", newline="") as fh:
            drop = ("steps_per_s", "time_s")
            return [{k: v for k, v in r.items() if k not in drop} for r in csv.DictReader(fh)]

    assert rows(chained) == rows(alone)


# ----------------------------------------------------------------------------- planning
def test_cells_that_differ_only_in_timesteps_form_one_chain() -> None:
    tasks = plan_tasks(expand(STUDY).cells, chain=True)
    assert len(tasks) == 8 and all(len(t.cells) == 5 for t in tasks)
    for task in tasks:
        budgets = [c.overrides["total_timesteps"] for c in task.cells]
        assert budgets == [20000, 40000, 60000, 80000, 100000]
        rest = {json.dumps({**c.overrides, "total_timesteps": 0}) for c in task.cells}
        assert len(rest) == 1
    # grid order of each chain's first cell, every cell exactly once
    cells = expand(STUDY).cells
    assert [t.key for t in tasks] == [
        c.run_id for c in cells if c.overrides["total_timesteps"] == 20000
    ]
    assert sorted(c.run_id for t in tasks for c in t.cells) == sorted(c.run_id for c in cells)
    assert plan_tasks(cells, chain=False) == [Task((c,)) for c in cells]


def test_cells_that_cannot_chain_run_alone() -> None:
    cells = expand(STUDY).cells
    short = cells[0]
    long = next(c for c in cells if c.overrides == {**short.overrides, "total_timesteps": 40000})
    assert [len(t.cells) for t in plan_tasks([short, long], chain=True)] == [2]
    other_eval = replace(long, evaluate={**long.evaluate, "episodes": 7})
    other_verify = replace(long, verify={**long.verify, "induced": True})
    invalid = replace(long, overrides={**long.overrides, "learning_rate": -1.0})
    for other in (other_eval, other_verify, invalid):
        assert [len(t.cells) for t in plan_tasks([short, other], chain=True)] == [1, 1]
    grid = [{"product": {"total_timesteps": [100, 200], "gamma": [0.9, 0.99]}}]
    tasks = plan_tasks(expand({**STUDY, "seeds": [0], "grid": grid}).cells, chain=True)
    assert [[c.overrides["total_timesteps"] for c in t.cells] for t in tasks] == [[100, 200]] * 2
    assert [t.cells[0].overrides["gamma"] for t in tasks] == [0.9, 0.99]


def test_a_resume_chains_only_the_cells_still_to_run() -> None:
    cells = expand(STUDY).cells
    todo = [c for c in cells if c.overrides["total_timesteps"] <= 60000]  # 80k, 100k done
    tasks = plan_tasks(todo, chain=True)
    assert {max(c.overrides["total_timesteps"] for c in t.cells) for t in tasks} == {60000}


def test_the_sweep_file_switch(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert expand(STUDY).chain is True
    assert expand({**STUDY, "chain": False}).chain is False
    with pytest.raises(ConfigError, match="'chain' must be true or false"):
        expand({**STUDY, "chain": "yes"})
    config = tmp_path / "grid.yaml"
    config.write_text(yaml.safe_dump({**STUDY, "chain": 1}))
    assert main(["sweep", str(config), "--out", str(tmp_path / "out"), "--no-display"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["ltlsafe sweep: error: sweep config field 'chain' must be true or false, got 1"]


def test_fake_cells_never_chain(tmp_path: Path) -> None:
    spec = expand({**STUDY, "seeds": [0], "grid": [{"product": {"total_timesteps": [100, 200]}}]})
    summary = run_sweep(spec, tmp_path, cell_fn=FAKE, workers=1, display=False)
    assert summary.count("ok") == 2
    assert sorted((tmp_path / "fake_calls.log").read_text().split()) == ["ts100_s0", "ts200_s0"]
    assert all(
        "chain" not in _json(tmp_path / "runs" / c.run_id / "result.json") for c in spec.cells
    )
    with pytest.raises(ValueError, match="only ltlsafe.experiments.cell:run_cell cells chain"):
        execute_task(FAKE, [c.to_dict() for c in spec.cells], ["a", "b"])


# ----------------------------------------------------------------------------- equivalence
def test_a_chain_gives_each_cell_the_run_it_trains_alone(tmp_path: Path) -> None:
    """The brief's test: total_timesteps [1024, 2048] chained and not (λ moves each rollout)."""
    (task,) = plan_tasks(expand(TINY).cells, chain=True)
    assert [c.overrides["total_timesteps"] for c in task.cells] == [1024, 2048]
    outcomes = execute_chain([c.to_dict() for c in task.cells], _dirs(task, tmp_path / "chain"))
    assert [o.status for o in outcomes] == ["ok", "ok"]
    for cell in task.cells:
        alone = execute_cell(DEFAULT_CELL_FN, cell.to_dict(), str(tmp_path / "alone" / cell.run_id))
        assert alone.status == "ok"
        assert_same_cell(tmp_path / "chain" / cell.run_id, tmp_path / "alone" / cell.run_id)
    result = _json(tmp_path / "chain" / task.cells[0].run_id / "result.json")
    assert result["chain"] == {
        "members": [c.run_id for c in task.cells],
        "trained_to": 2048,
        "training_run": task.cells[-1].run_id,
    }
    short, long = (
        _json(tmp_path / "chain" / c.run_id / "result.json")["metrics"] for c in task.cells
    )
    assert 0 < short["time_train_s"] <= long["time_train_s"]


def test_a_retried_chain_trains_only_for_its_unfinished_members(tmp_path: Path) -> None:
    spec = expand(
        _tiny(grid=[{"product": {"total_timesteps": [512, 1024, 1536], "mode": ["penalty"]}}])
    )
    (task,) = plan_tasks(spec.cells, chain=True)
    dirs = _dirs(task, tmp_path)
    execute_chain([c.to_dict() for c in task.cells], dirs)
    before = {d: model_parts(Path(d)) for d in dirs}
    kept = Path(dirs[-1]) / "result.json"
    stamp = kept.stat().st_mtime_ns
    for d in dirs[:2]:  # as a worker killed after finishing the longest member leaves them
        (Path(d) / "DONE").unlink()
    outcomes = execute_chain([c.to_dict() for c in task.cells], dirs)
    assert [o.status for o in outcomes] == ["ok"] * 3
    assert kept.stat().st_mtime_ns == stamp  # complete: not run again
    middle = _json(Path(dirs[1]) / "result.json")
    assert middle["chain"]["trained_to"] == 1024 and middle["chain"]["members"] == [
        c.run_id for c in task.cells[:2]
    ]
    for d in dirs:
        data, policy, _ = model_parts(Path(d))
        assert data == before[d][0] and all(torch.equal(policy[k], before[d][1][k]) for k in policy)


def test_a_chain_past_its_timeout_fails_its_unfinished_members(tmp_path: Path) -> None:
    # A million steps take minutes: the alarm (2 × 0.5 s) certainly fires inside training.
    spec = expand(_tiny(grid=[{"product": {"total_timesteps": [1_000_000, 2_000_000]}}]))
    (task,) = plan_tasks(spec.cells, chain=True)
    outcomes = execute_chain([c.to_dict() for c in task.cells], _dirs(task, tmp_path), 0.5)
    message = chain_timeout_message(0.5, 2)
    assert (
        message
        == "cell timed out: its training chain of 2 cells ran past 2 × 0.5 s (--cell-timeout)"
    )
    assert [(o.status, o.error) for o in outcomes] == [("failed", message)] * 2
    for cell in task.cells:
        run = tmp_path / cell.run_id
        assert not (run / "DONE").exists() and not (run / "model.zip").exists()
        assert _json(run / "result.json")["error"] == message


def test_a_dead_chain_worker_retries_its_unfinished_members_then_records_them(
    tmp_path: Path,
) -> None:
    cells = expand(STUDY).cells
    (task,) = [t for t in plan_tasks(cells, chain=True) if t.key == cells[0].run_id]
    longest = task.cells[-1]
    begin_cell(longest, tmp_path / longest.run_id)
    write_ok(longest, tmp_path / longest.run_id, 1.0, {})  # finished before the worker died
    run = _LocalRun(tmp_path, DEFAULT_CELL_FN, 2, SweepProgress(10, enabled=False), None)
    first = run._after_broken_pool(task, charged=True)
    assert [o.run_id for o in first] == [longest.run_id]
    (again,) = run.pending
    assert again.cells == task.cells[:-1]
    run.pending.clear()
    second = run._after_broken_pool(again, charged=True)
    assert [o.status for o in second] == ["failed"] * 4
    assert all("died 2 times while running its training chain" in o.error for o in second)


# ----------------------------------------------------------------------------- display
def test_the_display_finishes_chain_members_one_by_one(tmp_path: Path) -> None:
    (task,) = plan_tasks(expand(TINY).cells, chain=True)
    progress = SweepProgress(2, enabled=False, workers=1)
    progress.plan([task])
    progress.start_task(task, tmp_path)
    assert progress.running.keys() == {c.run_id for c in task.cells} and progress.eta_s() is None
    longest = task.cells[-1]
    begin_cell(longest, tmp_path / longest.run_id)
    progress.poll()
    assert progress.done == 0
    write_ok(longest, tmp_path / longest.run_id, 4.0, {})
    progress.poll()
    assert progress.done == 1 and list(progress.running) == [task.cells[0].run_id]
    assert progress.eta_s() is not None
    progress.finish(progress.outcomes[longest.run_id])  # the worker's report comes later
    assert progress.done == 1
    # A failure left by an earlier attempt is not news: it goes before the chain is sent.
    write_ok(longest, tmp_path / longest.run_id, 4.0, {})
    assert member_dirs(task, tmp_path) == [str(tmp_path / c.run_id) for c in task.cells]
    assert not (tmp_path / longest.run_id / "result.json").exists()


def test_eta_model() -> None:
    assert fit_cost([]) is None
    rate, overhead = fit_cost([(1000, 3.0), (2000, 5.0), (4000, 9.0)])
    assert rate == pytest.approx(0.002) and overhead == pytest.approx(1.0)
    assert fit_cost([(1000, 2.0), (1000, 4.0)]) == (pytest.approx(0.003), 0.0)
    # two chains of budgets 1k, 2k on one worker: the first done, the second untouched
    cells = expand(
        {**STUDY, "seeds": [0, 1], "grid": [{"product": {"total_timesteps": [1000, 2000]}}]}
    ).cells
    first, second = plan_tasks(cells, chain=True)
    progress = SweepProgress(4, enabled=False, workers=1)
    progress.plan([first, second])
    from ltlsafe.experiments.protocol import CellOutcome

    for cell, seconds in zip(first.cells, (3.0, 5.0)):  # rate 0.002 s/step, overhead 1 s
        progress.finish(CellOutcome(cell.run_id, "ok", seconds))
    # one training to 2000 steps and two overheads
    assert progress.eta_s() == pytest.approx(0.002 * 2000 + 2 * 1.0)


# ----------------------------------------------------------------------------- whole sweeps
def _values(out: Path) -> pd.DataFrame:
    df = pd.read_csv(out / "results.csv")
    drop = [
        c
        for c in df.columns
        if c == "elapsed_s" or c.startswith("time_") or c.endswith("_s") or c == "train_steps_per_s"
    ]
    return df.drop(columns=drop).sort_values("run_id").reset_index(drop=True)


@pytest.mark.slow
def test_chained_and_unchained_sweeps_agree(tmp_path: Path) -> None:
    grid = _tiny(
        seeds=[0, 1],
        grid=[{"product": {"total_timesteps": [512, 1024], "mode": ["penalty", "none"]}}],
    )
    spec = expand(grid)
    summary = run_sweep(spec, tmp_path / "chain", workers=2, display=False)
    assert summary.count("ok") == 8
    config = tmp_path / "grid.yaml"
    config.write_text(yaml.safe_dump(grid))
    args = ["sweep", str(config), "--out", str(tmp_path / "alone"), "--no-display", "--no-chain"]
    assert main([*args, "--workers", "2"]) == 0
    a, b = (pd.read_csv(tmp_path / d / "results.csv") for d in ("chain", "alone"))
    assert list(a.columns) == list(b.columns)  # results.csv: the same layout
    pd.testing.assert_frame_equal(_values(tmp_path / "chain"), _values(tmp_path / "alone"))
    for cell in spec.cells:
        assert "chain" in _json(tmp_path / "chain" / "runs" / cell.run_id / "result.json")
        assert "chain" not in _json(tmp_path / "alone" / "runs" / cell.run_id / "result.json")
        assert_same_cell(
            tmp_path / "chain" / "runs" / cell.run_id, tmp_path / "alone" / "runs" / cell.run_id
        )


def _sweep_process(config: Path, out: Path) -> subprocess.Popen[bytes]:
    """``ltlsafe sweep`` with one worker in a process group of its own (to signal it)."""
    args = [sys.executable, "-m", "ltlsafe.cli", "sweep", str(config), "--out", str(out)]
    return subprocess.Popen(
        [*args, "--workers", "1", "--no-display"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
        start_new_session=True,
    )


@pytest.mark.slow
def test_a_sigkilled_chain_resumes_its_unfinished_members(tmp_path: Path) -> None:
    # Each member's 3,000 validation episodes take seconds: the kill lands between members.
    grid = _tiny(
        verify={**TINY["verify"], "validate": 3000},
        grid=[{"product": {"total_timesteps": [512, 1024, 1536], "mode": ["penalty"]}}],
    )
    config = tmp_path / "grid.yaml"
    config.write_text(yaml.safe_dump(grid))
    out = tmp_path / "sweep"
    cells = load_sweep(config).cells
    proc = _sweep_process(config, out)
    try:
        deadline = time.monotonic() + 300
        while not any((out / "runs" / c.run_id / "DONE").exists() for c in cells):
            assert proc.poll() is None, "the sweep ended before a member was done"
            assert time.monotonic() < deadline, "no member finished"
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    done = [c for c in cells if (out / "runs" / c.run_id / "DONE").exists()]
    assert done == [cells[-1]]  # longest first
    stamp = (out / "runs" / done[0].run_id / "result.json").stat().st_mtime_ns
    summary = run_sweep(load_sweep(config), out, workers=1, display=False, resume=True)
    assert summary.count("skipped") == 1 and summary.count("ok") == 2
    assert (out / "runs" / done[0].run_id / "result.json").stat().st_mtime_ns == stamp
    resumed = _json(out / "runs" / cells[0].run_id / "result.json")["chain"]
    assert resumed["trained_to"] == 1024
    for cell in cells[:2]:
        alone = tmp_path / "alone" / cell.run_id
        assert execute_cell(DEFAULT_CELL_FN, cell.to_dict(), str(alone)).status == "ok"
        assert_same_cell(out / "runs" / cell.run_id, alone)


@pytest.mark.slow  # a local Ray instance takes ~10 s to start
def test_ray_runs_a_chain_as_one_task(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    spec = expand(TINY)
    run_sweep(spec, tmp_path / "local", workers=1, display=False)
    summary = run_sweep(spec, tmp_path / "ray", engine="ray", workers=1, display=False)
    assert summary.count("ok") == 2
    pd.testing.assert_frame_equal(_values(tmp_path / "local"), _values(tmp_path / "ray"))
    for cell in spec.cells:
        assert (
            _json(tmp_path / "ray" / "runs" / cell.run_id / "result.json")["chain"]["trained_to"]
            == 2048
        )


@pytest.mark.slow
def test_ctrl_c_stops_a_chain_with_exit_130_and_a_resume_completes_it(tmp_path: Path) -> None:
    from ltlsafe.experiments.protocol import cell_state

    config = tmp_path / "grid.yaml"
    config.write_text(yaml.safe_dump(TINY))
    out = tmp_path / "sweep"
    cells = load_sweep(config).cells
    proc = _sweep_process(config, out)
    try:
        deadline = time.monotonic() + 300
        while not all((out / "runs" / c.run_id / "worker.pid").exists() for c in cells):
            assert proc.poll() is None, "the sweep ended before its chain started"
            assert time.monotonic() < deadline, "the chain never started"
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGINT)  # the driver only, as a terminal's Ctrl-C reaches it
        assert proc.wait(timeout=120) == 130
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
    states = {cell_state(c, out / "runs" / c.run_id) for c in cells}
    assert states <= {"complete", "incomplete"}
    summary = run_sweep(load_sweep(config), out, workers=1, display=False, resume=True)
    assert summary.count("ok") + summary.count("skipped") == 2
    assert all(cell_state(c, out / "runs" / c.run_id) == "complete" for c in cells)
