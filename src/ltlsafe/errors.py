"""User-facing error types.

Every mistake a user can make (a malformed formula, an unknown label, a bad config value, an
invalid DTMC) raises a subclass of :class:`LtlsafeError` with a message that says what is
wrong and what would be right. The CLI prints these messages without a traceback and exits
with status 2; anything else escaping is a bug in ltlsafe.
"""

from __future__ import annotations


class LtlsafeError(Exception):
    """Base class of errors caused by user input (formula, trace, config, files)."""


class ConfigError(LtlsafeError, ValueError):
    """A configuration value or option is unknown or out of range; the message names it."""


class LabelError(LtlsafeError, KeyError):
    """A formula needs a label (atom or signal) that the trace or environment does not provide."""

    def __str__(self) -> str:  # KeyError would quote the message; show it as written.
        return str(self.args[0]) if self.args else ""


class ActionError(LtlsafeError, ValueError):
    """An action no environment can execute (NaN or infinite entries); the message names who
    produced it (the policy or a hook), the environment copy and the step."""


class OutputError(LtlsafeError, OSError):
    """A file or folder cannot be written (a full or read-only disk, a file where a folder
    should be); the message names the path.

    It is also an :class:`OSError`, so code that handles file-system errors keeps working.
    """

    def __str__(self) -> str:  # OSError would prefix "[Errno n]"; show the message as written
        return str(self.args[0]) if self.args else ""


def output_error(path: object, exc: OSError) -> OutputError:
    """The :class:`OutputError` for ``exc``, raised while writing ``path`` (one line).

    A file standing where a folder of ``path`` should be is named as such.
    """
    import errno
    import os

    target = str(path)
    reason = exc.strerror or str(exc) or type(exc).__name__
    if exc.errno == errno.ENAMETOOLONG:
        reason = _too_long(target)
    if exc.errno in (errno.ENOTDIR, errno.EEXIST):
        parent = os.path.dirname(target)
        while parent and not os.path.lexists(parent):
            parent = os.path.dirname(parent)
        if parent and not os.path.isdir(parent):
            reason = f"{parent!r} is a file, not a folder"
        elif os.path.isdir(target):
            reason = "it is a folder"
    error = OutputError(f"cannot write {target!r}: {reason}")
    error.errno = exc.errno
    return error


def path_error(exc: OSError) -> OutputError | None:
    """The :class:`OutputError` for an ``OSError`` no user could fix but by another path (a
    name too long for the file system), or ``None`` for any other error."""
    import errno

    if exc.errno != errno.ENAMETOOLONG:
        return None
    path = str(exc.filename) if exc.filename is not None else "the path"
    error = OutputError(f"cannot use {path!r}: {_too_long(path)}")
    error.errno = exc.errno
    return error


def _too_long(path: str) -> str:
    """Which part of ``path`` is too long, and the limits (bytes, as the kernel counts)."""
    import os

    name_max, path_max = 255, 4096  # Linux's; pathconf says for this file system
    folder = os.path.dirname(path) or "."
    while folder and not os.path.isdir(folder):
        folder = os.path.dirname(folder)
    try:
        name_max = os.pathconf(folder or ".", "PC_NAME_MAX")
        path_max = os.pathconf(folder or ".", "PC_PATH_MAX")
    except (OSError, ValueError):
        pass
    longest = max(path.split(os.sep), key=lambda part: len(os.fsencode(part)))
    size = len(os.fsencode(longest))
    if size > name_max:
        shown = longest if len(longest) <= 40 else f"{longest[:20]}…{longest[-10:]}"
        return (
            f"the name {shown!r} has {size} bytes, more than the {name_max} a file or folder "
            "name may have here; choose a shorter one"
        )
    return (
        f"the path has {len(os.fsencode(path))} bytes, more than the {path_max} allowed here; "
        "choose a shorter one"
    )
