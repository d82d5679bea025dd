"""``shield_simulate`` on a stochastic environment: predictions are samples, and it says so.

A deepcopy carries the environment's random generator, so a copy stepped with the action
the agent is about to take reproduced the real outcome: on slippery FrozenLake the shielded
agent "predicted" every slip and never fell, and the evaluation's zero violations were an
artefact. Simulated copies now draw from a generator of their own (seeded from the reset
seed), and building the core warns when two differently seeded copies disagree.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from ltlsafe.envs.generic.core import GymCore
from ltlsafe.train import TrainConfig
from ltlsafe.train.evaluate import evaluate, write_baseline_config

LABELLING = "ltlsafe.envs.examples.toy_text:frozen_lake"
#: FrozenLake 4x4: from cell 1, "down" reaches the hole at 5 (slippery: 1/3 of the time).
BESIDE_HOLE, DOWN = 1, 1


def _core(slippery: bool) -> GymCore:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return GymCore(
            1,
            env_id="FrozenLake-v1",
            env_kwargs={"is_slippery": slippery},
            labelling=LABELLING,
            shield_simulate=True,
        )


def _predictions(core: GymCore, n: int) -> list[bool]:
    core.venv.envs[0].unwrapped.s = BESIDE_HOLE
    return [bool(core.predict_labels(np.array([[DOWN]]))["hole"][0]) for _ in range(n)]


def test_a_slippery_environment_is_detected_and_warned_about() -> None:
    with pytest.warns(UserWarning, match=r"stochastic .* one sampled outcome, not the future"):
        core = GymCore(
            1,
            env_id="FrozenLake-v1",
            env_kwargs={"is_slippery": True},
            labelling=LABELLING,
            shield_simulate=True,
        )
    assert core.stochastic is True
    core.close()


def test_a_deterministic_environment_gets_no_warning() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        core = GymCore(
            1,
            env_id="FrozenLake-v1",
            env_kwargs={"is_slippery": False},
            labelling=LABELLING,
            shield_simulate=True,
        )
    assert core.stochastic is False
    core.reset(seed=0)
    assert all(_predictions(core, 5))  # deterministic: the prediction is the outcome
    core.close()


def test_slippery_predictions_are_samples_of_the_step() -> None:
    core = _core(slippery=True)
    core.reset(seed=0)
    hits = sum(_predictions(core, 600))
    # 1/3 of the outcomes fall in the hole: 200 expected, sd ≈ 11.5.
    assert 150 <= hits <= 250
    core.close()


def test_predictions_leave_the_real_randomness_alone_and_repeat_with_the_seed() -> None:
    def walk(predict: bool) -> tuple[list[float], list[bool]]:
        core = _core(slippery=True)
        core.reset(seed=4)
        path, seen = [], []
        for _ in range(30):
            if predict:
                seen.append(bool(core.predict_labels(np.array([[DOWN]]))["hole"][0]))
            obs, _, terminated, truncated, _, _ = core.step(np.array([[2]]))
            path.append(float(np.argmax(obs[0])))
            core.reset_where(terminated | truncated)
        core.close()
        return path, seen

    plain, _ = walk(predict=False)
    shielded, first = walk(predict=True)
    again, second = walk(predict=True)
    assert shielded == plain  # predicting does not move the environment's own generator
    assert first == second and shielded == again  # same seed, same predictions


def test_the_shield_on_slippery_frozenlake_no_longer_reports_zero_violations(
    tmp_path: Path,
) -> None:
    config = TrainConfig.from_dict(
        {
            "env": "gym:FrozenLake-v1",
            "env_kwargs": {"is_slippery": True},
            "labelling": LABELLING,
            "spec": "G !hole",
            "mode": "shield",
            "shield_simulate": True,
        }
    )
    run = write_baseline_config(config, tmp_path / "run")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        summary = evaluate(run, episodes=60, deterministic=False, seed=3, policy="random")
    # A random walker on slippery 4x4 falls in most episodes (59 of 60 here); the shield, acting on sampled
    # predictions, blocks some moves but cannot stop slips (it stopped every one before).
    assert summary["metrics"]["violations_per_episode"]["mean"] > 0.2


def test_a_simulation_copy_shares_only_a_toy_text_chains_read_only_parts() -> None:
    import gymnasium as gym

    from ltlsafe.envs.generic.simulate import simulation_copy

    env = gym.make("FrozenLake-v1", is_slippery=False)
    env.reset(seed=0)
    sim = simulation_copy(env)
    assert sim.unwrapped.P is env.unwrapped.P and sim.unwrapped.desc is env.unwrapped.desc
    assert sim.unwrapped.action_space is env.unwrapped.action_space
    assert sim.unwrapped is not env.unwrapped and sim is not env
    sim.step(2)  # right: the copy moves, the original and its step counter do not
    assert int(sim.unwrapped.s) == 1 and int(env.unwrapped.s) == 0
    assert env.get_wrapper_attr("_elapsed_steps") == 0
    other = gym.make("CartPole-v1")
    other.reset(seed=0)
    copied = simulation_copy(other)
    assert copied.unwrapped.action_space is not other.unwrapped.action_space  # copied whole
