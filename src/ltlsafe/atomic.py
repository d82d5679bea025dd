"""Atomic file writes: write to a temporary name in the same folder, then rename.

A crash or Ctrl-C in the middle of a write leaves either the old file or no file, never a
half-written one that a resumed sweep would trust.

Inside a *guarded* folder (a run or sweep folder whose lock this process holds, see
:func:`guarded`) a write also refuses a symbolic link on its way: a linked ``eval/`` or
``dtmc/`` would send the run's files somewhere else, and a linked file name would be
replaced. The guarded folder itself may be a link (it is the folder the user named).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import stat
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ltlsafe.errors import OutputError, output_error


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it is renamed onto ``path``.

    Use it for writers that want a file name (``df.to_parquet(tmp)``, ``model.save(tmp)``).
    On an exception the temporary file is removed and ``path`` is left untouched. The file
    gets the mode a plain ``open()`` would give it (``0o666`` less the umask; an existing
    file keeps its mode), not the ``0o600`` of a temporary file.

    Raises:
        OutputError: The file cannot be written (a full or read-only disk, a file where a
            folder should be); the message names ``path``.
    """
    target = Path(path)
    check_guarded(target)
    created = _missing_parents(target)
    try:
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp_name = tempfile.mkstemp(
                prefix=f".{target.name}.", suffix=".tmp", dir=target.parent
            )
            os.close(fd)
            os.chmod(tmp_name, _file_mode(target))
        except OSError as exc:
            raise output_error(target, exc) from None
        tmp = Path(tmp_name)
        try:
            yield tmp
            os.replace(tmp, target)
        except OSError as exc:
            # Inside the block only the writer runs, and it writes ``tmp``: an OSError here is
            # a failed write of ``path`` (ENOSPC, EROFS, a quota), whatever library raised it.
            raise output_error(target, exc) from None
        finally:
            with contextlib.suppress(OSError):
                tmp.unlink(missing_ok=True)
    except BaseException:
        # Folders made for a file that was never written would look like a half result.
        for folder in created:
            with contextlib.suppress(OSError):
                folder.rmdir()  # only if empty
        raise


def _missing_parents(target: Path) -> list[Path]:
    """The folders above ``target`` that do not exist yet, deepest first."""
    missing = []
    parent = target.parent
    while not parent.exists() and parent != parent.parent:
        missing.append(parent)
        parent = parent.parent
    return missing


def _file_mode(target: Path) -> int:
    """The permission bits ``target`` gets: its own if it exists, else 0o666 less the umask."""
    try:
        return stat.S_IMODE(target.stat().st_mode)
    except OSError:
        return 0o666 & ~_umask()


def _umask() -> int:
    """The process umask, read without changing it where the system allows (Linux /proc)."""
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    # Elsewhere the only way to read it is to set it: set it back at once.
    current = os.umask(0o022)
    os.umask(current)
    return current


# Guarded folders of this process (absolute path → how many holders), see :func:`guarded`.
_GUARDED: dict[str, int] = {}
_GUARDED_LOCK = threading.Lock()


@contextlib.contextmanager
def guarded(root: str | os.PathLike[str]) -> Iterator[None]:
    """While open, every write of this module below ``root`` refuses symbolic links.

    The folder locks (:mod:`ltlsafe.rundir.lock`) open one for the folder they lock, so
    every writer inside a run folder (the model, the evaluation, the verification's
    ``dtmc/``) gets the check without knowing the folder's layout. Nested uses of one
    folder are counted.
    """
    key = os.path.abspath(root)
    with _GUARDED_LOCK:
        _GUARDED[key] = _GUARDED.get(key, 0) + 1
    try:
        yield
    finally:
        with _GUARDED_LOCK:
            _GUARDED[key] -= 1
            if not _GUARDED[key]:
                del _GUARDED[key]


def check_guarded(target: str | os.PathLike[str]) -> None:
    """Refuse ``target`` when a guarded folder holds it and a link lies on the way.

    Raises:
        OutputError: A folder between the guarded folder and ``target``, or ``target``
            itself, is a symbolic link (the message names it), or the guarded folder is
            gone (it is not created again).
    """
    full = os.path.abspath(target)
    with _GUARDED_LOCK:
        roots = [root for root in _GUARDED if full.startswith(root.rstrip(os.sep) + os.sep)]
    for root in roots:
        if not os.path.isdir(root):
            # Deleted under its holder: making its folders again would leave a skeleton
            # without the lock that the holder still believes it holds.
            raise OutputError(
                f"cannot write {str(target)!r}: its folder {root!r} was removed while "
                f"ltlsafe was writing it"
            )
        check_real_path(target, root)


def check_real_path(target: str | os.PathLike[str], root: str | os.PathLike[str]) -> None:
    """Refuse ``target`` if a path component below ``root`` (``target`` included) is a link.

    ``root`` itself may be a link; components that do not exist yet pass (they will be
    created as real folders).

    Raises:
        OutputError: Naming the first linked component and ``root``.
    """
    base = Path(root)
    try:
        parts = Path(os.path.abspath(target)).relative_to(os.path.abspath(base)).parts
    except ValueError:  # not inside ``root``: not this folder's business
        return
    current = base  # messages name the paths as the caller spelled them
    for part in parts:
        current = current / part
        if current.is_symlink():
            raise symlink_error(current, base)


def symlink_error(path: str | os.PathLike[str], root: str | os.PathLike[str]) -> OutputError:
    """The one-line refusal of a symbolic link ``path`` inside the folder ``root``."""
    try:
        where = f" (to {os.readlink(path)!r})"
    except OSError:
        where = ""
    return OutputError(
        f"cannot write into {str(path)!r}: it is a symbolic link{where}; ltlsafe writes "
        f"only real files and folders inside {str(root)!r}: remove the link, or put the "
        f"real folder in its place"
    )


def write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` atomically (UTF-8)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_json(path: str | os.PathLike[str], obj: Any) -> None:
    """Write ``obj`` as indented JSON atomically; non-finite floats are written as strings.

    JSON has no infinity; ``float('inf')`` becomes ``"inf"`` so files stay standard JSON.
    """
    write_text(path, json.dumps(json_safe(obj), indent=2, sort_keys=False) + "\n")


# The one inf/nan codec: ``json_safe`` writes non-finite floats as strings, ``json_restore``
# (and ``json_number`` for one value) reads them back; every reader of the files uses these.
_NON_FINITE = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}


def json_safe(obj: Any) -> Any:
    """``obj`` with non-finite floats as ``"inf"``/``"-inf"``/``"nan"`` and numpy scalars as Python."""
    if isinstance(obj, float):
        if obj != obj:
            return "nan"
        if obj in (float("inf"), float("-inf")):
            return "inf" if obj > 0 else "-inf"
        return obj
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "item") and callable(obj.item):  # numpy scalars
        return json_safe(obj.item())
    return obj


def json_number(value: Any) -> Any:
    """A value read from JSON with ``"inf"``/``"-inf"``/``"nan"`` turned back into floats."""
    if isinstance(value, str):
        return _NON_FINITE.get(value, value)
    return value


def json_restore(obj: Any) -> Any:
    """The inverse of :func:`json_safe` on a parsed JSON document (recursively)."""
    if isinstance(obj, dict):
        return {k: json_restore(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [json_restore(v) for v in obj]
    return json_number(obj)
