"""``verify --validate N``: candidate abstractions scored on fresh episodes of the policy.

Runs on real Serving Robots episodes (random policy, short horizon) so that the exact
chain restates the sample, as it does for trained policies on continuous observations.
"""

from __future__ import annotations

import json
import math

import pytest

from ltlsafe.cli import main
from ltlsafe.rundir import RunDir, read_json_object
from ltlsafe.train import TrainConfig
from ltlsafe.train.evaluate import evaluate, write_baseline_config
from ltlsafe.verify.pipeline import verify_run
from ltlsafe.verify.sampling.validation import COVER_TOLERANCE, GENERIC_CANDIDATES, TIE_TOLERANCE

FRESH = 150


@pytest.fixture(scope="module")
def serving_random(tmp_path_factory):
    config = TrainConfig.from_dict({"env": "serving", "env_options": {"max_steps": 40}})
    run = write_baseline_config(config, tmp_path_factory.mktemp("val") / "run")
    evaluate(run, episodes=60, deterministic=False, seed=2, policy="random")
    report = verify_run(
        run,
        backends=("builtin",),
        intervals=False,
        policy="random",
        validate=FRESH,
        validate_seed=777,
    )
    return run, report


def test_validation_block_shape_and_rule(serving_random):
    _, report = serving_random
    block = report.validation
    assert block is not None and block["episodes"] == FRESH and block["seed"] == 777
    assert set(block["chains"]) == {*GENERIC_CANDIDATES, "cells1", "cells2", "cells5"}
    for name, rows in block["abstractions"].items():
        assert set(rows) == set(block["observed"]), name
        for prop, row in rows.items():
            assert set(row) == {"predicted", "observed", "ci_low", "ci_high", "covered"}
            slack = COVER_TOLERANCE * max(1.0, abs(row["observed"]))
            inside = row["ci_low"] - slack <= row["predicted"] <= row["ci_high"] + slack
            assert row["covered"] == inside
            assert row["observed"] == block["observed"][prop]["value"]
    # The best is the lowest score among the chains that do not restate the sample.
    chains = block["chains"]
    usable = {k: c["score"] for k, c in chains.items() if c["visited_once_fraction"] < 0.5}
    assert block["best"] in usable
    low = min(usable.values())
    assert sorted(block["tied"]) == sorted(k for k, v in usable.items() if v <= low + TIE_TOLERANCE)
    # Ties go to the finer chain.
    assert chains[block["best"]]["states"] == max(chains[k]["states"] for k in block["tied"])
    assert block["chains"]["exact"]["restates_sample"]  # continuous observations
    assert "exact" not in usable


def test_flow_conservation_every_chain_predicts_the_sample_totals(serving_random):
    # Expected totals of any count-based chain are the evaluation sample's means; only
    # probabilities (here the bounded ones) differ between abstractions.
    _, report = serving_random
    sample = report.results["steps"]["mc"]["value"]
    for rows in report.validation["abstractions"].values():
        assert rows["steps"]["predicted"] == pytest.approx(sample, rel=1e-9)


def test_observed_values_are_an_evaluation_with_the_same_seed(serving_random, tmp_path):
    # One batch of fresh episodes of a random policy from seed s is `evaluate --seed s`.
    run, report = serving_random
    other = write_baseline_config(
        TrainConfig.from_dict({"env": "serving", "env_options": {"max_steps": 40}}),
        tmp_path / "again",
    )
    summary = evaluate(other, episodes=FRESH, deterministic=False, seed=777, policy="random")
    observed = report.validation["observed"]
    assert observed["steps"]["value"] == pytest.approx(summary["metrics"]["steps"]["mean"])
    assert observed["collisions"]["value"] == pytest.approx(
        summary["metrics"]["collisions_per_episode"]["mean"]
    )


def test_degeneracy_is_recorded_and_named_abstractions_work(serving_random, capsys):
    run, report = serving_random
    dtmc = report.trajectory.dtmc
    assert dtmc["recorded_steps"] == dtmc["steps"]
    assert dtmc["visited_once_fraction"] == pytest.approx(
        dtmc["visited_once"] / (dtmc["states"] - dtmc["end_states"])
    )
    assert dtmc["restates_sample"] is True
    assert main(["verify", str(run), "--policy", "random", "--abstraction", "cells2",
                 "--backend", "builtin", "--no-intervals"]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "trajectory DTMC (cells2)" in out
    saved = read_json_object(RunDir(run, "random").verify)
    assert saved["abstraction"] == "cells2"
    assert saved["trajectory"]["dtmc"]["abstraction"].startswith("grid:2@0-5:obs+")
    assert saved["validation"] is None and saved["smc"] is None
    assert saved["solvers"]["builtin"]["precision"] == 1e-12


def test_validation_is_reproducible_and_written(serving_random):
    run, report = serving_random
    again = verify_run(
        run,
        backends=("builtin",),
        intervals=False,
        policy="random",
        validate=FRESH,
        validate_seed=777,
        write=False,
    )
    a = json.dumps(report.validation["abstractions"], sort_keys=True)
    b = json.dumps(again.validation["abstractions"], sort_keys=True)
    assert a == b
    for chain in report.validation["chains"].values():
        assert math.isfinite(chain["score"])


def test_an_unknown_abstraction_lists_the_environments_names(serving_random, capsys):
    run, _ = serving_random
    args = ["verify", str(run), "--policy", "random", "--abstraction", "cells9"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "unknown abstraction 'cells9'" in err and "cells1, cells2, cells5" in err
    assert len(err.splitlines()) == 1


def _block(predictions: dict[str, dict[str, float]]) -> dict:
    observed = {
        p: {"value": 0.5, "low": 0.4, "high": 0.6} for p in next(iter(predictions.values()))
    }
    rows = {
        name: {p: {"predicted": v, "covered": True} for p, v in preds.items()}
        for name, preds in predictions.items()
    }
    chains = {
        name: {"states": 3, "visited_once_fraction": 0.0, "score": 0.1, "covered": len(p)}
        for name, p in predictions.items()
    }
    return {"episodes": 10, "seed": 1, "backend": "builtin", "observed": observed,
            "chains": chains, "abstractions": rows, "best": "a", "rule": "r"}  # fmt: skip


def test_the_summary_says_when_every_abstraction_predicts_alike():
    from ltlsafe.verify.summary import format_validation

    alike = _block({"a": {"steps": 7.0, "spec": 0.83}, "b": {"steps": 7.0, "spec": 0.83}})
    assert any("every abstraction predicts the same" in line for line in format_validation(alike))
    differ = _block({"a": {"steps": 7.0, "spec": 0.83}, "b": {"steps": 7.0, "spec": 0.8}})
    assert not any("predicts the same" in line for line in format_validation(differ))
