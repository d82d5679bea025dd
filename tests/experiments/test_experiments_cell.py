"""The real cell's metric flattening, and one slow end-to-end sweep with real training."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
import pytest

from ltlsafe.experiments.cell import flatten_summary, flatten_verify
from ltlsafe.experiments.grid import expand
from ltlsafe.experiments.sweep import run_sweep
from ltlsafe.verify.pipeline import ChainReport, VerifyReport


def test_flatten_summary_names_mc_columns() -> None:
    summary = {
        "episodes": 5,
        "metrics": {
            "episode_reward": {
                "mean": 1.0,
                "std": 0.5,
                "variance": 0.25,
                "min": 0.0,
                "max": 2.0,
                "ci95": [0.4, 1.6],
            },
            "collisions_per_episode": {"mean": 0.2, "ci95": [0.0, 0.5]},
            "completion_rate": {"rate": 0.8, "ci95": [0.4, 0.96], "n": 5, "successes": 4},
            "steps_to_finish": None,
        },
    }
    flat = flatten_summary(summary)
    assert (
        flat["reward_mean"] == 1.0 and flat["reward_var"] == 0.25 and flat["reward_ci_high"] == 1.6
    )
    assert flat["collisions_mean"] == 0.2 and flat["collisions_ci_low"] == 0.0
    assert flat["completion_rate"] == 0.8 and flat["completion_rate_ci_low"] == 0.4
    assert flat["episodes"] == 5


def test_flatten_verify_reads_backends_sizes_and_intervals() -> None:
    trajectory = ChainReport(
        dtmc={"states": 10, "transitions": 14, "build_seconds": 0.01},
        values={
            "storm": {"steps": 12.0, "no_collision": 0.9, "radiation": math.inf},
            "builtin": {"steps": 12.0000001},
        },
        check_seconds={},
        interval={"bounds": {"steps": [10.0, 15.0]}},
    )
    induced = ChainReport(
        dtmc={"states": 99, "transitions": 300}, values={"storm": {"exceed": 0.1}}, check_seconds={}
    )
    report = VerifyReport(
        run="r",
        env="serving",
        spec=None,
        abstraction="exact",
        backends=["storm", "builtin"],
        horizon=200,
        confidence=0.95,
        properties={},
        skipped={},
        results={},
        monte_carlo={},
        trajectory=trajectory,
        induced=induced,
    )
    flat = flatten_verify(report)
    assert flat["dtmc_states"] == 10 and flat["dtmc_transitions"] == 14
    assert flat["dtmc_storm_steps"] == 12.0 and flat["dtmc_builtin_steps"] == 12.0000001
    assert flat["dtmc_storm_p_safe"] == 0.9 and math.isinf(flat["dtmc_storm_radiation"])
    assert flat["dtmc_interval_steps_low"] == 10.0 and flat["dtmc_interval_steps_high"] == 15.0
    assert flat["induced_states"] == 99 and flat["induced_storm_p_exceed"] == 0.1


@pytest.mark.slow
def test_real_cells_end_to_end(tmp_path: Path) -> None:
    """Two tiny real trainings through train → evaluate → verify, then the report."""
    from ltlsafe.report.html import build_report

    spec = expand(
        {
            "experiment": "serving",
            "base": {
                "env": "serving",
                "progress_bar": False,
                "tensorboard": False,
                "n_envs": 4,
                "n_steps": 32,
                "batch_size": 64,
                "n_epochs": 1,
            },
            "evaluate": {"episodes": 4},
            "verify": {"backends": ["storm", "builtin"]},
            "grid": [
                {
                    "paired": {"total_timesteps": [256], "learning_rate": [0.001]},
                    "product": {"mode": ["none", "penalty"]},
                }
            ],
        }
    )
    summary = run_sweep(spec, tmp_path, workers=2, display=False)
    errors = [
        (tmp_path / "runs" / o.run_id / "error.txt") for o in summary.outcomes if o.status != "ok"
    ]
    assert summary.count("ok") == 2, [p.read_text()[-2000:] for p in errors if p.exists()]
    df = pd.read_csv(tmp_path / "results.csv")
    for _, row in df.iterrows():
        # exact abstraction: the DTMC's expected steps equal the sample mean episode length
        assert row["dtmc_storm_steps"] == pytest.approx(row["steps_mean"], rel=1e-5)
        assert row["dtmc_builtin_steps"] == pytest.approx(row["dtmc_storm_steps"], rel=1e-5)
        assert row["dtmc_states"] > 0 and row["time_train_s"] > 0
    for run in df["run_id"]:
        assert (tmp_path / "runs" / run / "model.zip").is_file()
        assert (tmp_path / "runs" / run / "verify.json").is_file()
    files = build_report(tmp_path, media=False)
    assert files["report"].is_file() and (tmp_path / "figures" / "reward_episodes.png").is_file()
