"""``ltlsafe optimal``: exit status, the JSON shape and one-line errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import yaml

from ltlsafe.cli import main
from ltlsafe.verify.optimal import compute_optimal, format_report, load_config

SMALL = ["--set", "env_options.visit_target=1", "--set", "env_options.room4_limit=1"]


def _write(path: Path, data: object) -> Path:
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture
def config(tmp_path: Path) -> Path:
    return _write(tmp_path / "train.yaml", {"env": "nuclear", "env_options": {"layout": "hub"}})


def test_json_has_exactly_the_two_rows(config: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["optimal", "--config", str(config), *SMALL, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert list(out) == ["unconstrained", "safe"]
    for row in out.values():
        assert list(row) == ["steps", "battery", "radiation", "p_violation"]
        assert all(isinstance(v, float) and math.isfinite(v) for v in row.values())
    assert out["safe"]["p_violation"] == 0.0
    assert out["unconstrained"]["p_violation"] > 0.0  # the hub: the optimum risks exceed


def test_text_output_and_a_sweep_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    sweep = _write(
        tmp_path / "sweep.yaml",
        {
            "experiment": "x",
            "base": {"env": "nuclear", "env_options": {"visit_target": 1}},
            "grid": [{"product": {"mode": ["none", "penalty"]}}],
        },
    )
    assert main(["optimal", "--config", str(sweep), "--set", "gamma=0.9"]) == 0
    text = capsys.readouterr().out
    assert "gamma 0.9" in text and "unconstrained" in text and "safe" in text


def test_spec_option_replaces_the_configs(config: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # "G !in_room4": never enter room 4, whose visits the task needs. Staying put is safe,
    # so a safe policy exists, but it never completes: infinite expected steps ("inf").
    args = ["optimal", "--config", str(config), *SMALL, "--spec", "G !in_room4", "--json"]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["safe"]["steps"] == "inf" and out["safe"]["p_violation"] == 0.0
    assert out["unconstrained"]["p_violation"] == pytest.approx(1.0)


def test_no_safe_policy_is_said(config: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Robot 0 starts in room 4: leaving it fails with probability 0.1, so "G !in_room4"
    # is violated with positive probability whatever the robots do.
    starts = ["--set", "env_options.start_rooms=[4, 3]", "--spec", "G !in_room4"]
    assert main(["optimal", "--config", str(config), *SMALL, *starts, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["safe"] is None
    report = compute_optimal(load_config(config, [*SMALL[1::2], starts[1]], "G !in_room4"))
    assert report.safe is None
    assert "no policy avoids a violation with probability 1" in format_report(report)


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["--set", "env_options.layout=maze"], "'layout'"),
        (["--set", "gamma=1"], "gamma"),
        (["--set", "env=serving"], "model"),
        (["--set", "env=nowhere"], "env"),
        (["--spec", "G !nothing"], "spec"),
        (["--set", "no_such_key=1"], "no_such_key"),
    ],
)
def test_bad_input_is_one_line_exit_2(
    config: Path, args: list[str], field: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["optimal", "--config", str(config), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ltlsafe optimal: error:") and "\n" not in err
    assert field in err


def test_spec_syntax_error_names_the_spec(config: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["optimal", "--config", str(config), "--spec", "G (("]) == 2
    first, *caret = capsys.readouterr().err.strip().splitlines()
    assert first.startswith("ltlsafe optimal: error: spec:")
    assert len(caret) == 2  # the project's syntax errors show the formula and a caret


def test_missing_or_bad_config_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["optimal", "--config", str(tmp_path / "none.yaml")]) == 2
    assert "cannot read" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("base: [1, 2]\n")
    assert main(["optimal", "--config", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert "base" in err and "\n" not in err
    bad.write_text("env: [\n")
    assert main(["optimal", "--config", str(bad)]) == 2
    assert "\n" not in capsys.readouterr().err.strip()
