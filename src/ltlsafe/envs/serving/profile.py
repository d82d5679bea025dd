"""The Serving Robots profile: what training and verification need to know (see ``envs.profile``)."""

from __future__ import annotations

from ltlsafe.envs.profile import DefaultProperty, EnvProfile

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
        DefaultProperty("steps", 'R{"steps"}=? [F $end]', "steps"),
        DefaultProperty("collisions", 'R{"collisions"}=? [F $end]', "collisions"),
        DefaultProperty("battery", 'R{"battery"}=? [F $end]', "battery"),
        DefaultProperty("no_collision", 'P=? [G !"collision"]', "no_collision"),
        DefaultProperty("done_within_k", 'P=? [F<=$horizon "done"]', "done_within_k"),
    ),
    mc_events={"no_collision": ("never", "label:collision")},
    summary_metrics={
        "collisions_per_episode": "label:collision",
        "served_per_episode": "label:served",
        "battery": "battery_used",
    },
    reference_policies={"heuristic": "ltlsafe.envs.serving.heuristic:HeuristicPolicy"},
    steps_lower_bound="ltlsafe.envs.serving.heuristic:arrival_lower_bound",
)
