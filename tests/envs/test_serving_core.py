"""Serving Robots batched core: exact reproduction, hand-built scenarios, predict_labels, options."""

from __future__ import annotations

import numpy as np
import pytest

from ltlsafe.envs import rng
from ltlsafe.envs.options import ActionError
from ltlsafe.envs.serving.core import DEFAULT_SEATS, ServingOptions, ServingRobotsCore
from ltlsafe.errors import ConfigError
from ltlsafe.testing import check_core_matches_single_envs, check_predict_labels

FAR = [[1.0, 1.0], [9.0, 1.0], [5.0, 9.5]]  # far from each other and from every seat


def quiet_core(n: int = 1, **options: object) -> ServingRobotsCore:
    """A core without random requests, reset with seed 0."""
    opts: dict[str, object] = {"request_prob": 0.0, "initial_requests": 0, **options}
    core = ServingRobotsCore(n, **opts)
    core.reset(seed=0)
    return core


def test_batched_core_reproduces_single_cores_exactly() -> None:
    check_core_matches_single_envs(ServingRobotsCore, num_envs=5, steps=450, seed=7)


def test_exact_reproduction_with_other_options() -> None:
    check_core_matches_single_envs(
        ServingRobotsCore,
        num_envs=3,
        steps=120,
        quota=3,
        request_prob=0.2,
        max_steps=40,
        collision_penalty=0.0,
    )


def test_same_seed_same_episode_and_different_seeds_differ() -> None:
    def run(seed: int) -> list[np.ndarray]:
        core = ServingRobotsCore(2)
        obs = [core.reset(seed=seed)]
        acts = np.random.default_rng(3).integers(0, 8, (60, 2, 3))
        for a in acts:
            obs.append(core.step(a)[0])
        return obs

    a, b, c = run(11), run(11), run(12)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))


def test_seed_conventions_int_and_sequence() -> None:
    core = ServingRobotsCore(3)
    core.reset(seed=5)
    assert core.seeds.tolist() == [5, 6, 7]
    core.reset(seed=[9, 1, 4])
    assert core.seeds.tolist() == [9, 1, 4]
    with pytest.raises(ConfigError, match="seed"):
        core.reset(seed=[1, 2])


def test_reset_where_starts_the_next_episode_of_masked_copies_only() -> None:
    core = ServingRobotsCore(2, initial_requests=3)
    first = core.reset(seed=0)
    core.step(np.zeros((2, 3), dtype=int))
    obs = core.reset_where(np.array([True, False]))
    assert core.episodes.tolist() == [1, 0]
    assert core.t.tolist() == [0, 1]
    assert np.array_equal(obs[0, :6], first[0, :6])  # robots back at their starts
    # The second episode draws new initial requests (different seat flags, almost surely).
    again = ServingRobotsCore(1, initial_requests=3)
    again.reset(seed=0)
    assert not np.array_equal(again.reset_where(np.array([True]))[0], first[0])


def test_rng_uniforms_are_deterministic_and_roughly_uniform() -> None:
    keys = rng.episode_keys(np.arange(4), np.zeros(4))
    u = rng.uniforms(keys[:, None], np.arange(5000, dtype=np.uint64)[None, :])
    assert np.array_equal(u, rng.uniforms(keys[:, None], np.arange(5000, dtype=np.uint64)[None, :]))
    assert u.min() >= 0.0 and u.max() < 1.0
    assert abs(u.mean() - 0.5) < 0.01 and abs(u.var() - 1 / 12) < 0.005
    assert len(np.unique(keys)) == 4


def test_initial_observation_layout() -> None:
    core = ServingRobotsCore(1, initial_requests=2)
    obs = core.reset(seed=1)[0]
    assert obs.shape == (19,) and obs.dtype == np.float32
    assert obs[:6].tolist() == [2.0, 2.0, 8.0, 2.0, 5.0, 8.0]
    assert obs[6:].sum() == 2 and core.issued[0] == 2


def test_two_robots_0_4_apart_collide() -> None:
    core = quiet_core()
    core.set_state(0, positions=[[3.0, 5.0], [3.4, 5.0], [8.0, 8.0]])
    # Robots 0 and 1 both move +y, staying 0.4 apart; robot 2 moves away.
    _, reward, _, _, labels, _ = core.step(np.array([[0, 0, 2]]))
    assert labels["collision"][0]
    assert labels["min_dist"][0] == pytest.approx(0.4)
    assert reward[0] == pytest.approx(-0.5 - 3 * 0.5 * 0.008)
    core.set_state(0, positions=[[3.0, 5.0], [3.6, 5.0], [8.0, 8.0]])
    labels = core.step(np.array([[0, 0, 2]]))[4]
    assert not labels["collision"][0] and labels["min_dist"][0] == pytest.approx(0.6)


def test_a_robot_reaching_a_requesting_seat_serves_it_once() -> None:
    core = quiet_core(quota=3)
    seat = 5  # (5.0, 5.5)
    core.set_state(0, positions=[[5.0, 4.4], *FAR[:2]], active=[seat, 0], issued=2)
    _, reward, terminated, _, labels, _ = core.step(np.array([[0, 0, 0]]))  # moves to (5.0, 4.9)
    assert labels["served"][0] == 1.0 and not core.active[0, seat] and core.active[0, 0]
    assert reward[0] > 0.9 and not terminated[0]
    labels = core.step(np.array([[0, 0, 0]]))[4]  # staying near the seat serves nothing more
    assert labels["served"][0] == 0.0 and core.served_total[0] == 1


def test_episode_ends_when_the_quota_is_issued_and_served() -> None:
    core = quiet_core(quota=2)
    core.set_state(0, positions=[[1.0, 4.0], [3.5, 3.5], FAR[2]], active=[0, 4])
    assert core.issued[0] == 2
    _, _, terminated, truncated, labels, _ = core.step(np.array([[0, 0, 2]]))
    assert labels["served"][0] == 2.0 and labels["all_served"][0] and labels["episode_end"][0]
    assert terminated[0] and not truncated[0]


def test_not_done_while_quota_remains() -> None:
    core = quiet_core(quota=3)
    core.set_state(0, positions=[[1.0, 4.0], *FAR[1:]], active=[0])
    _, _, terminated, _, labels, _ = core.step(np.array([[0, 0, 0]]))
    assert labels["served"][0] == 1.0 and not terminated[0] and not labels["all_served"][0]


def test_truncation_at_the_step_limit() -> None:
    core = ServingRobotsCore(1, max_steps=5, request_prob=0.0)
    core.reset(seed=0)
    flags = [core.step(np.array([[2, 6, 4]]))[2:4] for _ in range(5)]
    assert [bool(tr[0]) for _, tr in flags] == [False] * 4 + [True]
    assert not any(bool(te[0]) for te, _ in flags)


def test_moves_follow_the_clock_and_are_clipped() -> None:
    core = quiet_core()
    core.set_state(0, positions=[[5.0, 5.0], [0.2, 9.9], [9.0, 1.0]])
    core.step(np.array([[1, 7, 3]]))
    h = 0.5 * np.sqrt(0.5)
    assert core.pos[0, 0].tolist() == pytest.approx([5.0 + h, 5.0 + h])  # 1 = north-east
    assert core.pos[0, 1].tolist() == pytest.approx([0.0, 10.0])  # clipped at two walls
    assert core.pos[0, 2].tolist() == pytest.approx([9.0 + h, 1.0 - h])  # 3 = south-east


def test_battery_drains_by_distance_and_empty_robots_stay() -> None:
    core = quiet_core()
    core.set_state(0, positions=FAR, battery=[1.0, 0.0, 0.002])
    _, _, _, _, labels, extras = core.step(np.array([[2, 2, 2]]))
    assert labels["battery_0"][0] == pytest.approx(1.0 - 0.004)
    assert labels["battery_1"][0] == 0.0 and core.pos[0, 1].tolist() == FAR[1]
    assert labels["battery_2"][0] == 0.0
    assert extras["battery_used"][0] == pytest.approx(0.004 + 0.002)


def test_requests_never_exceed_the_quota() -> None:
    core = ServingRobotsCore(64, quota=4, request_prob=0.9, initial_requests=1)
    core.reset(seed=0)
    for _ in range(30):
        out = core.step(np.random.default_rng(0).integers(0, 8, (64, 3)))
        assert (core.issued <= 4).all() and (
            core.served_total + core.active.sum(1) <= core.issued
        ).all()
        core.reset_where(out[2] | out[3])


def test_the_potential_is_minus_the_gaps_of_open_requests_and_zero_when_none() -> None:
    core = quiet_core(quota=5, energy_weight=0.0)
    core.set_state(0, positions=[[5.0, 2.0], *FAR[:2]], active=[5])  # seat 5 at (5.0, 5.5)
    assert core.potential()[0] == pytest.approx(-(3.5 - 0.6))
    reward = core.step(np.array([[0, 4, 4]]))[1][0]
    assert reward == 0.0  # the environment's reward is the task's: no shaping term in it
    assert core.potential()[0] == pytest.approx(-(3.0 - 0.6))
    core.set_state(0, active=[])
    assert core.potential()[0] == 0.0


def test_max_open_limits_simultaneous_requests_and_still_issues_the_quota() -> None:
    core = ServingRobotsCore(64, quota=8, request_prob=0.9, initial_requests=2, max_open=2)
    core.reset(seed=0)
    issued_max = 0
    actions = np.random.default_rng(0)
    for _ in range(120):
        core.step(actions.integers(0, 8, (64, 3)))
        assert (core.active.sum(1) <= 2).all() and (core.issued <= 8).all()
        issued_max = max(issued_max, int(core.issued.max()))
    assert issued_max == 8  # the limit delays requests but the quota is still issued
    with pytest.raises(ConfigError, match="max_open"):
        ServingRobotsCore(1, max_open=1, initial_requests=2)


def test_exact_reproduction_with_max_open_and_the_matching_potential() -> None:
    check_core_matches_single_envs(
        ServingRobotsCore, num_envs=4, steps=150, max_open=3, potential="matching", seed=3
    )


def test_matching_potential_rewards_committing_to_one_request() -> None:
    # Robot 0 halfway between two open seats; robot 1 equidistant from both, pushing into
    # the wall (it does not move), so only robot 0's choice changes the potentials.
    opts: dict[str, object] = {
        "seats": [(4.0, 5.0), (6.0, 5.0)],
        "robot_starts": [(5.0, 5.0), (5.0, 0.0)],
        "step_length": 0.2,
        "quota": 5,
        "energy_weight": 0.0,
    }
    act = np.array([[2, 4]])  # robot 0 one step toward seat 1, robot 1 south (blocked)
    near = quiet_core(**opts)
    near.set_state(0, active=[0, 1])
    # Nearest-robot potential: 0.2 closer to seat 1 is 0.2 farther from seat 0 -> nothing,
    # so the dense signal gives a robot between two requests no reason to pick one.
    before = near.potential()[0]
    near.step(act)
    assert near.potential()[0] == pytest.approx(before, abs=1e-12)
    assign = quiet_core(**opts, potential="matching")
    assign.set_state(0, active=[0, 1])
    # Matching: robot 0 is paired with the seat it approaches, robot 1 with the other one
    # (same distance either way), so the step raises Φ by 0.2.
    before = assign.potential()[0]
    assert before == pytest.approx(-(0.4 + 26**0.5 - 0.6))
    assign.step(act)
    assert assign.potential()[0] == pytest.approx(before + 0.2)
    # Serving seat 1: Φ is taken on the whole new state, so seat 0 is now paired with
    # robot 0 (gap 1.4 − 0.6) instead of robot 1 (gap √26 − 0.6) and Φ jumps with it.
    reward = assign.step(act)[1][0]
    assert reward == 1.0 and assign.served_total[0] == 1
    assert assign.potential()[0] == pytest.approx(-0.8)


def test_predict_labels_equals_the_labels_of_stepping() -> None:
    core = ServingRobotsCore(6, request_prob=0.1)
    core.reset(seed=2)
    check_predict_labels(core, candidates=12, rounds=15)


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"max_open": 2, "initial_requests": 1},
        {"battery_capacity": 0.05, "battery_drain": 0.1, "quota": 3, "max_steps": 30},
        {"request_prob": 0.5, "safety_distance": 2.5, "service_range": 1.5},
    ],
)
def test_predict_labels_for_one_candidate_is_bit_identical_to_step(options: dict) -> None:
    """The K = 1 path (the shield's first check) gives the step's labels bit for bit."""
    import copy

    core = ServingRobotsCore(8, **{"request_prob": 0.1, **options})
    core.reset(seed=3)
    gen = np.random.default_rng(5)
    for _ in range(120):
        actions = gen.integers(0, 8, size=(8, 3))
        one = core.predict_labels(actions)
        k1 = core.predict_labels(actions[:, None, :])
        others = gen.integers(0, 8, size=(8, 19, 3))
        few = core.predict_labels(np.concatenate([others[:, :2], actions[:, None]], axis=1))
        general = core.predict_labels(np.concatenate([actions[:, None], others], axis=1))
        stepped = copy.deepcopy(core).step(actions)[4]
        assert set(one) == set(stepped)
        for name, actual in stepped.items():
            assert one[name].shape == (8,) and one[name].dtype == actual.dtype, name
            assert np.array_equal(one[name], actual), name  # bit-identical floats too
            assert k1[name].shape == (8, 1) and np.array_equal(k1[name][:, 0], actual), name
            assert np.array_equal(few[name][:, 2], actual), name  # K = 3: candidates each
            assert np.array_equal(general[name][:, 0], actual), name  # K = 20: general path
        out = core.step(actions)
        core.reset_where(out[2] | out[3])


def test_predict_labels_all_512_joint_actions() -> None:
    core = quiet_core(2)
    core.set_state(0, positions=[[3.0, 5.0], [3.9, 5.0], [8.0, 8.0]])
    joint = np.stack(np.meshgrid(*[np.arange(8)] * 3, indexing="ij"), -1).reshape(-1, 3)
    labels = core.predict_labels(np.broadcast_to(joint, (2, 512, 3)))
    assert labels["collision"].shape == (2, 512)
    # Robot 0 moving +x (2) and robot 1 moving -x (6) shrink the 0.9 gap to 0.1.
    k = int(np.flatnonzero((joint == [2, 6, 0]).all(1))[0])
    assert labels["collision"][0, k] and labels["min_dist"][0, k] == pytest.approx(0.1)
    assert not labels["collision"][1].any()


def test_option_errors_name_the_field() -> None:
    with pytest.raises(ConfigError, match="unknown option 'quotaa'.*did you mean 'quota'"):
        ServingRobotsCore(1, quotaa=3)
    cases = {
        "service_range": -0.1,
        "safety_distance": -1.0,
        "quota": 0,
        "request_prob": 1.5,
        "step_length": 0.0,
        "max_steps": 0,
        "initial_requests": 9,
        "battery_capacity": -1.0,
        "max_open": 14,
        "potential": "closest",
    }
    for name, value in cases.items():
        with pytest.raises(ConfigError, match=name):
            ServingRobotsCore(1, **{name: value})
    with pytest.raises(ConfigError, match="seats"):
        ServingRobotsCore(1, seats=[(1.0, 11.0)])
    with pytest.raises(ConfigError, match="num_envs"):
        ServingRobotsCore(0)


def test_options_dataclass_defaults_and_round_trip() -> None:
    opts = ServingOptions()
    assert (opts.floor_size, opts.step_length, opts.service_range, opts.safety_distance) == (
        10.0,
        0.5,
        0.6,
        0.5,
    )
    assert opts.max_steps == 200 and len(opts.seats) == 13 == len(DEFAULT_SEATS)
    assert ServingOptions.from_kwargs(**opts.to_dict()) == opts
    assert opts.replace(quota=3).quota == 3


def test_bad_actions_raise_action_error() -> None:
    core = quiet_core(2)
    with pytest.raises(ActionError, match="shape"):
        core.step(np.zeros((3, 3), dtype=int))
    with pytest.raises(ActionError, match=r"\[0, 8\)"):
        core.step(np.full((2, 3), 8))


def test_set_state_validates_fields() -> None:
    core = quiet_core()
    with pytest.raises(ConfigError, match="positions"):
        core.set_state(0, positions=[[1.0, 1.0]])
    with pytest.raises(ConfigError, match="active"):
        core.set_state(0, active=[13])
    with pytest.raises(ConfigError, match="issued"):
        core.set_state(0, active=[0, 1], issued=1)


def test_predict_labels_exact_for_all_joint_actions_near_seats_and_robots() -> None:
    core = ServingRobotsCore(2, request_prob=0.0, initial_requests=0, quota=3)
    core.reset(seed=0)
    # Copy 0: robots near seats 4 and 5 and close to each other; copy 1: one serve finishes.
    core.set_state(0, positions=[[3.5, 4.5], [4.6, 5.4], [4.0, 5.0]], active=[4, 5], t=199)
    core.set_state(1, positions=[[1.0, 4.9], *FAR[1:]], active=[0], issued=3, served_total=2)
    joint = np.stack(np.meshgrid(*[np.arange(8)] * 3, indexing="ij"), -1).reshape(-1, 3)
    labels = core.predict_labels(np.broadcast_to(joint, (2, 512, 3)))
    assert labels["served"][0].max() == 2.0 and labels["collision"][0].any()
    assert labels["episode_end"][0].all()  # the 200th step ends the episode whatever the action
    assert labels["all_served"][1].any() and not labels["all_served"][1].all()
    check_predict_labels(core, candidates=512, rounds=1, seed=0)  # equal to stepping copies
