"""Serving Robots views: Gymnasium checker, PettingZoo tests, VectorEnv autoreset, pictures."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode
from pettingzoo.test import parallel_api_test, parallel_seed_test
from PIL import Image

import ltlsafe.envs
from ltlsafe.envs.serving.parallel import ServingRobotsParallelEnv, parallel_env
from ltlsafe.envs.serving.render import episode_gif, record_episode, save_png
from ltlsafe.envs.serving.vector import ServingRobotsVectorEnv
from ltlsafe.errors import ConfigError
from ltlsafe.testing import check_env_contract, check_vector_env_autoreset

NON_DEFAULT = {
    "quota": 3,
    "request_prob": 0.2,
    "step_length": 1.0,
    "potential": "matching",
    "max_steps": 50,
}


@pytest.mark.parametrize("options", [{}, NON_DEFAULT], ids=["default", "non-default"])
def test_gymnasium_env_checker(options: dict[str, object]) -> None:
    env = gymnasium.make(ltlsafe.envs.SERVING_ID, render_mode="rgb_array", **options)
    check_env(env.unwrapped)
    check_env_contract(ltlsafe.envs.SERVING_ID, **options)


def test_single_env_info_and_options() -> None:
    env = gymnasium.make(ltlsafe.envs.SERVING_ID, quota=4)
    assert env.unwrapped.options.quota == 4  # type: ignore[attr-defined]
    obs, info = env.reset(seed=3)
    assert obs.shape == (19,) and info == {}
    _, _, _, _, info = env.step(np.array([0, 1, 2]))
    assert set(info["labels"]) == {
        "collision",
        "min_dist",
        "served",
        "all_served",
        "episode_end",
        "battery_0",
        "battery_1",
        "battery_2",
    }
    assert type(info["labels"]["collision"]) is bool and type(info["battery_used"]) is float
    with pytest.raises(ConfigError, match="unknown option 'speed'"):
        gymnasium.make(ltlsafe.envs.SERVING_ID, speed=2.0)


def test_single_env_hand_built_state_through_reset_options() -> None:
    env = gymnasium.make(ltlsafe.envs.SERVING_ID, request_prob=0.0)
    state = {"positions": [[3.0, 5.0], [3.4, 5.0], [8.0, 8.0]], "active": []}
    obs, _ = env.reset(seed=0, options={"state": state})
    assert obs[:6].tolist() == pytest.approx([3.0, 5.0, 3.4, 5.0, 8.0, 8.0]) and obs[6:].sum() == 0
    predicted = env.unwrapped.predict_labels([0, 0, 2])  # type: ignore[attr-defined]
    _, _, _, _, info = env.step(np.array([0, 0, 2]))
    assert info["labels"]["collision"] and predicted == info["labels"]


def test_pettingzoo_api_and_seed_tests() -> None:
    parallel_api_test(parallel_env(), num_cycles=250)
    parallel_seed_test(lambda: parallel_env(quota=3), num_cycles=100)


def test_parallel_env_agents_spaces_and_shared_reward() -> None:
    env = ServingRobotsParallelEnv()
    obs, _ = env.reset(seed=1)
    assert env.agents == ["robot_0", "robot_1", "robot_2"]
    assert env.action_space("robot_1") == gymnasium.spaces.Discrete(8)
    assert all(np.array_equal(obs["robot_0"], o) for o in obs.values())
    _, rewards, _, _, infos = env.step({"robot_0": 0, "robot_1": 2, "robot_2": 4})
    assert len(set(rewards.values())) == 1 and "collision" in infos["robot_2"]["labels"]
    ego = ServingRobotsParallelEnv(agent_view="ego")
    eobs, _ = ego.reset(seed=1)
    assert eobs["robot_2"][:2].tolist() == [5.0, 8.0] and eobs["robot_0"][:2].tolist() == [2.0, 2.0]
    assert np.array_equal(eobs["robot_1"][6:], eobs["robot_0"][6:])
    with pytest.raises(ConfigError, match="agent_view"):
        ServingRobotsParallelEnv(agent_view="local")


def test_parallel_env_equals_single_env() -> None:
    penv = parallel_env(quota=3)
    senv = gymnasium.make(ltlsafe.envs.SERVING_ID, quota=3)
    pobs, _ = penv.reset(seed=9)
    sobs, _ = senv.reset(seed=9)
    gen = np.random.default_rng(0)
    for _ in range(40):
        a = gen.integers(0, 8, 3)
        pobs, prew, pterm, _, _ = penv.step({f"robot_{i}": int(a[i]) for i in range(3)})
        sobs, srew, sterm, _, _ = senv.step(a)
        assert np.array_equal(pobs["robot_0"], sobs) and prew["robot_0"] == srew
        if sterm:
            break


def test_vector_env_autoreset_same_step() -> None:
    venv = gymnasium.make_vec(ltlsafe.envs.SERVING_ID, num_envs=5, quota=2, max_steps=25)
    assert isinstance(venv, ServingRobotsVectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    check_vector_env_autoreset(venv, steps=80)


def test_vector_env_copies_equal_single_envs_across_autoresets() -> None:
    n = 3
    venv = ServingRobotsVectorEnv(num_envs=n, quota=2, max_steps=20)
    singles = [gymnasium.make(ltlsafe.envs.SERVING_ID, quota=2, max_steps=20) for _ in range(n)]
    vobs, _ = venv.reset(seed=4)
    for i, env in enumerate(singles):
        assert np.array_equal(vobs[i], env.reset(seed=4 + i)[0])
    gen = np.random.default_rng(1)
    for _ in range(70):
        acts = gen.integers(0, 8, (n, 3))
        vobs, vrew, vterm, vtrunc, _ = venv.step(acts)
        for i, env in enumerate(singles):
            obs, rew, term, trunc, _ = env.step(acts[i])
            assert rew == vrew[i] and term == vterm[i] and trunc == vtrunc[i]
            if term or trunc:
                obs, _ = env.reset()
            assert np.array_equal(obs, vobs[i])


def test_render_rgb_png_and_gif(tmp_path) -> None:  # type: ignore[no-untyped-def]
    env = gymnasium.make(ltlsafe.envs.SERVING_ID, render_mode="rgb_array")
    env.reset(seed=0)
    frames = [env.render()]
    for _ in range(5):
        env.step(env.action_space.sample())
        frames.append(env.render())
    frame = frames[-1]
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert not np.array_equal(frames[0], frames[-1])  # robots moved
    save_png(env, tmp_path / "state.png")
    assert Image.open(tmp_path / "state.png").size == (frame.shape[1], frame.shape[0])
    episode_gif(frames, tmp_path / "episode.gif", fps=5)
    gif = Image.open(tmp_path / "episode.gif")
    assert gif.n_frames == len(frames)
    with pytest.raises(ConfigError, match="frame"):
        episode_gif([], tmp_path / "empty.gif")


def test_vector_render_returns_one_frame_per_copy() -> None:
    venv = ServingRobotsVectorEnv(num_envs=2, render_mode="rgb_array")
    venv.reset(seed=0)
    frames = venv.render()
    assert frames is not None and len(frames) == 2 and frames[0].shape[2] == 3


def test_record_episode_runs_to_the_end(tmp_path) -> None:  # type: ignore[no-untyped-def]
    env = gymnasium.make(ltlsafe.envs.SERVING_ID, max_steps=12)
    frames = record_episode(env, seed=3, size=200)
    assert len(frames) == 13 and frames[0].shape[1] == 200
    again = record_episode(env, seed=3, size=200)
    assert all(np.array_equal(a, b) for a, b in zip(frames, again))
    episode_gif(frames, tmp_path / "e.gif")
    assert Image.open(tmp_path / "e.gif").n_frames == 13


def test_vector_env_reset_state_option_per_copy() -> None:
    venv = ServingRobotsVectorEnv(num_envs=2, request_prob=0.0)
    states = [{"active": [0]}, {"active": [1, 2]}]
    obs, _ = venv.reset(seed=0, options={"state": states})
    assert obs[0, 6:].sum() == 1 and obs[1, 6:].sum() == 2 and obs[1, 7] == 1.0
    with pytest.raises(ConfigError, match="list of 2 dicts"):
        venv.reset(seed=0, options={"state": [{"active": [0]}]})
