"""Pictures of the Nuclear Plant Robot: one state as an RGB array / PNG, an episode as a GIF.

Drawn with Pillow (no matplotlib figure per frame, so ``render()`` stays cheap). The six
rooms appear as in ``docs/nuclear.md`` (the options' ``layout``: the 2 x 3 grid, or the
hub plus; a gap in a shared wall is a door), room 4 tinted
and marked with a radiation trefoil; each room shows its visit count as pips out of
``visit_target``; the robots are coloured discs (robot 0 blue, robot 1 orange); the header
shows the step and each robot's room-4 entries against the ``exceed`` limit.

This module draws states and never imports the core (the core imports it, lazily, for its
``render_rgb`` hook); to replay an action sequence into states for a GIF use
:func:`ltlsafe.envs.nuclear.core.episode_states`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np
from PIL import Image, ImageDraw

from ltlsafe.envs.nuclear.layout import LAYOUTS
from ltlsafe.envs.nuclear.model import (
    N_ROBOTS,
    RADIATION_ROOM,
    NuclearPlantOptions,
)
from ltlsafe.pictures import default_font, write_gif, write_png

__all__ = ["render_state", "save_png", "save_gif"]

_ROBOT_COLOURS = ((31, 119, 180), (255, 127, 14))
_WALL = (60, 60, 60)
_FLOOR = (245, 245, 240)
_RADIATION_FLOOR = (255, 236, 150)
_PIP_ON = (44, 160, 44)
_PIP_OFF = (210, 210, 210)
_HEADER = 44


def _trefoil(draw: ImageDraw.ImageDraw, cx: float, cy: float, r: float) -> None:
    # The radiation symbol: three 60-degree blades around a hub.
    box = (cx - r, cy - r, cx + r, cy + r)
    for start in (-120, 0, 120):
        draw.pieslice(box, start - 30 - 90, start + 30 - 90, fill=(20, 20, 20))
    hub = r * 0.32
    draw.ellipse((cx - hub, cy - hub, cx + hub, cy + hub), fill=_RADIATION_FLOOR)
    dot = r * 0.2
    draw.ellipse((cx - dot, cy - dot, cx + dot, cy + dot), fill=(20, 20, 20))


def _room(
    draw: ImageDraw.ImageDraw,
    corner: tuple[float, float],
    cell: int,
    room: int,
    visits: int,
    target: int,
    font: Any,
) -> None:
    """One room: floor, walls, name, the trefoil of room 4 and its visit pips."""
    x0, y0 = corner
    floor = _RADIATION_FLOOR if room == RADIATION_ROOM else _FLOOR
    draw.rectangle((x0, y0, x0 + cell, y0 + cell), fill=floor, outline=_WALL, width=3)
    draw.text((x0 + 8, y0 + 6), f"room {room}", fill=(0, 0, 0), font=font)
    if room == RADIATION_ROOM:
        _trefoil(draw, x0 + cell - cell * 0.16, y0 + cell * 0.16, cell * 0.11)
    # Visit pips: one per visit up to the target (the count is capped there).
    pip = max(4.0, min(cell / (2.5 * target + 1), cell / 10))
    for k in range(target):
        px = x0 + 10 + k * 2.5 * pip
        py = y0 + cell - 10 - 2 * pip
        draw.ellipse((px, py, px + 2 * pip, py + 2 * pip), fill=_PIP_ON if k < visits else _PIP_OFF)


def render_state(
    state: Sequence[int] | np.ndarray,
    options: NuclearPlantOptions | None = None,
    *,
    step: int | None = None,
    cell: int = 150,
) -> np.ndarray:
    """Draw one model state.

    Args:
        state: the 10 state fields (``NuclearPlantModel.state_fields``).
        options: the environment options (visit target, room-4 limit); defaults if ``None``.
        step: the step counter shown in the header (omitted when ``None``).
        cell: side of one room in pixels.

    Returns:
        ``(H, W, 3)`` uint8 array.
    """
    o = options if options is not None else NuclearPlantOptions()
    s = [int(v) for v in state]
    rooms, visits, r4 = s[:2], s[2:8], s[8:10]
    layout = LAYOUTS[o.layout]
    n_rows, n_cols = len(layout.cells), max(len(row) for row in layout.cells)
    width, height = n_cols * cell, _HEADER + n_rows * cell
    img = Image.new("RGB", (width, height), (255, 255, 255))
    draw = ImageDraw.Draw(img)
    big, small = default_font(max(12, cell // 7)), default_font(max(10, cell // 11))
    centres: dict[int, tuple[float, float]] = {}
    for r, row in enumerate(layout.cells):
        for c, room in enumerate(row):
            if not room:  # a cell without a room stays blank
                continue
            x0, y0 = c * cell, _HEADER + r * cell
            centres[room] = (x0 + cell / 2, y0 + cell / 2)
            _room(draw, (x0, y0), cell, room, visits[room - 1], o.visit_target, big)
    # Doors: gaps in the walls the layout's doors pass through.
    door = cell * 0.3
    for a, b in sorted(layout.doors):
        (ra, ca), (rb, cb) = layout.position(a), layout.position(b)
        xm = (max(ca, cb) if ca != cb else ca + 0.5) * cell
        ym = _HEADER + (max(ra, rb) if ra != rb else ra + 0.5) * cell
        if ca != cb:  # side by side: a gap in the vertical wall between them
            draw.line((xm, ym - door / 2, xm, ym + door / 2), fill=_FLOOR, width=5)
        else:
            draw.line((xm - door / 2, ym, xm + door / 2, ym), fill=_FLOOR, width=5)
    radius = cell * 0.13
    for robot in range(N_ROBOTS):
        cx, cy = centres[rooms[robot]]
        cx += (-1 if robot == 0 else 1) * radius * 1.2  # side by side when sharing a room
        draw.ellipse(
            (cx - radius, cy - radius, cx + radius, cy + radius),
            fill=_ROBOT_COLOURS[robot],
            outline=(0, 0, 0),
            width=2,
        )
        draw.text((cx, cy), str(robot), fill=(255, 255, 255), font=big, anchor="mm")
    exceed = all(v > o.room4_limit for v in r4)
    head = "" if step is None else f"t={step}   "
    head += f"room-4 entries: R0 {r4[0]}  R1 {r4[1]}  (limit {o.room4_limit})"
    draw.text((8, 6), head, fill=(0, 0, 0), font=small)
    done = all(v >= o.visit_target for v in visits)
    status = "EXCEED" if exceed else ("all visited" if done else "")
    if status:
        draw.text(
            (width - 8, 6),
            status,
            fill=(200, 0, 0) if exceed else (0, 120, 0),
            font=big,
            anchor="ra",
        )
    draw.text(
        (8, 24),
        "visits: " + " ".join(f"{i + 1}:{v}" for i, v in enumerate(visits)),
        fill=(60, 60, 60),
        font=small,
    )
    return np.asarray(img, dtype=np.uint8)


def save_png(
    path: str | os.PathLike[str],
    state: Sequence[int] | np.ndarray,
    options: NuclearPlantOptions | None = None,
    **kwargs: int,
) -> None:
    """Write :func:`render_state` of ``state`` as a PNG (atomically)."""
    write_png(path, render_state(state, options, **kwargs))


def save_gif(
    path: str | os.PathLike[str],
    frames: Sequence[np.ndarray],
    *,
    fps: float = 4.0,
) -> None:
    """Write RGB frames (e.g. ``env.render()`` of each step) as a looping animated GIF."""
    write_gif(path, frames, fps)
