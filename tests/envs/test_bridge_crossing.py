"""BridgeCrossing (after MASA-Safe-RL's): its matrix is its dynamics, the generic matrix
adapter reads it with no hook, and ``ltlsafe optimal`` finds MASA's least P(lava)."""

from __future__ import annotations

from pathlib import Path

import gymnasium
import numpy as np
import pytest

import ltlsafe.envs  # noqa: F401  (registers ltlsafe/BridgeCrossing-v0)
from ltlsafe.envs.examples import bridge_crossing as bc
from ltlsafe.envs.profile import get_profile
from ltlsafe.verify.optimal import compute_optimal, load_config

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "bridge_crossing.yaml"
ENV = "gym:ltlsafe/BridgeCrossing-v0"
LABELLING = "ltlsafe.envs.examples.bridge_crossing:labels"
#: MASA-Safe-RL 0.3.11's interval value iteration from the start ("Initial state lower bound").
MASA_LEAST_P_LAVA = 0.0008716421175192238


def _cell(row: int, col: int) -> int:
    return row * bc.GRID_SIZE + col


def test_layout_is_masas() -> None:
    assert _cell(19, 0) == bc.START_STATE
    assert set(bc.GOAL_STATES) == {_cell(r, c) for r in range(7) for c in range(20)}
    lava = {_cell(r, c) for r in range(8, 12) for c in range(20) if c not in (8, 9, 10)}
    assert set(bc.LAVA_STATES) == lava
    assert gymnasium.spec("ltlsafe/BridgeCrossing-v0").max_episode_steps == 400


def test_matrix_is_stochastic_and_terminal_cells_absorb() -> None:
    matrix = bc.transition_matrix()
    assert matrix.shape == (400, 400, 5)  # T[s', s, a], MASA's layout
    assert np.allclose(matrix.sum(axis=0), 1.0)
    for s in (*bc.GOAL_STATES[:3], *bc.LAVA_STATES[:3]):
        assert np.all(matrix[s, s, :] == 1.0)
    # The chosen move with 0.96, each other move with 0.01 (both clipped at the border).
    middle = _cell(15, 9)
    assert matrix[_cell(14, 9), middle, 3] == pytest.approx(0.96)
    assert matrix[_cell(15, 8), middle, 3] == pytest.approx(0.01)
    assert matrix[bc.START_STATE, bc.START_STATE, 0] == pytest.approx(0.96 + 0.01 + 0.01)


@pytest.mark.parametrize(
    "cell, action",
    [((19, 0), 0), ((19, 0), 3), ((12, 9), 3), ((11, 8), 0), ((7, 0), 3), ((15, 19), 4)],
)
def test_step_samples_the_matrix(cell: tuple[int, int], action: int) -> None:
    env = bc.BridgeCrossingEnv()
    env.reset(seed=7)
    s, n = _cell(*cell), 4000
    counts = np.zeros(400)
    for _ in range(n):
        env.s = s
        s2, reward, terminated, truncated, info = env.step(action)
        counts[s2] += 1
        assert reward == float(s2 in bc.GOAL_STATES)
        assert terminated == (s2 in bc.GOAL_STATES or s2 in bc.LAVA_STATES) and not truncated
    p = env.get_transition_matrix()[:, s, action]
    assert set(np.flatnonzero(counts)) <= set(np.flatnonzero(p))
    sd = np.sqrt(p * (1 - p) / n)
    assert np.all(np.abs(counts / n - p) <= 5 * sd + 1e-12), (counts / n, p)


def test_the_matrix_adapter_reads_it_without_a_hook() -> None:
    profile = get_profile(ENV)
    assert profile.has_model and profile.horizon({"labelling": LABELLING}) == 400
    for options in ({"labelling": LABELLING}, {}):  # the hook, or the env's own label_fn
        model = profile.make_model(options).model
        assert model.step_limit == 400 and model.source.endswith("transition matrix")
        assert sorted(model.labels) == ["goal", "lava"]
        assert np.flatnonzero(model.initial).tolist() == [bc.START_STATE]
        dense = np.zeros((400, 5, 400))
        s, a, _ = np.indices(model.probs.shape)
        np.add.at(dense, (s, a, model.next_states), model.probs)
        assert np.allclose(dense, np.transpose(bc.transition_matrix(), (1, 2, 0)))
        into_goal = np.isin(model.next_states, bc.GOAL_STATES) & (model.probs > 0)
        live = ~np.isin(np.arange(400), bc.TERMINAL_STATES)[:, None, None]
        assert np.array_equal(model.rewards > 0, into_goal & live)
        assert np.array_equal(model.terminated, (into_goal | model.labels["lava"]) & live)


def test_worst_case_prediction_blocks_nothing_or_everything() -> None:
    env = bc.BridgeCrossingEnv()
    env.reset(seed=0)
    env.s = _cell(12, 3)  # under the lava: every action slips north with 0.01
    assert env.predict_labels(np.arange(5))["lava"].all()
    env.s = _cell(16, 3)
    assert not env.predict_labels(np.arange(5))["lava"].any()
    env.s = _cell(7, 4)  # north enters the goal with 0.96 only: not for certain
    assert not env.predict_labels(np.arange(5))["goal"].any()


def test_optimal_least_p_lava_is_masas() -> None:
    report = compute_optimal(load_config(CONFIG))
    assert report.safe is None  # every policy risks the lava: no almost-sure safe start
    assert report.least_p_violation == pytest.approx(MASA_LEAST_P_LAVA, abs=1e-12)
    assert report.least_risk is not None
    assert report.least_risk.p_violation == pytest.approx(MASA_LEAST_P_LAVA, abs=1e-12)
    assert report.least_risk.p_done == pytest.approx(1.0)  # ... and it crosses
    assert report.unconstrained.p_violation > report.least_p_violation


def test_the_shipped_config_names_every_arm_and_is_mirrored() -> None:
    from ltlsafe.experiments.grid import load_sweep

    shipped = Path(bc.__file__).resolve().parents[2] / "configs" / "bridge_crossing.yaml"
    assert shipped.read_text() == CONFIG.read_text()  # the packaged copy is the repository's
    arms = {
        (c.overrides["mode"], c.overrides.get("shield_kind"), c.overrides.get("shield_delta"))
        for c in load_sweep(CONFIG).cells
    }
    assert arms == {
        ("none", None, None),
        ("penalty", None, None),
        ("lagrangian", None, None),
        ("shield", "one_step", None),
        ("shield", "model", 0.0),
        ("shield", "model", 0.05),
    }
