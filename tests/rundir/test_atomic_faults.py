"""``ltlsafe.atomic`` and run ids under faults: modes by the umask, one-line write errors."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from ltlsafe import atomic
from ltlsafe.errors import LtlsafeError, OutputError
from ltlsafe.experiments.grid import make_run_id
from ltlsafe.rundir import check_run_id


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


@pytest.mark.parametrize(("umask", "expected"), [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_new_files_get_the_mode_the_umask_gives(tmp_path: Path, umask: int, expected: int) -> None:
    old = os.umask(umask)
    try:
        atomic.write_text(tmp_path / "a.txt", "x")
        atomic.write_json(tmp_path / "b.json", {"x": 1})
        with atomic.atomic_path(tmp_path / "c.bin") as tmp:
            tmp.write_bytes(b"x")
    finally:
        os.umask(old)
    for name in ("a.txt", "b.json", "c.bin"):
        assert _mode(tmp_path / name) == expected, name


def test_a_rewritten_file_keeps_its_mode(tmp_path: Path) -> None:
    path = tmp_path / "results.csv"
    atomic.write_text(path, "a")
    path.chmod(0o640)
    atomic.write_text(path, "b")
    assert _mode(path) == 0o640 and path.read_text() == "b"


def test_a_file_in_the_way_is_one_line_and_leaves_nothing(tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("x")
    with pytest.raises(OutputError) as info:
        atomic.write_json(tmp_path / "afile" / "run" / "config.json", {})
    message = str(info.value)
    assert isinstance(info.value, LtlsafeError) and isinstance(info.value, OSError)
    assert "\n" not in message and "afile' is a file, not a folder" in message


def test_a_failed_write_removes_the_folders_it_made(tmp_path: Path) -> None:
    target = tmp_path / "new" / "eval" / "summary.json"

    class DiskFull(OSError):
        pass

    with (
        pytest.raises(OutputError, match="cannot write .*summary.json"),
        atomic.atomic_path(target),
    ):
        raise DiskFull(28, "No space left on device")
    assert not (tmp_path / "new").exists()
    assert list(tmp_path.iterdir()) == []


def test_run_ids_of_the_grid_pass_and_paths_do_not() -> None:
    for overrides in ({"mode": "penalty", "total_timesteps": 40000, "seed": 0}, {"seed": 3}):
        run_id = make_run_id(overrides)
        assert check_run_id(run_id) == run_id
    for bad in ("../../elsewhere", "..", ".", "", "a/b", "/abs", "a\\b", None, 5, "x\0y"):
        with pytest.raises(LtlsafeError, match="is not a run folder name"):
            check_run_id(bad)
