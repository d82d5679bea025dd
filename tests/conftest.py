"""Fixtures shared by the fault tests: small file systems that fill up or refuse writes."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from helpers.baselines import BaselineRuns


class SmallFilesystems:
    """Mounts tmpfs file systems under ``tmp_path``; the test skips where it cannot."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.points: list[Path] = []

    def mount(self, size_kb: int, *, read_only: bool = False) -> Path:
        """A fresh tmpfs of ``size_kb`` KiB (read-only if asked), mounted for this test."""
        if not sys.platform.startswith("linux") or shutil.which("mount") is None:
            pytest.skip("needs Linux mount(8) to make a small or read-only file system")
        point = self.root / f"fs{len(self.points)}"
        point.mkdir()
        options = f"size={size_kb}k" + (",ro" if read_only else "")
        done = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(point)],
            capture_output=True,
            text=True,
        )
        if done.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here (needs root): {done.stderr.strip()}")
        self.points.append(point)
        return point

    def remount(self, point: Path, size_kb: int) -> None:
        """Grow (or shrink) a mounted tmpfs, keeping its files."""
        subprocess.run(
            ["mount", "-o", f"remount,size={size_kb}k", str(point)], check=True, capture_output=True
        )

    @staticmethod
    def fill(folder: Path) -> None:
        """Write into ``folder`` until its file system is full."""
        fd = os.open(folder / "filler", os.O_WRONLY | os.O_CREAT)
        try:
            while True:
                os.write(fd, b"\0" * 4096)
        except OSError:
            pass
        finally:
            os.close(fd)

    def unmount_all(self) -> None:
        for point in reversed(self.points):
            subprocess.run(["umount", "-l", str(point)], capture_output=True)


@pytest.fixture
def small_fs(tmp_path: Path) -> Iterator[SmallFilesystems]:
    """Small tmpfs file systems (disk-full and read-only tests); unmounted afterwards."""
    filesystems = SmallFilesystems(tmp_path)
    try:
        yield filesystems
    finally:
        filesystems.unmount_all()


@pytest.fixture(scope="session")
def baseline_runs(tmp_path_factory: pytest.TempPathFactory) -> BaselineRuns:
    """Evaluated random baselines, built once per session (:mod:`helpers.baselines`)."""
    return BaselineRuns(tmp_path_factory.mktemp("baselines"))
