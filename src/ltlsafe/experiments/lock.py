"""One sweep per sweep directory: an exclusive lock on ``OUT/sweep.lock``.

Two sweeps into the same folder would both run every cell into the same run folders. The
first takes the lock (and writes its pid there); the second is refused with the holder's
pid. The lock is :class:`ltlsafe.rundir.lock.FolderLock`, the same mechanism as each run
folder's ``run.lock`` (which the sweep's cell workers hold, one per cell): a symbolic link
or any other non-regular file as ``sweep.lock`` is refused, a stale lock of a killed sweep
is taken over, and the sweep folder is checked for linked folders (``runs/<id>``,
``figures/``) before anything is written.
"""

from __future__ import annotations

import os

from ltlsafe.rundir.lock import SWEEP, SWEEP_LOCK, FolderLock

LOCK_NAME = SWEEP_LOCK


class SweepLock(FolderLock):
    """The lock of a sweep directory, held while the context is open.

    Args:
        out_dir: The sweep directory (it must exist).
        role: What the holder does (``"sweep"``, ``"report"``), named to a refused writer.

    Raises:
        ConfigError: On entry, when another process holds the lock (naming its pid).
        OutputError: On entry, when ``sweep.lock`` is a link or not a regular file, or a
            folder inside the sweep directory is a link.
    """

    def __init__(self, out_dir: str | os.PathLike[str], role: str = "sweep") -> None:
        super().__init__(out_dir, SWEEP, role=role, create=False)
