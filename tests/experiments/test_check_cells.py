"""A sweep checks what its cells read after training before any cell trains, and a name the
environment's profile declares (Serving Robots' ``cells5``) is a valid abstraction there."""

from __future__ import annotations

import pytest

from ltlsafe.config import TrainConfig
from ltlsafe.errors import ConfigError
from ltlsafe.experiments.cell import check_cells
from ltlsafe.experiments.grid import load_sweep

CONFIGS = "configs"


@pytest.mark.parametrize("name", ["serving", "nuclear"])
def test_the_shipped_sweeps_pass_their_own_checks(name: str) -> None:
    for quick in (True, False):
        check_cells(load_sweep(f"{CONFIGS}/{name}.yaml", quick=quick).cells)


def test_a_profile_name_is_an_abstraction_and_a_typo_is_refused() -> None:
    TrainConfig.from_dict({"env": "serving", "abstraction": "cells5"}).check_environment()
    with pytest.raises(ConfigError, match="abstraction"):
        TrainConfig.from_dict({"env": "serving", "abstraction": "cells55"}).check_environment()
