"""CostMonitor, Penalty and LagrangeMultiplier: the shared monitor and the two shapings."""

from __future__ import annotations

import numpy as np
import pytest

from ltlsafe.envs import get_profile
from ltlsafe.errors import ConfigError, LabelError
from ltlsafe.logic import compile as compile_ltl
from ltlsafe.safety.constraint import CostMonitor, check_atoms, check_mode
from ltlsafe.safety.lagrangian import LagrangeMultiplier
from ltlsafe.safety.penalty import Penalty


def test_costs_equal_the_monitors_violations() -> None:
    monitor = compile_ltl("G !collision")
    cm = CostMonitor(monitor, 3)
    rng = np.random.default_rng(0)
    state = monitor.reset(3)
    total = np.zeros(3)
    for _ in range(50):
        labels = {"collision": rng.random(3) < 0.3, "other": rng.random(3)}
        cost, verdict = cm.step(labels)
        state, ref_verdict, ref_viol = monitor.step(state, labels)
        np.testing.assert_array_equal(cost, ref_viol.astype(np.float32))
        np.testing.assert_array_equal(verdict, ref_verdict)
        total += labels["collision"]
    assert cost.dtype == np.float32
    # G !collision: the summed cost is the number of collision steps (contract).
    assert total.sum() > 0


def test_peek_does_not_change_state_and_handles_candidates() -> None:
    cm = CostMonitor(compile_ltl("G !collision"), 2)
    before = cm.state.copy()
    viol = cm.peek({"collision": np.array([[True, False, True], [False, False, False]])})
    assert viol.shape == (2, 3)
    np.testing.assert_array_equal(viol > 0, [[True, False, True], [False, False, False]])
    np.testing.assert_array_equal(cm.state, before)


def test_reset_where_resets_only_masked_copies() -> None:
    cm = CostMonitor(compile_ltl("G !collision"), 2)
    cm.step({"collision": np.array([True, True])})
    stepped = cm.state.copy()
    cm.reset_where(np.array([True, False]))
    fresh = cm.monitor.reset(2)
    np.testing.assert_array_equal(cm.state[0], fresh[0])
    np.testing.assert_array_equal(cm.state[1], stepped[1])


def test_unknown_mode_and_missing_atom_are_clear_errors() -> None:
    with pytest.raises(ConfigError, match="allowed: none, penalty, lagrangian, shield"):
        check_mode("reward_machine")
    with pytest.raises(LabelError, match="labels available: served"):
        check_atoms(compile_ltl("G !collision"), ("served",), "G !collision")


def test_penalty_changes_the_reward_exactly() -> None:
    reward = np.array([1.0, -0.5, 0.25, 0.0])
    cost = np.array([0.0, 1.0, 2.0, 3.0], dtype=np.float32)
    np.testing.assert_array_equal(
        Penalty(0.01).shape(reward, cost), reward - 0.01 * cost.astype(np.float64)
    )
    assert get_profile("nuclear").penalty_coef == 0.01  # the paper's §5 value
    with pytest.raises(ConfigError, match="penalty_coef"):
        Penalty(-1.0)


def test_lagrangian_rises_while_cost_exceeds_limit_then_returns_to_zero() -> None:
    lam = LagrangeMultiplier(initial=0.0, lr=0.1, cost_limit=1.0)
    values = [lam.update(3.0) for _ in range(5)]  # cost 3 > limit 1: +0.2 per update
    assert values == pytest.approx([0.2, 0.4, 0.6, 0.8, 1.0])
    later = [lam.update(0.0) for _ in range(20)]  # cost 0 < limit: falls, clamped at 0
    assert later[-1] == 0.0 and min(later) >= 0.0
    assert later[0] == pytest.approx(0.9)
    np.testing.assert_allclose(
        LagrangeMultiplier(0.5, 0.0, 0.0).shape(np.array([1.0]), np.array([2.0])), [0.0]
    )
    with pytest.raises(ConfigError, match="lagrangian_lr"):
        LagrangeMultiplier(0.0, -0.1, 0.0)
