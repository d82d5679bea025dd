"""Plant layouts: where the six rooms are and which neighbouring rooms share a door.

A layout places the rooms 1..6 on a small grid of cells (``0`` is a cell without a room)
and lists its doors, each between two rooms in neighbouring cells. The moves keep their
meaning in every layout (``1`` up, ``2`` down, ``3`` left, ``4`` right): a move towards a
neighbouring room through a door enters it; a move towards a wall, an empty cell or the
edge of the grid leaves the robot where it is (exactly like *stay*).

* ``grid`` (the default; the paper's plant): a 2 x 3 grid, a door between every pair of
  neighbours. Room 4, bottom left, is a corner room that a patrol can leave out of its way.
* ``hub``: room 4 is the hub of a 3 x 3 plus. Rooms 1 (above), 2 (left) and 3 (right) are
  dead ends whose only door leads into room 4; room 5 (below) leads on to room 6. Every
  trip between two dead ends, or between a dead end and the 5-6 wing, crosses room 4, so
  sharing the patrol between both robots sends both through room 4 again and again (the
  Nuclear variant where the safety requirement ``G !exceed`` costs; docs/nuclear.md).

::

    grid                      hub
    +---+---+---+                 +---+
    | 1 = 2 = 3 |                 | 1 |
    +-||+-||+-||+             +---+-||+---+
    | 4 = 5 = 6 |             | 2 = 4 = 3 |
    +---+---+---+             +---+-||+---+
                                  | 5 = 6 |
                                  +---+---+
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["LAYOUTS", "Layout", "N_ACTIONS", "N_ROOMS", "MOVES"]

N_ROOMS = 6
N_ACTIONS = 5
#: (row, column) offset of each action: stay, up, down, left, right.
MOVES = ((0, 0), (-1, 0), (1, 0), (0, -1), (0, 1))


@dataclass(frozen=True)
class Layout:
    """One plant layout.

    Attributes:
        name: the value of the ``layout`` option.
        cells: rows of room numbers (1..6, each once); ``0`` is a cell without a room.
        doors: pairs ``(a, b)``, ``a < b``, of rooms in neighbouring cells joined by a door.
    """

    name: str
    cells: tuple[tuple[int, ...], ...]
    doors: frozenset[tuple[int, int]]

    def __post_init__(self) -> None:
        rooms = sorted(r for row in self.cells for r in row if r)
        if rooms != list(range(1, N_ROOMS + 1)):
            raise ValueError(f"layout {self.name!r}: cells must hold rooms 1..6 once each")
        for a, b in self.doors:
            if not a < b or self.neighbour_pair(a, b) is None:
                raise ValueError(f"layout {self.name!r}: door {a}-{b} joins no neighbours")

    def position(self, room: int) -> tuple[int, int]:
        """``(row, column)`` of ``room``."""
        for r, row in enumerate(self.cells):
            if room in row:
                return r, row.index(room)
        raise KeyError(room)

    def neighbour_pair(self, a: int, b: int) -> tuple[int, int] | None:
        """The ``(drow, dcol)`` from room ``a`` to room ``b`` if their cells touch, else None."""
        (ra, ca), (rb, cb) = self.position(a), self.position(b)
        step = (rb - ra, cb - ca)
        return step if step in MOVES[1:] else None

    def has_door(self, a: int, b: int) -> bool:
        """Whether rooms ``a`` and ``b`` share a door."""
        return (min(a, b), max(a, b)) in self.doors

    def next_room_table(self) -> np.ndarray:
        """``(7, 5)`` int64: ``table[room, action]`` is where the move leads (row 0 unused)."""
        table = np.zeros((N_ROOMS + 1, N_ACTIONS), dtype=np.int64)
        n_rows = len(self.cells)
        for room in range(1, N_ROOMS + 1):
            r, c = self.position(room)
            for a, (dr, dc) in enumerate(MOVES):
                rr, cc = r + dr, c + dc
                inside = 0 <= rr < n_rows and 0 <= cc < len(self.cells[rr])
                other = self.cells[rr][cc] if inside else 0
                table[room, a] = other if other and self.has_door(room, other) else room
        return table


def _all_doors(cells: tuple[tuple[int, ...], ...]) -> frozenset[tuple[int, int]]:
    doors = set()
    for r, row in enumerate(cells):
        for c, room in enumerate(row):
            for rr, cc in ((r + 1, c), (r, c + 1)):
                if rr < len(cells) and cc < len(cells[rr]) and room and cells[rr][cc]:
                    doors.add((min(room, cells[rr][cc]), max(room, cells[rr][cc])))
    return frozenset(doors)


_GRID_CELLS = ((1, 2, 3), (4, 5, 6))

#: Every layout by name; the option ``layout`` must be one of these.
LAYOUTS: dict[str, Layout] = {
    "grid": Layout("grid", _GRID_CELLS, _all_doors(_GRID_CELLS)),
    "hub": Layout(
        "hub",
        ((0, 2, 0), (5, 4, 6), (0, 1, 3)),
        frozenset({(2, 4), (4, 5), (4, 6), (1, 4), (1, 3)}),
    ),
}
