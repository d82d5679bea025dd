"""Table 1 keeps failing apart from being slow; reference policies show what the env allows."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from ltlsafe.experiments.grid import expand
from ltlsafe.experiments.references import write_references
from ltlsafe.report.tables import build_tables


def _df() -> pd.DataFrame:
    rows = []
    for mode, done, finish, steps in (("penalty", 0.5, 30.0, 115.0), ("none", 1.0, 40.0, 40.0)):
        rows.append(
            {
                "run_id": mode,
                "status": "ok",
                "mode": mode,
                "total_timesteps": 80_000,
                "learning_rate": 0.0006,
                "seed": 0,
                "completion_rate": done,
                "completion_rate_ci_low": done - 0.1,
                "completion_rate_ci_high": min(done + 0.1, 1.0),
                "steps_to_finish_mean": finish,
                "steps_to_finish_ci_low": finish - 2,
                "steps_to_finish_ci_high": finish + 2,
                "dtmc_storm_steps": steps,
                "steps_mean": steps,
                "collisions_mean": 0.1,
                "reward_mean": 7.0,
            }
        )
    return pd.DataFrame(rows)


def test_table1_separates_completion_steps_to_finish_and_dtmc_steps() -> None:
    table1 = build_tables(_df(), "serving")[0]
    assert table1.key == "table1"
    assert table1.header[1:5] == [
        "Completed (with)",
        "Steps to finish (with)",
        "95 % CI",
        "E[steps], DTMC (with)",
    ]
    row = table1.rows[0]
    # half the episodes failed: finishing takes 30 steps, the all-episode mean 115
    assert row[1] == "0.5" and row[2] == "30" and row[4] == "115"
    assert "completed episodes only" in table1.note


def test_reference_rows_from_a_real_sweep_spec(tmp_path: Path) -> None:
    spec = expand(
        {
            "experiment": "serving",
            "base": {"env": "serving", "env_options": {"max_steps": 60}},
            "evaluate": {"episodes": 6, "seed": 500},
            "seeds": [0, 1],
            "grid": [{"name": "g", "product": {"mode": ["none", "penalty"]}}],
        }
    )
    refs = write_references(spec.cells, tmp_path)
    assert refs is not None and (tmp_path / "references.json").is_file()
    assert set(refs["policies"]) == {"heuristic", "random"} and refs["evaluation_seeds"] == [500]
    heuristic, random = refs["policies"]["heuristic"], refs["policies"]["random"]
    assert heuristic["completion_rate"] == 1.0 > random["completion_rate"]
    assert refs["lower_bound"]["steps_to_finish"] <= heuristic["steps_to_finish_mean"]
    table = next(t for t in build_tables(_df(), "serving", refs) if t.key == "references")
    assert [r[0] for r in table.rows][:2] == ["heuristic", "random"]
    assert table.rows[-1][0].startswith("arrival lower bound")


def test_nuclear_references_include_the_exact_optima(tmp_path: Path) -> None:
    spec = expand(
        {
            "experiment": "nuclear",
            "base": {"env": "nuclear", "env_options": {"layout": "hub"}},
            "evaluate": {"episodes": 4, "seed": 7},
            "grid": [{"name": "g", "product": {"mode": ["penalty"]}}],
        }
    )
    refs = write_references(spec.cells, tmp_path)
    assert refs is not None and set(refs["policies"]) == {"random"}
    optimal = refs["optimal"]
    assert optimal["unconstrained"]["p_violation"] > 0.5 and optimal["safe"]["p_violation"] == 0
    assert optimal["safe"]["steps"] > 1.1 * optimal["unconstrained"]["steps"]
    table = next(t for t in build_tables(_df(), "nuclear", refs) if t.key == "references")
    labels = [r[0] for r in table.rows]
    assert labels == ["random", "exact optimum, no constraint", "exact optimal safe policy"]
    assert "P(violation) (exact)" in table.header and "Steps to finish" in table.header
