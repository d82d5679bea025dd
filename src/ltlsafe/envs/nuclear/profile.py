"""The Nuclear Plant profile: what training and verification need to know (see ``envs.profile``)."""

from __future__ import annotations

from typing import Any

from ltlsafe.envs.profile import DefaultProperty, EnvProfile


def step_bounds(**options: Any) -> dict[str, float]:
    """The largest ``battery_used`` and ``radiation`` of one step (two robots, one move each)."""
    from ltlsafe.envs.nuclear.model import NuclearPlantOptions

    o = NuclearPlantOptions.from_kwargs(**options)
    return {"battery_used": 2.0 * float(o.move_battery), "radiation": 2.0}


NUCLEAR = EnvProfile(
    name="nuclear",
    gym_id="ltlsafe/NuclearPlant-v0",
    core="ltlsafe.envs.nuclear.core:NuclearPlantCore",
    default_spec="G !exceed",
    penalty_coef=0.01,  # the paper's §5 reward table: "−0.01 if the safety constraint is violated"
    safety_labels=("exceed",),
    rewards={"battery": "battery_used", "radiation": "radiation"},
    properties=(
        DefaultProperty("battery", 'R{"battery"}=? [F $end]'),
        DefaultProperty("radiation", 'R{"radiation"}=? [F $end]'),
        DefaultProperty("steps", 'R{"steps"}=? [F $end]'),
        DefaultProperty("exceed", 'P=? [F "exceed"]'),
        DefaultProperty("done", 'P=? [F "done"]'),
        DefaultProperty("done_within_k", 'P=? [F<=$horizon "done"]'),
        # Totals over the first k steps: what a step-limited episode measures. On an induced
        # DTMC (no step limit) these, not the unbounded totals, match the Monte Carlo
        # estimates of truncated episodes. On a trajectory DTMC the unbounded totals are the
        # sample means (flow conservation); the k-step totals are smaller when the chain has
        # cycles (it then allows paths longer than k, cut off here).
        DefaultProperty("battery_k", 'R{"battery"}=? [C<=$horizon]'),
        DefaultProperty("radiation_k", 'R{"radiation"}=? [C<=$horizon]'),
        DefaultProperty("steps_k", 'R{"steps"}=? [C<=$horizon]'),
    ),
    summary_metrics={"battery": "battery_used", "radiation": "radiation"},
    model="ltlsafe.envs.nuclear.model:NuclearPlantModel",
    step_bounds="ltlsafe.envs.nuclear.profile:step_bounds",
)
