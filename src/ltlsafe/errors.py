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
