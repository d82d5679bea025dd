"""A report on a Discrete Gymnasium sweep draws its GIF with the model; a failing figure is a
note, never the end of the report."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from gymnasium import spaces

from ltlsafe.cli import main
from ltlsafe.report import figures
from ltlsafe.report.figure_types import FigureWarning
from ltlsafe.report.media import _env_action

SWEEP = {
    "experiment": "frozen",
    "base": {
        "env": "gym:FrozenLake-v1",
        "labelling": "ltlsafe.envs.examples.toy_text:frozen_lake",
        "spec": "G !hole",
        "policy": "MlpPolicy",
        "total_timesteps": 64,
        "n_envs": 2,
        "n_steps": 32,
        "batch_size": 32,
        "n_epochs": 1,
        "progress_bar": False,
        "tensorboard": False,
    },
    "evaluate": {"episodes": 4},
    "verify": {"backends": ["builtin"]},
    "grid": [{"product": {"mode": ["none"]}}],
}


@pytest.fixture(scope="module")
def sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("frozen")
    (root / "sweep.yaml").write_text(yaml.safe_dump(SWEEP))
    out = root / "out"
    assert main(["sweep", str(root / "sweep.yaml"), "--out", str(out), "--no-display"]) == 0
    return out


def test_the_gif_shows_the_selected_model_on_a_discrete_environment(sweep: Path) -> None:
    assert main(["report", str(sweep)]) == 0
    page = (sweep / "report.html").read_text()
    assert "One evaluation episode of the selected model" in page
    assert (sweep / "figures" / "episode.gif").stat().st_size > 0


def test_a_figure_that_raises_is_noted_and_the_report_goes_on(
    sweep: Path, monkeypatch: pytest.MonkeyPatch, capsys: Any
) -> None:
    def broken(*args: Any) -> None:
        raise RuntimeError("the plotting library fell over")

    monkeypatch.setattr(figures, "pareto", broken)
    with pytest.warns(FigureWarning, match="figure 'pareto' could not be drawn"):
        assert main(["report", str(sweep)]) == 0
    page = (sweep / "report.html").read_text()
    assert "This figure could not be drawn: RuntimeError: the plotting library fell over" in page
    assert "figures/learning_curves.png" in page  # the others are there
    assert "figure:pareto" not in capsys.readouterr().out


@pytest.mark.parametrize(
    ("space", "action", "expected"),
    [
        (spaces.Discrete(4), np.array([2]), 2),
        (spaces.Discrete(4), np.array(3), 3),
        (spaces.MultiDiscrete([3, 3]), np.array([[1, 2]]), np.array([1, 2])),
    ],
)
def test_actions_take_the_form_of_the_space(space: Any, action: Any, expected: Any) -> None:
    got = _env_action(action, space)
    assert type(got) is type(expected) and np.array_equal(got, expected)
    assert space.contains(got)
