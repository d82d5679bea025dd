"""The Nuclear Plant's optimal references (issue 11): where the constraint cannot matter, and
the hub variant the nuclear study runs on, where it does.

Both facts are computed here from the exact model (no stored numbers): on the paper's grid
every reward-optimal policy keeps ``G !exceed`` (so an unconstrained agent has nothing to
lose by being safe); on the hub layout every reward-optimal policy violates it with
probability >= 0.5, while the best safe policy needs >= 10 % more expected steps.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

import ltlsafe
from ltlsafe.verify.optimal import OptimalReport, compute_optimal, load_config, optimal_references

STUDY = Path(ltlsafe.__file__).parent / "configs" / "nuclear.yaml"


def _config(**changes: Any) -> Any:
    from ltlsafe.config import TrainConfig

    return TrainConfig.from_dict({"env": "nuclear", **changes})


@pytest.mark.parametrize("gamma", [0.95, 0.999])
def test_on_the_paper_layout_no_optimal_policy_violates(gamma: float) -> None:
    report = compute_optimal(_config(gamma=gamma))
    assert report.sizes["model_states"] == 56_221
    assert report.p_violation_range[1] <= 1e-12  # every reward-optimal policy, ties included
    assert report.unconstrained.p_violation <= 1e-12
    assert report.safe is not None
    # So the best safe policy is as good as the best policy.
    assert report.safe.discounted_return == pytest.approx(
        report.unconstrained.discounted_return, abs=1e-9
    )


@pytest.fixture(scope="module")
def study() -> OptimalReport:
    config = load_config(STUDY)  # a sweep file: its base block
    return compute_optimal(config)


def test_the_nuclear_study_runs_on_the_hub_variant(study: OptimalReport) -> None:
    assert study.env_options == {"layout": "hub"}
    assert study.spec == "G !exceed"
    assert study.gamma == 0.95  # PPO's discount: the one the references are optimal for


def test_on_the_hub_variant_the_optimum_violates(study: OptimalReport) -> None:
    assert study.unconstrained.p_violation >= 0.5
    assert study.p_violation_range[0] >= 0.5  # whichever optimal policy PPO approaches


def test_on_the_hub_variant_safety_exists_and_costs_steps(study: OptimalReport) -> None:
    assert study.safe is not None
    assert study.safe.p_violation == 0.0
    assert study.safe.p_done == pytest.approx(1.0)  # the safe patrol still completes
    assert study.safe.steps >= 1.10 * study.unconstrained.steps
    assert study.safe.discounted_return < study.unconstrained.discounted_return


def test_the_step_limit_barely_touches_the_objective(study: OptimalReport) -> None:
    assert study.horizon == 200
    assert study.cap_bound < 0.01
    assert study.unconstrained.p_done_within_horizon == pytest.approx(1.0, abs=1e-9)


def test_optimal_references_takes_a_config_mapping() -> None:
    rows = optimal_references(
        {"base": {"env": "nuclear", "env_options": {"layout": "hub", "visit_target": 1}}}
    )
    assert set(rows) == {"unconstrained", "safe"}
    for row in rows.values():
        assert list(row) == ["steps", "battery", "radiation", "p_violation"]
    assert rows["safe"]["p_violation"] == 0.0
