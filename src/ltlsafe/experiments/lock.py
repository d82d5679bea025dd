"""One sweep per sweep directory: an exclusive lock on ``OUT/sweep.lock``.

Two sweeps into the same folder would both run every cell into the same run folders. The
first takes ``fcntl.flock`` on ``sweep.lock`` (and writes its pid there); the second is
refused with the holder's pid. The kernel drops the lock when the holder's file closes, so
a driver that was killed leaves no stale lock behind; the file itself stays (removing it
would let a third sweep lock a new file while the second still holds the old one).
Where ``fcntl`` does not exist (Windows) sweeps are not locked.
"""

from __future__ import annotations

import os
from pathlib import Path
from types import TracebackType
from typing import IO

from ltlsafe.errors import ConfigError, output_error

LOCK_NAME = "sweep.lock"


class SweepLock:
    """The lock of a sweep directory, held while the context is open.

    Args:
        out_dir: The sweep directory (it must exist).

    Raises:
        ConfigError: On entry, when another process holds the lock (naming its pid).
    """

    def __init__(self, out_dir: str | os.PathLike[str]) -> None:
        self.path = Path(out_dir) / LOCK_NAME
        self._file: IO[str] | None = None

    def __enter__(self) -> SweepLock:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no lock
            return self
        try:
            handle = open(self.path, "a+", encoding="utf-8")  # noqa: SIM115 - held until exit
        except OSError as exc:
            raise output_error(self.path, exc) from None
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:  # BlockingIOError: held by another open file
            handle.seek(0)
            holder = handle.read().strip() or "unknown"
            handle.close()
            raise ConfigError(
                f"sweep directory {str(self.path.parent)!r} is in use by another sweep "
                f"(pid {holder}, lock {LOCK_NAME}); wait for it to end or choose another --out"
            ) from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"{os.getpid()}\n")
        handle.flush()
        self._file = handle
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._file is not None:
            self._file.close()  # closing the file releases the flock
            self._file = None
