"""The Serving Robots profile: what training and verification need to know (see ``envs.profile``)."""

from __future__ import annotations

from typing import Any

from ltlsafe.envs.profile import DefaultProperty, EnvProfile


def step_bounds(**options: Any) -> dict[str, float]:
    """The largest ``battery_used`` of one step: every robot moves a full step."""
    from ltlsafe.envs.serving.options import ServingOptions

    o = ServingOptions.from_kwargs(**options)
    return {"battery_used": len(o.robot_starts) * float(o.battery_drain) * float(o.step_length)}


def _cells(cell: float) -> str:
    """Each robot's grid cell (observation 0-5: x, y of three robots), the open requests
    (6-18: the seat flags) and the collision label with the monitor state (default layout)."""
    return f"grid:{cell:g}@0-5:obs+grid:1@6-18:obs+labels:collision"


SERVING = EnvProfile(
    name="serving",
    gym_id="ltlsafe/ServingRobots-v0",
    core="ltlsafe.envs.serving.core:ServingRobotsCore",
    default_spec="G !collision",
    # The paper gives no number; 1.0 per collision step is of the order of one served
    # request, so a constrained run pays for a collision without drowning the task reward.
    penalty_coef=1.0,
    # Sparse serve bonuses alone are hard to learn from in 80k steps: the learner also gets
    # 0.5·(γΦ(s′) − Φ(s)) with the core's potential (train.shaping; rewards stay the task's).
    shaping=0.5,
    safety_labels=("collision",),
    rewards={"collisions": "label:collision", "battery": "battery_used"},
    properties=(
        DefaultProperty("steps", 'R{"steps"}=? [F $end]'),
        DefaultProperty("collisions", 'R{"collisions"}=? [F $end]'),
        DefaultProperty("battery", 'R{"battery"}=? [F $end]'),
        DefaultProperty("no_collision", 'P=? [G !"collision"]'),
        DefaultProperty("done_within_k", 'P=? [F<=$horizon "done"]'),
    ),
    summary_metrics={
        "collisions_per_episode": "label:collision",
        "served_per_episode": "label:served",
        "battery": "battery_used",
    },
    policy="ltlsafe.envs.serving.policy:ServingPolicy",
    reference_policies={"heuristic": "ltlsafe.envs.serving.heuristic:HeuristicPolicy"},
    steps_lower_bound="ltlsafe.envs.serving.heuristic:arrival_lower_bound",
    # Abstractions that generalise where the paper's (observation, action) mapping gives one
    # state per recorded step; `ltlsafe verify --validate N` scores them on fresh episodes.
    abstractions={f"cells{c:g}": _cells(c) for c in (1.0, 2.0, 5.0)},
    step_bounds="ltlsafe.envs.serving.profile:step_bounds",
)
