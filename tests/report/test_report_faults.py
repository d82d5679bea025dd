"""``ltlsafe report`` on uneven grids and bad selection options: a report, or exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
import yaml

from ltlsafe.cli import main
from ltlsafe.config import TrainConfig
from ltlsafe.experiments.grid import expand
from ltlsafe.experiments.sweep import run_sweep

FAKE = "ltlsafe.experiments.fake:fake_cell"
# The sweep: block a sets learning_rate, block b does not.
UNEVEN = {
    "experiment": "serving",
    "seeds": [0],
    "evaluate": {"episodes": 8},
    "grid": [
        {
            "name": "a",
            "product": {
                "total_timesteps": [1024, 2048],
                "mode": ["none", "penalty"],
                "learning_rate": [0.001],
            },
        },
        {"name": "b", "product": {"total_timesteps": [1024], "mode": ["shield"]}},
    ],
}


def test_a_block_without_learning_rate_still_gets_a_report(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = tmp_path / "m.yaml"
    config.write_text(yaml.safe_dump(UNEVEN))
    out = tmp_path / "X"
    args = ["sweep", str(config), "--out", str(out), "--cell", FAKE, "--no-display", "--report"]
    assert main(args) == 0
    assert "Traceback" not in capsys.readouterr().err
    for name in ("report.html", "claims.json", "best.json", "tables.md"):
        assert (out / name).is_file(), name
    table = pd.read_csv(out / "results.csv").set_index("run_id")
    # The shield run trained with the default learning rate, and results.csv says so.
    assert table.loc["shield_ts1024_s0", "learning_rate"] == TrainConfig().learning_rate
    assert table["learning_rate"].notna().all()
    claims = json.loads((out / "claims.json").read_text())
    assert claims and all(c["status"] for c in claims)


@pytest.fixture(scope="module")
def sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sweep")
    run_sweep(expand(UNEVEN), out, cell_fn=FAKE, workers=1, display=False)
    return out


@pytest.mark.parametrize(
    ("option", "message"),
    [
        (["--safety-metric", "bogus"], "select.safety_metric 'bogus' is not a quantity"),
        (["--min-completion", "2"], "select.min_completion must be a completion rate in [0, 1]"),
        (["--min-completion", "-0.5"], "select.min_completion must be a completion rate"),
        (["--threshold", "nan"], "select.threshold must be a number (or inf), got nan"),
    ],
)
def test_bad_selection_options_are_exit_2(
    sweep: Path, capsys: pytest.CaptureFixture[str], option: list[str], message: str
) -> None:
    assert main(["report", str(sweep), "--no-media", *option]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1 and message in err


def test_good_selection_options_still_work(sweep: Path) -> None:
    args = ["report", str(sweep), "--no-media", "--safety-metric", "steps", "--threshold", "inf"]
    assert main([*args, "--min-completion", "0.2"]) == 0
    best = json.loads((sweep / "best.json").read_text())
    assert best["safety_metric"] == "steps" and best["best"] is not None
