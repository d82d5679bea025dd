"""A Ray cluster of two nodes on this machine (``ray start --head`` and ``ray start
--address``), one of which dies mid-sweep: every cell still completes, once, on the node
that is left, and the sweep exits 0.

The cluster is private to the test: its own authentication token (``RAY_AUTH_TOKEN_PATH``,
never ``~/.ray``), ports, temp dirs (so ``ray.init()`` elsewhere on the machine cannot find
it), and each node in a session of its own, torn down by session id: ``ray stop`` would
stop every Ray on the machine.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import pytest
import yaml

from ltlsafe.experiments.grid import load_sweep

pytestmark = pytest.mark.slow

FAKE = "ltlsafe.experiments.fake:fake_cell"

#: 8 tiny Nuclear cells (2 modes × 4 seeds), a second or two each once a worker has imported torch;
#: builtin verification only, so no optional backend is needed.
GRID = {
    "experiment": "nuclear",
    "base": {
        "env": "nuclear",
        "env_options": {"layout": "hub"},
        "spec": "G !exceed",
        "penalty_coef": 5.0,
        "progress_bar": False,
        "tensorboard": False,
        "n_envs": 2,
        "n_steps": 64,
        "batch_size": 64,
        "n_epochs": 1,
        "total_timesteps": 512,
    },
    "evaluate": {"episodes": 3},
    "verify": {"abstraction": "exact", "backends": ["builtin"]},
    "seeds": [0, 1, 2, 3],
    "grid": [{"product": {"mode": ["penalty", "none"]}}],
}
#: Hang guards only (the test asserts no durations): a node's start, the whole sweep.
START_S = 120.0
SWEEP_S = 600.0


@dataclass
class Node:
    """One ``ray start --block`` in a session of its own: its pid is the session id that
    every process of the node (GCS, raylet, agents, workers) shares."""

    proc: subprocess.Popen[bytes]
    log: Path

    @property
    def sid(self) -> int:
        return self.proc.pid


@dataclass
class Cluster:
    address: str
    head: Node
    worker: Node
    env: dict[str, str]
    #: The folder whose ``ray/`` is the head's temp dir (as RAY_TMPDIR, Ray's default there).
    tmpdir: Path


def _stat(pid: int) -> tuple[str, int] | None:
    """A live process's state letter and session id, ``None`` when gone or a zombie."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return None if fields[0] in ("Z", "X") else (fields[0], int(fields[3]))


def _session(sid: int) -> list[int]:
    pids = [int(p.name) for p in Path("/proc").iterdir() if p.name.isdigit()]
    return [pid for pid in pids if (_stat(pid) or ("", -1))[1] == sid]


def _raylet(node: Node) -> int:
    for pid in _session(node.sid):
        try:
            program = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[0]
        except OSError:
            continue
        if program.endswith(b"/raylet"):
            return pid
    raise AssertionError(f"no raylet in the session of node {node.sid}")


def _kill_session(node: Node) -> None:
    """SIGKILL every process of the node (and only those), until none is left."""
    for _ in range(100):
        pids = _session(node.sid)
        if not pids:
            break
        for pid in pids:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        time.sleep(0.1)
    with contextlib.suppress(subprocess.TimeoutExpired):
        node.proc.wait(timeout=10)  # reap it (its children are reparented and reaped)


def _free_ports(n: int) -> list[int]:
    socks = [socket.socket() for _ in range(n)]
    try:
        for s in socks:
            s.bind(("", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def _start_node(ray: str, args: list[str], log: Path, env: dict[str, str]) -> Node:
    """``ray start --block ARGS``; skips the test when Ray cannot start here."""
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            [ray, "start", "--block", *args],
            stdout=out,
            stderr=subprocess.STDOUT,
            env=env,
            start_new_session=True,
        )
    node = Node(proc, log)
    deadline = time.monotonic() + START_S
    while b"Ray runtime started" not in log.read_bytes():
        if proc.poll() is not None or time.monotonic() > deadline:
            _kill_session(node)
            tail = log.read_text(errors="replace").strip().splitlines()[-3:]
            pytest.skip(f"`ray start {args[0]}` failed here: {' | '.join(tail)}")
        time.sleep(0.2)
    return node


@pytest.fixture(scope="module")
def cluster() -> Iterator[Cluster]:
    """The cluster, shared by the tests here (those after the node kill use the head only)."""
    pytest.importorskip("ray")
    if not Path("/proc/self/stat").exists():
        pytest.skip("finding a node's processes needs /proc (Linux)")
    ray = Path(sys.executable).with_name("ray")
    if not ray.exists():
        found = shutil.which("ray")
        if found is None:
            pytest.skip("the `ray` command is not installed")
        ray = Path(found)
    # A short root: Ray's socket paths (SESSION/sockets/plasma_store) must stay < 108 chars.
    root = Path(tempfile.mkdtemp(prefix="ltlray"))
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("RAY_ADDRESS", "RAY_AUTH_TOKEN", "RAY_AUTH_MODE")
    }
    env["OMP_NUM_THREADS"] = "1"
    # The token as the docs make it, in a home of its own; every node and the driver read
    # it from RAY_AUTH_TOKEN_PATH (which wins over ~/.ray/auth_token).
    made = subprocess.run(
        [str(ray), "get-auth-token", "--generate"],
        capture_output=True,
        env={**env, "HOME": str(root)},
    )
    token = root / ".ray" / "auth_token"
    if token.is_file():
        env["RAY_AUTH_TOKEN_PATH"] = str(token)
    elif b"No such command" not in made.stderr:  # else a Ray from before token authentication
        shutil.rmtree(root, ignore_errors=True)
        pytest.skip(f"`ray get-auth-token --generate` failed: {made.stderr.decode()[-200:]}")
    gcs, dashboard, agent_head, agent_worker = _free_ports(4)
    common = ["--num-cpus", "1", "--object-store-memory", "100000000", "--disable-usage-stats"]
    common += ["--node-ip-address", "127.0.0.1", "--min-worker-port", "0", "--max-worker-port", "0"]
    nodes: list[Node] = []
    try:
        head_args = ["--head", "--port", str(gcs), "--dashboard-port", str(dashboard)]
        head_args += ["--include-dashboard", "false", "--dashboard-agent-listen-port"]
        head_args += [str(agent_head), "--temp-dir", str(root / "ray"), *common]
        # The GCS on the head declares a silent node dead after ~3 missed 1 s health checks
        # (Ray's default takes ~30 s): a task Ray meant for the dead node waits that long.
        checks = {"RAY_health_check_period_ms": "1000", "RAY_health_check_failure_threshold": "3"}
        nodes.append(_start_node(str(ray), head_args, root / "head.log", {**env, **checks}))
        address = f"127.0.0.1:{gcs}"
        worker_args = ["--address", address, "--dashboard-agent-listen-port", str(agent_worker)]
        worker_args += ["--temp-dir", str(root / "w"), *common]
        nodes.append(_start_node(str(ray), worker_args, root / "worker.log", env))
        yield Cluster(address, nodes[0], nodes[1], env, root)
    finally:
        for node in reversed(nodes):
            _kill_session(node)
        shutil.rmtree(root, ignore_errors=True)


def _worker_sid(run: Path) -> int | None:
    """The session of the process running the cell in ``run`` (``None``: none yet/gone)."""
    try:
        pid = int((run / "worker.pid").read_text())
    except (OSError, ValueError):
        return None
    stat = _stat(pid)
    return None if stat is None else stat[1]


def _wait_for_victim(
    proc: subprocess.Popen[bytes], runs: Path, node: Node
) -> tuple[Path, int, dict[str, int]]:
    """A cell the node runs (still training: no ``model.zip``) after it finished another:
    its folder, its worker's pid, and the ``DONE`` stamps of the cells the node finished."""
    deadline = time.monotonic() + SWEEP_S
    finished: dict[str, int] = {}
    while True:
        assert proc.poll() is None, "the sweep ended before the worker node ran two cells"
        assert time.monotonic() < deadline, "the worker node never ran two cells"
        for run in sorted(runs.glob("*")):
            if _worker_sid(run) != node.sid:
                continue
            if (run / "DONE").exists():
                finished.setdefault(run.name, (run / "DONE").stat().st_mtime_ns)
            elif finished and not (run / "model.zip").exists():
                return run, int((run / "worker.pid").read_text()), finished
        time.sleep(0.02)


def test_a_node_killed_mid_sweep_loses_no_cell(cluster: Cluster, tmp_path: Path) -> None:
    config = tmp_path / "grid.yaml"
    config.write_text(yaml.safe_dump(GRID))
    cells = [cell.run_id for cell in load_sweep(config).cells]
    out = tmp_path / "sweep"
    args = [sys.executable, "-m", "ltlsafe.cli", "sweep", str(config), "--out", str(out)]
    args += ["--engine", "ray", "--address", cluster.address, "--workers", "2", "--no-display"]
    log = tmp_path / "sweep.log"
    raylet = _raylet(cluster.worker)
    with open(log, "wb") as sink:
        proc = subprocess.Popen(args, stdout=sink, stderr=subprocess.STDOUT, env=cluster.env)
    try:
        victim, dead_worker, done_there = _wait_for_victim(proc, out / "runs", cluster.worker)
        # The node dies, and its workers with it: a real node loss takes every process at
        # once, while a worker outliving its raylet for a moment could finish the cell.
        os.kill(raylet, signal.SIGKILL)
        with contextlib.suppress(ProcessLookupError):
            os.kill(dead_worker, signal.SIGKILL)
        code = proc.wait(timeout=SWEEP_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    output = log.read_text(errors="replace")
    assert code == 0, output
    assert not _session(cluster.worker.sid)  # the node is gone, the sweep went on without it

    results = pd.read_csv(out / "results.csv")
    assert sorted(results["run_id"]) == sorted(cells)  # each cell once: none lost, none twice
    assert set(results["status"]) == {"ok"}
    assert sorted(p.name for p in (out / "runs").iterdir()) == sorted(cells)
    for run_id in cells:
        run = out / "runs" / run_id
        assert (run / "DONE").is_file() and (run / "model.zip").is_file(), run_id
        summary = json.loads((run / "eval" / "summary.json").read_text())
        assert summary["episodes"] == GRID["evaluate"]["episodes"], run_id
        assert json.loads((run / "result.json").read_text())["status"] == "ok", run_id
    # The cell the node was running was run again from scratch, elsewhere; the ones it had
    # finished were kept, not redone.
    assert int((victim / "worker.pid").read_text()) != dead_worker
    for run_id, stamp in done_there.items():
        assert (out / "runs" / run_id / "DONE").stat().st_mtime_ns == stamp, run_id


def _fake_sweep(
    tmp_path: Path, env: dict[str, str], *extra: str, out: str = "fake"
) -> subprocess.CompletedProcess[str]:
    """Two fake cells through the CLI into ``tmp_path/out``, with ``extra`` arguments."""
    config = tmp_path / "fake.yaml"
    config.write_text(yaml.safe_dump({**GRID, "seeds": [0]}))
    args = [sys.executable, "-m", "ltlsafe.cli", "sweep", str(config), "--out"]
    args += [str(tmp_path / out), "--cell", FAKE, "--no-display", "--engine", "ray", *extra]
    return subprocess.run(args, capture_output=True, text=True, env=env, timeout=SWEEP_S)


@pytest.mark.parametrize("token", ["wrong", "none"])
def test_a_refused_token_is_one_line(cluster: Cluster, tmp_path: Path, token: str) -> None:
    if "RAY_AUTH_TOKEN_PATH" not in cluster.env:
        pytest.skip("this Ray has no token authentication")
    env = dict(cluster.env)
    if token == "wrong":
        (tmp_path / "token").write_text("not-the-cluster-token")
        env["RAY_AUTH_TOKEN_PATH"] = str(tmp_path / "token")
    else:  # no token at all: an empty home, no RAY_AUTH_TOKEN_PATH
        del env["RAY_AUTH_TOKEN_PATH"]
        env["HOME"] = str(tmp_path)
    done = _fake_sweep(tmp_path, env, "--address", cluster.address)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    lines = [line for line in done.stderr.splitlines() if line.startswith("ltlsafe sweep:")]
    assert lines == [
        f"ltlsafe sweep: error: --address {cluster.address!r}: the cluster refused this "
        "machine's Ray token (missing or different); copy the head node's `ray get-auth-token` "
        "output to ~/.ray/auth_token here, or to a file that RAY_AUTH_TOKEN_PATH names"
    ]


def test_no_address_is_a_new_local_instance_and_auto_the_running_cluster(
    cluster: Cluster, tmp_path: Path
) -> None:
    # Ray's own default (address None) would join the cluster that `ray start` recorded in
    # its temp dir, and refuse --workers there; `--address auto` asks for that cluster.
    assert (cluster.tmpdir / "ray" / "ray_current_cluster").is_file()
    env = {**cluster.env, "RAY_TMPDIR": str(cluster.tmpdir)}
    local = _fake_sweep(tmp_path, env, "--workers", "1")
    assert local.returncode == 0, local.stderr
    assert "Connecting to existing Ray cluster" not in local.stderr
    joined = _fake_sweep(tmp_path, env, "--address", "auto", out="auto")
    assert joined.returncode == 0, joined.stderr
    assert "Connecting to existing Ray cluster" in joined.stderr
    for out in ("fake", "auto"):
        assert set(pd.read_csv(tmp_path / out / "results.csv")["status"]) == {"ok"}
