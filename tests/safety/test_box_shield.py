"""The shield for Box actions: sampled candidates around the proposal, hooks, failures."""

from __future__ import annotations

import re
from typing import Any

import numpy as np
import pytest

from ltlsafe.config import TrainConfig
from ltlsafe.errors import ActionError, ConfigError
from ltlsafe.rollout.actors import make_actor
from ltlsafe.rollout.episodes import rollout
from ltlsafe.rollout.venv import build_venv

HERE = __name__
BASE = {
    "env": "gym:Pendulum-v1",
    "env_kwargs": {"max_episode_steps": 40},
    "labelling": f"{HERE}:big_torque",
    "spec": "G !big",
    "mode": "shield",
    "shield_simulate": True,
    "seed": 4,
}


def big_torque(obs: Any, action: Any, info: Any) -> dict[str, Any]:
    """A label of the action itself: a torque above 1 (of at most 2)."""
    return {"big": bool(float(np.asarray(action).reshape(-1)[0]) > 1.0)}


def clip_to_one(obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
    return np.minimum(actions, 1.0)


def almost_one(obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
    return np.full_like(actions, 0.999)


def _random_episodes(**changes: Any) -> tuple[Any, dict[str, np.ndarray]]:
    config = TrainConfig.from_dict({**BASE, **changes})
    venv = build_venv(config, num_envs=3)
    return rollout(venv, make_actor(config, venv, "random", seed=1), 3)


def test_sampled_candidates_keep_a_random_policy_safe() -> None:
    df, per_episode = _random_episodes()
    unshielded, _ = _random_episodes(mode="none")
    assert (unshielded["action_0"] > 1.0).sum() > 10  # the random torques do exceed 1
    assert per_episode["cost"].sum() == 0 and per_episode["failures"].sum() == 0
    assert (df["action_0"] <= 1.0).all() and df["intervened"].sum() > 10
    # A replacement is near the proposal: the unshielded proposals above 1 become ones in
    # (0, 1], not a jump to the other side.
    assert df.loc[df["intervened"], "action_0"].between(0.0, 1.0).all()


def test_the_shield_is_reproducible() -> None:
    first, _ = _random_episodes()
    second, _ = _random_episodes()
    assert np.array_equal(first["action_0"].to_numpy(), second["action_0"].to_numpy())


def test_a_projection_is_the_closest_safe_action() -> None:
    df, _ = _random_episodes(shield_projection=f"{HERE}:clip_to_one")
    plain, _ = _random_episodes(mode="none")
    proposed = plain["action_0"].to_numpy()  # the same seeded random proposals
    assert np.allclose(df["action_0"].to_numpy(), np.minimum(proposed, 1.0))


def test_a_safe_action_hook_is_a_candidate() -> None:
    """0.999 is nearer every unsafe torque than the other safe candidates (no samples here:
    only the points toward the centre, which land further below 1)."""
    df, per_episode = _random_episodes(safe_action=f"{HERE}:almost_one", shield_candidates=0)
    assert per_episode["failures"].sum() == 0 and df["intervened"].sum() > 10
    assert np.allclose(df.loc[df["intervened"], "action_0"], 0.999)


def test_no_safe_candidate_is_a_shield_failure() -> None:
    """Pendulum's fast spin cannot always be stopped in one step: failures, and every
    violation happens on a failure step (the simulated check is exact here)."""
    config = {"labelling": "ltlsafe.envs.examples.continuous:pendulum", "spec": "G !fast"}
    df, per_episode = _random_episodes(**config, env_kwargs={"max_episode_steps": 200})
    assert per_episode["failures"].sum() > 0
    assert per_episode["cost"].sum() == per_episode["failures"].sum()


def test_hooks_are_checked_by_name() -> None:
    with pytest.raises(ConfigError, match="shield_projection: expected module:function"):
        TrainConfig.from_dict({**BASE, "shield_projection": "nocolon"})
    with pytest.raises(ConfigError, match="safe_action: .*does not exist"):
        build_venv(TrainConfig.from_dict({**BASE, "safe_action": f"{HERE}:nothing"}), 1)


def not_low(obs: Any, action: Any, info: Any) -> dict[str, Any]:
    """Only a torque below -1.5 is safe; ``torque`` is the action the environment received."""
    torque = float(np.asarray(action).reshape(-1)[0])
    return {"big": torque > -1.5, "torque": torque}


def far_below(obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
    return np.full_like(actions, -5.0)  # beyond the bound -2


def nan_hook(obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
    out = np.array(actions, dtype=np.float64)
    out[-1] = np.nan
    return out


def wrong_shape(obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
    return np.zeros((len(actions), 3))


def test_a_hooks_out_of_bounds_action_is_clipped_before_it_is_executed() -> None:
    # No sampled candidates, and the points toward the centre stay above -1.5: the hook's
    # -5, clipped to -2, is the only safe candidate; the environment receives -2.
    df, per_episode = _random_episodes(
        labelling=f"{HERE}:not_low", safe_action=f"{HERE}:far_below", shield_candidates=0
    )
    shielded = df[df["intervened"]]
    assert len(shielded) > 10 and per_episode["failures"].sum() == 0
    assert (shielded["action_0"] == -2.0).all()
    assert (df["label:torque"] == df["action_0"]).all()  # the trajectory holds what ran
    assert df["action_0"].between(-2.0, 2.0).all()


def test_a_hook_giving_nan_is_one_line_error_naming_it() -> None:
    with pytest.raises(ActionError) as caught:
        _random_episodes(shield_projection=f"{HERE}:nan_hook")
    message = str(caught.value)
    assert "\n" not in message
    assert f"shield_projection {HERE}:nan_hook gave the action [nan]" in message
    assert re.search(r"\(copy \d, step \d+ of its episode\)", message), message


def test_a_hook_of_the_wrong_shape_is_refused_naming_it() -> None:
    with pytest.raises(ConfigError, match=rf"safe_action {HERE}:wrong_shape returned shape"):
        _random_episodes(safe_action=f"{HERE}:wrong_shape")
