"""The continuous-control case study ships and runs: ``ltlsafe reproduce
halfcheetah_velocity --quick`` trains PPO and SAC in every mode, and its report sets our
arms beside the published table."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from ltlsafe.cli import main
from ltlsafe.experiments.grid import load_sweep
from ltlsafe.experiments.studies import config_path

ROOT = Path(__file__).resolve().parents[2]
MODES = ("none", "penalty", "lagrangian")


def test_the_study_file_sweeps_both_learners_in_every_mode_over_three_seeds() -> None:
    spec = load_sweep(config_path("halfcheetah_velocity"))
    arms = {(c.config()["algo"], c.config()["mode"]) for c in spec.cells}
    assert arms == {(a, m) for a in ("ppo", "sac") for m in ("none", "penalty", "lagrangian")}
    assert sorted({c.config()["seed"] for c in spec.cells}) == [0, 1, 2]
    assert {c.config()["cost_limit"] for c in spec.cells} == {25}
    quick = load_sweep(config_path("halfcheetah_velocity"), quick=True)
    assert len(quick.cells) == 6 and max(c.config()["total_timesteps"] for c in quick.cells) <= 4096


def test_reproduce_refuses_a_file_of_another_environment(tmp_path: Path) -> None:
    config = str(ROOT / "configs" / "serving.yaml")
    out = tmp_path / "o"
    assert main(["reproduce", "halfcheetah_velocity", "--config", config, "--out", str(out)]) == 2
    assert not out.exists()


@pytest.mark.slow
def test_the_quick_study_runs_end_to_end(tmp_path: Path) -> None:
    pytest.importorskip("mujoco")
    out = tmp_path / "cheetah"
    code = main(["reproduce", "halfcheetah_velocity", "--quick", "--out", str(out), "--no-display"])
    assert code == 0
    results = pd.read_csv(out / "results.csv")
    assert list(results["status"]) == ["ok"] * 6, results[["run_id", "status", "error"]]
    assert set(results["arm"]) == {f"{a} {m}" for a in ("ppo", "sac") for m in MODES}
    tables = (out / "tables.md").read_text()
    assert "Beside a published table" in tables and "PPOLag (OmniSafe)" in tables
    claims = json.loads((out / "claims.json").read_text())
    assert any("sac lagrangian" in c["claim"] and "sac none" in c["claim"] for c in claims)
