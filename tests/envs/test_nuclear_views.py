"""Gymnasium, VectorEnv and PettingZoo views of the Nuclear Plant, and its pictures."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test
from PIL import Image

import ltlsafe.envs
from ltlsafe.envs.nuclear.core import NuclearPlantCore, episode_states
from ltlsafe.envs.nuclear.parallel import NuclearPlantParallelEnv, parallel_env
from ltlsafe.envs.nuclear.render import render_state, save_gif, save_png
from ltlsafe.envs.nuclear.vector import NuclearPlantVectorEnv
from ltlsafe.errors import ConfigError
from ltlsafe.testing import (
    check_core_matches_single_envs,
    check_env_contract,
    check_predict_labels,
    check_vector_env_autoreset,
)

NON_DEFAULT = {
    "move_failure_prob": 0.3,
    "visit_target": 2,
    "room4_limit": 1,
    "start_rooms": None,
    "count_start_visits": False,
    "max_steps": 50,
}


@pytest.mark.parametrize("options", [{}, NON_DEFAULT], ids=["default", "non-default"])
def test_check_env_on_the_registered_id(options: dict) -> None:
    env = gymnasium.make(ltlsafe.envs.NUCLEAR_ID, render_mode="rgb_array", **options)
    check_env(env.unwrapped, skip_render_check=False)
    obs, info = env.reset(seed=0)
    assert info == {} and env.observation_space.contains(obs)
    obs, reward, term, trunc, info = env.step(env.action_space.sample())
    assert set(info["labels"]) == {"in_room4", "exceed", "done", "visits_complete"}
    assert all(isinstance(v, bool) for v in info["labels"].values())
    assert isinstance(info["battery_used"], float) and isinstance(info["radiation"], float)
    env.close()


def test_make_rejects_bad_options() -> None:
    with pytest.raises(ConfigError, match="move_failure_prob"):
        gymnasium.make(ltlsafe.envs.NUCLEAR_ID, move_failure_prob=2.0)


def test_make_vec_uses_the_batched_core_with_same_step_autoreset() -> None:
    venv = gymnasium.make_vec(ltlsafe.envs.NUCLEAR_ID, num_envs=8, max_steps=5)
    assert isinstance(venv.unwrapped, NuclearPlantVectorEnv)
    obs, _ = venv.reset(seed=5)
    assert obs.shape == (8, 20)
    for _ in range(5):
        obs, reward, term, trunc, info = venv.step(venv.action_space.sample())
        assert info["labels"]["in_room4"].shape == (8,)
        assert info["radiation"].shape == (8,)
    # completion needs at least 16 moves (8 steps), so every copy was cut at 5 steps and
    # reset within that same step
    assert not term.any()
    assert np.all(term | trunc)
    assert all(o is not None for o in info["final_obs"])
    assert np.all(venv.unwrapped.core.steps == 0)
    venv.close()


def test_pettingzoo_api_and_seed_tests() -> None:
    env = parallel_env()
    parallel_api_test(env, num_cycles=300)
    parallel_seed_test(lambda: NuclearPlantParallelEnv(**NON_DEFAULT))
    assert env.possible_agents == ["robot_0", "robot_1"]
    assert env.action_space("robot_1").n == 5


def test_pettingzoo_shared_reward_and_ego_view() -> None:
    env = NuclearPlantParallelEnv(agent_view="ego", move_failure_prob=0.0)
    obs, _ = env.reset(seed=0)
    # robot 1 (in room 3) sees itself in the first block
    assert obs["robot_1"][2] == 1 and obs["robot_0"][0] == 1
    _, rewards, _, _, infos = env.step({"robot_0": 2, "robot_1": 0})  # robot 0 enters room 4
    assert rewards["robot_0"] == rewards["robot_1"] == pytest.approx(-0.14)
    assert infos["robot_1"]["labels"]["in_room4"] is True


def test_render_png_and_gif(tmp_path) -> None:  # type: ignore[no-untyped-def]
    env = gymnasium.make(ltlsafe.envs.NUCLEAR_ID, render_mode="rgb_array")
    env.reset(seed=0)
    frame0 = env.render()
    assert frame0.dtype == np.uint8 and frame0.ndim == 3 and frame0.shape[2] == 3
    env.step(np.array([2, 3]))
    frame1 = env.render()
    assert frame1.shape == frame0.shape and np.any(frame1 != frame0)
    png = tmp_path / "state.png"
    save_png(png, (4, 4, 3, 1, 2, 3, 0, 2, 3, 3), step=17)
    with Image.open(png) as img:
        assert img.format == "PNG" and img.size[0] > 100
    states = episode_states([(2, 3), (4, 2), (0, 0)], seed=1)
    assert len(states) == 4 and states[0] == (1, 3, 1, 0, 1, 0, 0, 0, 0, 0)
    gif = tmp_path / "episode.gif"
    save_gif(gif, [render_state(s, step=t) for t, s in enumerate(states)])
    with Image.open(gif) as img:
        assert img.format == "GIF" and img.n_frames == 4
    env.close()


@pytest.mark.parametrize("options", [{}, NON_DEFAULT], ids=["default", "non-default"])
def test_shipped_checkers(options: dict) -> None:
    check_env_contract(ltlsafe.envs.NUCLEAR_ID, **options)
    check_core_matches_single_envs(NuclearPlantCore, num_envs=4, steps=300, **options)
    core = NuclearPlantCore(8, **options)
    core.reset(seed=0)
    check_predict_labels(core, candidates=8, rounds=10, exact=False)
    check_vector_env_autoreset(NuclearPlantVectorEnv(num_envs=4, **options), steps=300)
