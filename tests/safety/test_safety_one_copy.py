"""The one-copy fast path of the constraint layer equals the batched path with N = 1.

``ConstraintLayer.after_step_one`` (plain Python, what ``LTLConstraint`` runs) against
``ConstraintLayer.after_step`` on ``(1,)`` arrays: shaped reward, cost, verdict, final verdict,
episode totals and monitor state, over random label streams with episode ends.
"""

from __future__ import annotations

import numpy as np
import pytest

from ltlsafe.logic import compile as compile_ltl
from ltlsafe.safety.lagrangian import LagrangeMultiplier
from ltlsafe.safety.layer import EPISODE_FIELDS, ConstraintLayer
from ltlsafe.safety.shield import ShieldResult

SPECS = ("G !collision", "G (request -> F<=3 served) & G (d >= 0.5)", "F goal", "!a U b")


def _layer(spec: str, mode: str) -> ConstraintLayer:
    lag = LagrangeMultiplier(initial=0.37) if mode == "lagrangian" else None
    return ConstraintLayer(compile_ltl(spec), 1, mode=mode, penalty_coef=0.3, lagrangian=lag)


@pytest.mark.parametrize("spec", SPECS)
@pytest.mark.parametrize("mode", ["none", "penalty", "lagrangian"])
def test_after_step_one_equals_after_step(spec: str, mode: str) -> None:
    rng = np.random.default_rng(7)
    batched, one = _layer(spec, mode), _layer(spec, mode)
    assert one.cost_monitor.scalar
    none = np.zeros(1, dtype=bool)
    for _ in range(300):
        labels = {
            "collision": bool(rng.random() < 0.2),
            "request": bool(rng.random() < 0.3),
            "served": bool(rng.random() < 0.3),
            "goal": bool(rng.random() < 0.05),
            "a": bool(rng.random() < 0.3),
            "b": bool(rng.random() < 0.1),
            "d": float(rng.choice([0.2, 0.5, 0.9])),
        }
        reward = float(rng.normal())
        term, trunc = bool(rng.random() < 0.05), bool(rng.random() < 0.05)
        executed = ShieldResult(np.zeros((1, 1), dtype=np.int64), none, none)
        rec = batched.after_step(
            executed,
            np.array([reward]),
            np.array([term]),
            np.array([trunc]),
            {k: np.array([v]) for k, v in labels.items()},
        )
        got = one.after_step_one(reward, term, trunc, labels)
        assert got.reward == rec.reward[0] and got.cost == rec.cost[0]
        assert got.verdict == rec.verdict[0]
        assert (one.cost_monitor.state == rec.monitor_state).all()
        if rec.final_verdict is None:
            assert got.final_verdict is None and got.episode is None
        else:
            assert got.final_verdict == rec.final_verdict[0]
            assert got.episode is not None
            for name in (*EPISODE_FIELDS, "violated"):
                assert got.episode[name] == rec.episodes[name][0], name
            batched.reset_where(rec.done)
            one.reset_where(rec.done)


def test_state_reads_and_batched_steps_interleave_with_the_scalar_path() -> None:
    layer = _layer("G (request -> F<=2 served)", "none")
    cm = layer.cost_monitor
    layer.after_step_one(0.0, False, False, {"request": True, "served": False})
    state = cm.state.copy()  # read as an array: (1, n_automata)
    assert state.shape == (1, 1) and state.dtype == np.int32
    cost, verdict = cm.step({"request": np.array([False]), "served": np.array([False])})
    assert cost.tolist() == [0.0]
    got = layer.after_step_one(0.0, False, False, {"request": False, "served": False})
    assert got.cost == 1.0  # the request of the first step expired on the third


def test_a_one_copy_layer_pickles() -> None:
    import pickle

    layer = _layer("G !collision", "penalty")
    layer.after_step_one(1.0, False, False, {"collision": True})
    back = pickle.loads(pickle.dumps(layer))
    got = back.after_step_one(1.0, True, False, {"collision": True})
    assert back.cost_monitor.scalar and got.cost == 1.0 and got.reward == 0.7
    assert got.episode is not None and got.episode["cost"] == 2.0
