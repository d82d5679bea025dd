"""Plant layouts: the paper's grid (the default) and the hub variant (docs/nuclear.md)."""

from __future__ import annotations

import numpy as np
import pytest

from ltlsafe.envs.nuclear.core import NuclearPlantCore
from ltlsafe.envs.nuclear.layout import LAYOUTS, Layout
from ltlsafe.envs.nuclear.model import NEXT_ROOM, NuclearPlantModel, NuclearPlantOptions
from ltlsafe.envs.nuclear.render import render_state
from ltlsafe.errors import ConfigError

STAY, UP, DOWN, LEFT, RIGHT = range(5)
HUB_REACHABLE = 32_506  # documented in docs/nuclear.md


def _neighbours(table: np.ndarray) -> dict[int, list[int]]:
    return {r: sorted(set(table[r, 1:].tolist()) - {r}) for r in range(1, 7)}


def test_the_default_is_the_papers_grid() -> None:
    assert NuclearPlantOptions().layout == "grid"
    np.testing.assert_array_equal(NuclearPlantModel().next_room, NEXT_ROOM)
    np.testing.assert_array_equal(LAYOUTS["grid"].next_room_table(), NEXT_ROOM)


def test_hub_rooms_and_doors() -> None:
    table = NuclearPlantModel(layout="hub").next_room
    # Room 4 is the only way between the dead ends 2, 5, 6 and the start wing 1-3.
    assert _neighbours(table) == {1: [3, 4], 2: [4], 3: [1], 4: [1, 2, 5, 6], 5: [4], 6: [4]}
    assert table[4].tolist() == [4, 2, 1, 5, 6]  # stay, up, down, left, right
    assert table[1].tolist() == [1, 4, 1, 1, 3]
    assert table[3, UP] == 3  # room 6 is above room 3, but there is no door


def test_hub_step_through_the_core() -> None:
    core = NuclearPlantCore(1, layout="hub", move_failure_prob=0.0)
    core.reset(seed=0)
    assert core.state(0)[:2] == (1, 3)  # the default start rooms: the wing behind the hub
    _, _, _, _, labels, extras = core.step(np.array([[UP, UP]]))  # 1 -> 4; 3 bumps a wall
    assert core.state(0)[:2] == (4, 3)
    assert labels["in_room4"][0] and extras["battery_used"][0] == 1.0
    core.step(np.array([[LEFT, LEFT]]))  # 4 -> 5; 3 -> 1
    assert core.state(0)[:2] == (5, 1)
    assert core.state(0)[2:8] == (2, 0, 1, 1, 1, 0)  # visits of rooms 1..6


def test_hub_reachable_states() -> None:
    assert len(NuclearPlantModel(layout="hub").reachable()) == HUB_REACHABLE


def test_bad_layout_is_a_config_error_naming_it() -> None:
    with pytest.raises(ConfigError, match="'layout'.*grid.*hub"):
        NuclearPlantCore(1, layout="maze")
    with pytest.raises(ConfigError, match="'layout'"):
        NuclearPlantOptions.from_kwargs(layout=["hub"])


def test_layout_definitions_are_checked() -> None:
    with pytest.raises(ValueError, match="rooms 1..6"):
        Layout("x", ((1, 2, 3), (4, 5, 5)), frozenset())
    with pytest.raises(ValueError, match="door 1-6"):
        Layout("x", ((1, 2, 3), (4, 5, 6)), frozenset({(1, 6)}))


def test_hub_pictures_show_the_plus() -> None:
    options = NuclearPlantOptions(layout="hub")
    state = NuclearPlantModel(options).initial_states()[0][1]
    hub = render_state(state, options, cell=60)
    grid = render_state(state, NuclearPlantOptions(), cell=60)
    assert hub.shape[1] == grid.shape[1] and hub.shape[0] == grid.shape[0] + 60  # 3 rows
    header = hub.shape[0] - 3 * 60
    corner = hub[header + 5 : header + 55, 5:55]  # the empty top-left cell stays blank
    assert (corner == 255).all()
