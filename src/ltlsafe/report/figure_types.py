"""The record of one report figure, and drawing one without risking the rest of the report."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class Figure:
    """A figure file and its caption.

    Attributes:
        name: Short identifier.
        path: The file.
        title: Title for the report.
        caption: Two sentences: what it shows, what the data say.
        error: Why the figure could not be drawn (then ``path`` is empty), else ``""``.
    """

    name: str
    path: Path
    title: str
    caption: str
    error: str = ""


def guarded(name: str, draw: Any, *args: Any) -> list[Figure | None]:
    """What ``draw(*args)`` returns, as a list; if it raises, a :class:`Figure` that notes
    the failure (the report goes on without the picture) and a warning on stderr."""
    try:
        drawn = draw(*args)
    except Exception as exc:  # noqa: BLE001 - one figure must not take the report with it
        reason = f"{type(exc).__name__}: {' '.join(str(exc).split())[:300]}"
        warnings.warn(
            f"report: figure {name!r} could not be drawn ({reason}); the report notes it",
            FigureWarning,
            stacklevel=2,
        )
        return [Figure(name, Path(), name.replace("_", " ").capitalize(), "", error=reason)]
    return list(drawn) if isinstance(drawn, list) else [drawn]


class FigureWarning(UserWarning):
    """A figure of the report could not be drawn; the report says so in its place."""
