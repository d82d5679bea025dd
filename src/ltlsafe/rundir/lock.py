"""One writer per folder: an exclusive lock file inside each run and sweep folder.

``RUN/run.lock`` is held by whatever writes into a run folder (``train``, ``evaluate``,
``verify``, a sweep's cell worker), ``OUT/sweep.lock`` by a sweep's driver and by
``report``. A second writer is refused at once with a one-line error naming the holder (its
pid and what it is doing), so two ``train --force`` into one folder can no longer leave one
run's ``config.json`` beside the other's ``model.zip``.

How the lock is taken, and why:

- the file is opened with ``O_NOFOLLOW`` (and ``O_CREAT``): a symbolic link where the lock
  should be is refused, never followed, so a planted link cannot make ltlsafe empty a file
  elsewhere; what is opened must be a regular file with one name (a hard link would be
  emptied too);
- ``fcntl.flock`` makes it exclusive; the kernel drops it when the holder's file closes, so
  a holder that was killed leaves a *stale* lock that the next writer simply takes over (the
  pid in the file is only for the message). The file stays when released: removing it would
  let a third writer lock a new file while a second still holds the old one;
- within one process a run folder's lock is re-entrant: a sweep's cell worker holds its run
  folder while the ``train``, ``evaluate`` and ``verify_run`` it calls take the same lock
  again (a sweep's lock is not: a second sweep is refused even from the same process);
- before the lock is granted, the folder is checked for symbolic links to folders (a linked
  ``eval/``, ``dtmc/``, ``figures/`` or ``runs/<id>``); while it is held every
  :mod:`ltlsafe.atomic` write below the folder refuses links (:func:`ltlsafe.atomic.guarded`).
  The folder named itself may be a link: it is the user's choice of place.

Where ``fcntl`` does not exist (Windows) folders are checked but not locked.
"""

from __future__ import annotations

import contextlib
import functools
import os
import stat
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import ParamSpec, TypeVar

from ltlsafe.atomic import guarded, symlink_error
from ltlsafe.errors import ConfigError, OutputError, output_error

RUN_LOCK = "run.lock"
SWEEP_LOCK = "sweep.lock"

P = ParamSpec("P")
R = TypeVar("R")
L = TypeVar("L", bound="FolderLock")


class FolderGone(OutputError):
    """A locked folder was removed or replaced while its holder ran (its lock file is gone)."""


@dataclass(frozen=True)
class LockKind:
    """What a lock guards, for its file name and its messages.

    Attributes:
        name: The lock file's name inside the folder.
        what: The folder's kind, as messages name it (``"run folder"``).
        hint: What to do instead, ending the refusal (``"choose another folder"``).
        depth: How many levels below the folder are checked for linked folders at
            lock time (``None``: all; a sweep checks its own entries and ``runs/<id>``,
            each run folder is checked by its own lock).
        reentrant: A process holding the lock may take it again (a cell worker's
            ``train``); else a second hold is refused like another process's (a sweep
            inside a sweep is a mistake).
    """

    name: str
    what: str
    hint: str
    depth: int | None
    reentrant: bool


RUN = LockKind(RUN_LOCK, "run folder", "choose another folder", None, reentrant=True)
SWEEP = LockKind(SWEEP_LOCK, "sweep directory", "choose another --out", 2, reentrant=False)

# Locks this process holds: absolute lock path → [descriptor, holds].
_HELD: dict[str, list[int]] = {}
_HELD_LOCK = threading.Lock()


class FolderLock:
    """The lock of one folder, held while the context is open.

    Args:
        folder: The folder to lock.
        kind: :data:`RUN` or :data:`SWEEP`.
        role: What the holder does (``"train"``, ``"sweep"``…), written beside its pid so
            that a refused writer learns who holds the folder.
        create: Create the folder when it does not exist (else a missing folder is an
            error).
        parents: With ``create``, also create missing parent folders (a sweep's cell
            worker does not: a sweep folder deleted under it must not come back).
        allow_link: The folder itself may be a symbolic link (not for a sweep's
            ``runs/<id>``, which lies inside the sweep).

    Raises:
        ConfigError: On entry: another process holds the lock (naming its pid and role),
            the folder is a file, or it is missing and ``create`` is false.
        OutputError: On entry: a linked folder (or lock file) inside the folder, a lock
            file that is not a regular file, or the folder cannot be created.
    """

    def __init__(
        self,
        folder: str | os.PathLike[str],
        kind: LockKind = RUN,
        *,
        role: str = "process",
        create: bool = True,
        parents: bool = True,
        allow_link: bool = True,
    ) -> None:
        self.folder = Path(folder)
        self.kind = kind
        self.path = self.folder / kind.name
        self.role = " ".join(role.split()) or "process"
        self.create = create
        self.parents = parents
        self.allow_link = allow_link
        self._key = os.path.abspath(self.path)
        self._guard: contextlib.ExitStack | None = None

    def __enter__(self: L) -> L:
        with _HELD_LOCK:
            held = _HELD.get(self._key) if self.kind.reentrant else None
            if held is not None:  # this process holds it already (a cell calling train)
                held[1] += 1
        if held is None:  # (a second hold of a lock that is not re-entrant fails in flock)
            self._prepare_folder()
            check_real_tree(self.folder, self.kind.depth)
            fd = self._acquire()
            with _HELD_LOCK:
                _HELD[self._key] = [fd, 1]
        self._guard = contextlib.ExitStack()
        self._guard.enter_context(guarded(self.folder))
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._guard is not None:
            self._guard.close()
            self._guard = None
        with _HELD_LOCK:
            held = _HELD.get(self._key)
            if held is None:
                return
            held[1] -= 1
            if held[1] == 0:
                del _HELD[self._key]
                os.close(held[0])  # closing the file releases the flock

    def intact(self) -> bool:
        """Whether the folder still holds the lock file this process locked (``False``
        once the folder was removed, or replaced by another one)."""
        with _HELD_LOCK:
            held = _HELD.get(self._key)
            if held is None:
                return False
            try:
                mine = os.fstat(held[0])
                now = os.lstat(self.path)
            except OSError:
                return False
        return (mine.st_dev, mine.st_ino) == (now.st_dev, now.st_ino)

    def _prepare_folder(self) -> None:
        folder = self.folder
        if folder.is_symlink() and not self.allow_link:
            raise symlink_error(folder, folder.parent)
        if os.path.lexists(folder) and not folder.is_dir():
            prefix = "run: " if self.kind is RUN else ""
            raise ConfigError(
                f"{prefix}{str(folder)!r} is a file, not a {self.kind.what.split()[0]} folder"
            )
        if folder.is_dir():
            return
        if not self.create:
            raise ConfigError(f"{self.kind.what} {str(folder)!r} does not exist")
        try:
            folder.mkdir(parents=self.parents, exist_ok=True)
        except OSError as exc:
            raise output_error(folder, exc) from None

    def _acquire(self) -> int:
        """Open, check and lock the lock file; its descriptor (locked, our pid written)."""
        flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0)
        flags |= getattr(os, "O_NONBLOCK", 0)  # a FIFO planted as the lock must not hang us
        try:
            fd = os.open(self.path, flags, 0o644)
        except OSError as exc:
            if self.path.is_symlink():  # ELOOP: O_NOFOLLOW met a link
                raise symlink_error(self.path, self.folder) from None
            raise output_error(self.path, exc) from None
        try:
            info = os.fstat(fd)
            if not stat.S_ISREG(info.st_mode) or info.st_nlink != 1:
                kind = "has another name (a hard link)" if stat.S_ISREG(info.st_mode) else ""
                raise OutputError(
                    f"lock file {str(self.path)!r} {kind or 'is not a regular file'}; "
                    f"ltlsafe locks only a plain file of its own: remove it and try again"
                )
            self._flock(fd)
            try:
                os.ftruncate(fd, 0)
                os.lseek(fd, 0, os.SEEK_SET)  # (os.pwrite does not exist everywhere)
                os.write(fd, f"{os.getpid()} {self.role}\n".encode())
            except OSError:
                # A full disk: the flock holds without the note of who holds it (a refused
                # writer then reads "pid unknown"); the writes that need room say so.
                pass
        except BaseException:
            os.close(fd)
            raise
        return fd

    def _flock(self, fd: int) -> None:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: checked, not locked
            return
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            pid, role = _holder(fd)
            raise ConfigError(
                f"{self.kind.what} {str(self.folder)!r} is in use by another {role} "
                f"(pid {pid}, lock {self.kind.name}); wait for it to end or {self.kind.hint}"
            ) from None
        except OSError as exc:
            raise output_error(self.path, exc) from None


def _holder(fd: int) -> tuple[str, str]:
    """``(pid, role)`` the holder wrote into the lock file (``unknown``/``process``)."""
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        text = os.read(fd, 256).decode("utf-8", "replace")
    except OSError:
        text = ""
    pid, _, role = text.strip().partition(" ")
    return (pid if pid.isdigit() else "unknown"), (role.strip() or "process")


def check_real_tree(root: str | os.PathLike[str], depth: int | None = None) -> None:
    """Refuse a folder holding a symbolic link to a folder (or a dangling link) inside it.

    Args:
        root: The folder (it may itself be a link).
        depth: Levels below ``root`` to look at (``1``: its own entries); ``None``: all.

    Raises:
        OutputError: Naming the first link found.
    """
    base = os.fspath(root)  # as the caller spelled it, for the message
    for current, folders, files in os.walk(base, followlinks=False):
        for name in (*folders, *files):
            path = os.path.join(current, name)
            # os.walk lists links to folders among the folders, dangling links among files.
            if os.path.islink(path) and (name in folders or not os.path.exists(path)):
                raise symlink_error(path, base)
        level = 0 if current == base else len(os.path.relpath(current, base).split(os.sep))
        if depth is not None and level + 1 >= depth:
            folders[:] = []


def run_lock(
    run_dir: str | os.PathLike[str],
    *,
    role: str = "process",
    create: bool = True,
    parents: bool = True,
    allow_link: bool = True,
) -> FolderLock:
    """The lock of a run folder (``RUN/run.lock``); see :class:`FolderLock`."""
    return FolderLock(
        run_dir, RUN, role=role, create=create, parents=parents, allow_link=allow_link
    )


def sweep_lock(out_dir: str | os.PathLike[str], *, role: str = "sweep") -> FolderLock:
    """The lock of a sweep directory (``OUT/sweep.lock``, the folder must exist)."""
    return FolderLock(out_dir, SWEEP, role=role, create=False)


def holds_run_lock(role: str) -> Callable[[Callable[P, R]], Callable[P, R]]:
    """Decorate ``fn(run_dir, ...)`` to hold ``run_dir``'s lock while it runs.

    A call with ``write=False`` writes nothing and takes no lock; nor does a call on a
    path that is not a folder (the function itself refuses it, with its own message).
    """

    def decorate(fn: Callable[P, R]) -> Callable[P, R]:
        @functools.wraps(fn)
        def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
            run_dir = args[0] if args else kwargs.get("run_dir")
            if kwargs.get("write", True) is False or not isinstance(run_dir, (str, os.PathLike)):
                return fn(*args, **kwargs)
            if not os.path.isdir(run_dir):
                return fn(*args, **kwargs)
            with run_lock(run_dir, role=role, create=False):
                return fn(*args, **kwargs)

        return wrapper

    return decorate


__all__ = [
    "RUN",
    "RUN_LOCK",
    "SWEEP",
    "SWEEP_LOCK",
    "FolderGone",
    "FolderLock",
    "LockKind",
    "check_real_tree",
    "holds_run_lock",
    "run_lock",
    "sweep_lock",
]
