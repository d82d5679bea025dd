"""A sweep over learners: arms per learner, claims against each learner's own baseline, the
cost-limit claim, and our arms beside a published table."""

from __future__ import annotations

import pandas as pd
import pytest

from ltlsafe.errors import ConfigError
from ltlsafe.experiments.grid import expand
from ltlsafe.report.generic import limit_claims, mode_claims, outcome_table
from ltlsafe.report.published import parse_published, published_table
from ltlsafe.report.tables import modes

PUBLISHED = {
    "source": "a publication",
    "differs": "everything",
    "rows": [
        {
            "name": "PPO (pub)",
            "algo": "ppo",
            "mode": "none",
            "reward": [6922, 1722],
            "cost": [919, 173],
        },
        {
            "name": "PPOLag (pub)",
            "algo": "ppo",
            "mode": "lagrangian",
            "reward": [2946, 306],
            "cost": [3.44, 4.77],
        },
    ],
}


def _runs(costs: dict[tuple[str, str], list[float]], limit: float = 25.0) -> pd.DataFrame:
    rows = []
    for (algo, mode), values in costs.items():
        for seed, cost in enumerate(values):
            rows.append(
                {
                    "run_id": f"{algo}-{mode}-{seed}",
                    "status": "ok",
                    "algo": algo,
                    "mode": mode,
                    "arm": f"{algo} {mode}",
                    "cost_limit": limit,
                    "total_timesteps": 1000,
                    "learning_rate": 3e-4,
                    "seed": seed,
                    "reward_mean": 100.0 * (seed + 1),
                    "violations_mean": cost,
                }
            )
    return pd.DataFrame(rows)


RUNS = {
    ("ppo", "none"): [300.0, 320.0, 310.0],
    ("ppo", "lagrangian"): [10.0, 12.0, 8.0],
    ("sac", "none"): [500.0, 450.0, 480.0],
    ("sac", "lagrangian"): [60.0, 70.0, 65.0],
}


def test_arms_group_by_learner_in_mode_order() -> None:
    assert modes(_runs(RUNS)) == ["ppo none", "ppo lagrangian", "sac none", "sac lagrangian"]
    table = outcome_table(_runs(RUNS))
    assert [row[0] for row in table.rows] == modes(_runs(RUNS))


def test_each_arm_is_compared_with_its_own_learner_without_the_constraint() -> None:
    claims = mode_claims(_runs(RUNS))
    texts = [c.text for c in claims]
    assert "Mode ppo lagrangian violates the spec less than mode ppo none." in texts
    assert "Mode sac lagrangian violates the spec less than mode sac none." in texts
    assert not any("sac lagrangian violates the spec less than mode ppo" in t for t in texts)


def test_the_cost_limit_claim_is_decided_against_the_limit() -> None:
    by_arm = {c.text.split(" keeps")[0]: c for c in limit_claims(_runs(RUNS))}
    assert by_arm["Mode ppo lagrangian"].status == "reproduced"  # 10 ± 2 against 25
    assert by_arm["Mode sac lagrangian"].status == "contradicted"  # 65 ± 5 against 25
    assert "within its cost limit 25" in by_arm["Mode ppo lagrangian"].text
    near = _runs({("ppo", "lagrangian"): [20.0, 30.0, 26.0]})
    assert limit_claims(near)[0].status == "inconclusive"
    # A hard constraint (limit 0) is what the violation claims already decide.
    assert limit_claims(_runs(RUNS, limit=0.0)) == []


def test_published_rows_stand_beside_the_same_learner_and_mode() -> None:
    table = published_table(_runs(RUNS), PUBLISHED)
    assert [row[0] for row in table.rows] == ["PPO (pub)", "PPOLag (pub)"]
    pub_name, pub_reward, pub_cost, ours, runs, steps, reward, cost = table.rows[1]
    assert (pub_reward, pub_cost) == ("2946 ± 306", "3.44 ± 4.77")
    assert (ours, runs, steps) == ("ppo lagrangian", "3", "1,000")
    assert reward == "200 ± 100" and cost == "10 ± 2"
    assert "What differs: everything" in table.note


@pytest.mark.parametrize(
    ("block", "field"),
    [
        ({"rows": []}, "report.published.rows"),
        (
            {"rows": [{"name": "x", "algo": "ppo", "mode": "none", "reward": [1], "cost": [0, 0]}]},
            "rows[0].reward",
        ),
        (
            {"rows": [{"name": "x", "algo": "", "mode": "none", "reward": [1, 0], "cost": [0, 0]}]},
            "rows[0].algo",
        ),
        (
            {
                "rows": [
                    {"name": "x", "algo": "ppo", "mode": "none", "reward": [1, -1], "cost": [0, 0]}
                ]
            },
            "rows[0].reward",
        ),
    ],
)
def test_a_malformed_published_block_names_its_field(block: dict, field: str) -> None:
    with pytest.raises(ConfigError, match=field.replace("[", r"\[").replace("]", r"\]")):
        parse_published(block)


def test_the_sweep_file_refuses_a_malformed_block_before_any_training() -> None:
    spec = {
        "experiment": "x",
        "base": {"env": "serving"},
        "report": {"published": {"rows": [{"name": "x"}]}},
    }
    with pytest.raises(ConfigError, match=r"report.published.rows\[0\].algo"):
        expand(spec)
