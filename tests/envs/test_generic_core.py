"""The generic core on a toy Gymnasium environment: hooks, autoreset, shield prediction, errors.

The toy corridor (positions 0 … 4, start 2; action 1 right, 0 left; 4 ends the episode,
``TimeLimit`` cuts it after 6 steps) reports ``hazard`` (position 0) and ``pos`` in ``info``,
so the default labelling finds a Boolean atom and a numeric signal there. Everything runs in
this process (``vec_env: dummy``); MiniGrid's end-to-end test covers ``subproc``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces

from ltlsafe.cli import main
from ltlsafe.config import TrainConfig
from ltlsafe.envs.profile import get_profile
from ltlsafe.errors import ConfigError, LabelError
from ltlsafe.rollout.venv import build_venv

TOY = "ltlsafe-tests/Toy-v0"
CLONE = "ltlsafe-tests/ToyClone-v0"


class ToyEnv(gymnasium.Env):  # type: ignore[type-arg]
    observation_space = spaces.Box(0.0, 4.0, (1,), np.float32)
    action_space = spaces.Discrete(2)

    def reset(self, *, seed: int | None = None, options: Any = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        self.pos = 2
        return np.array([self.pos], np.float32), {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        self.pos = int(np.clip(self.pos + (1 if int(action) == 1 else -1), 0, 4))
        info = {"hazard": self.pos == 0, "pos": float(self.pos), "note": "text is no label"}
        done = self.pos == 4
        return np.array([self.pos], np.float32), float(done), done, False, info


class ToyCloneEnv(ToyEnv):
    """The toy with its own state save/restore (the shield uses it instead of deepcopy)."""

    clones = 0

    def clone(self) -> int:
        ToyCloneEnv.clones += 1
        return self.pos

    def restore(self, state: int) -> None:
        self.pos = state


for _id, _cls in ((TOY, ToyEnv), (CLONE, ToyCloneEnv)):
    if _id not in gymnasium.envs.registry:
        gymnasium.register(id=_id, entry_point=f"{__name__}:{_cls.__name__}", max_episode_steps=6)


def env_labels(obs: Any, action: Any, info: Any, env: Any) -> dict[str, Any]:
    """A hook that reads the unwrapped environment."""
    return {"hazard": env.pos == 0, "at_end": env.pos == 4}


def returns_list(obs: Any, action: Any, info: Any) -> Any:
    return [True]


def returns_text(obs: Any, action: Any, info: Any) -> Any:
    return {"hazard": "yes"}


def forgets_later(obs: Any, action: Any, info: Any, env: Any) -> dict[str, Any]:
    return {"hazard": env.pos == 0} if env.pos < 4 else {}


def _config(**changes: Any) -> TrainConfig:
    base = {
        "env": f"gym:{TOY}",
        "spec": "G !hazard",
        "n_envs": 2,
        "n_steps": 8,
        "batch_size": 16,
        "progress_bar": False,
        "tensorboard": False,
    }
    return TrainConfig.from_dict({**base, **changes})


def test_a_gym_id_gets_a_profile_and_the_default_labelling() -> None:
    profile = get_profile(f"gym:{TOY}")
    assert profile.gym_id == TOY and profile.horizon({}) == 6
    core = profile.make_core(3, {})
    assert core.label_names == ("hazard", "pos")  # the Boolean and numeric info keys
    assert isinstance(core.single_action_space, spaces.Discrete)
    obs = core.reset(seed=0)
    assert obs.shape == (3, 1) and obs.dtype == np.float32


def test_the_final_step_is_labelled_before_the_autoreset() -> None:
    core = get_profile(f"gym:{TOY}").make_core(2, {"labelling": f"{__name__}:env_labels"})
    core.reset(seed=0)
    for _ in range(2):  # copy 0 walks to the end (terminated), copy 1 into the pit
        obs, reward, terminated, truncated, labels, _ = core.step(np.array([[1], [0]]))
    assert terminated.tolist() == [True, False] and obs[0, 0] == 4.0  # the final observation
    assert labels["at_end"].tolist() == [True, False] and labels["hazard"].tolist() == [False, True]
    assert core.reset_where(terminated)[0, 0] == 2.0  # the next episode's first observation
    for _ in range(4):
        _, _, terminated, truncated, _, _ = core.step(np.array([[0], [0]]))
    assert truncated.tolist() == [False, True] and not terminated.any()  # TimeLimit at 6 steps


@pytest.mark.parametrize("env_id", [TOY, CLONE])
def test_simulated_prediction_matches_the_step_and_leaves_the_state(env_id: str) -> None:
    options = {"labelling": f"{__name__}:env_labels", "shield_simulate": True}
    core = get_profile(f"gym:{env_id}").make_core(2, options)
    assert core.predictor == ("clone" if env_id == CLONE else "deepcopy")
    core.reset(seed=0)
    core.step(np.array([[0], [1]]))  # positions 1 and 3
    before = ToyCloneEnv.clones
    predicted = core.predict_labels(np.array([[[0], [1]], [[0], [1]]]))
    assert predicted["hazard"].tolist() == [[True, False], [False, False]]
    assert predicted["at_end"].tolist() == [[False, False], [False, True]]
    if env_id == CLONE:
        assert ToyCloneEnv.clones == before + 4
    _, _, _, _, labels, _ = core.step(np.array([[0], [1]]))  # the real step agrees
    assert labels["hazard"].tolist() == [True, False] and labels["at_end"].tolist() == [False, True]


def test_shield_training_on_a_simulated_environment_never_enters_the_pit(tmp_path: Path) -> None:
    run = tmp_path / "run"
    sets = [
        f"env=gym:{TOY}",
        f"labelling={__name__}:env_labels",
        "spec=G !hazard",
        "mode=shield",
        "shield_simulate=true",
        "total_timesteps=64",
        "n_envs=4",
        "n_steps=16",
        "batch_size=32",
        "n_epochs=1",
        "policy=MlpPolicy",
        "progress_bar=false",
        "tensorboard=false",
    ]
    assert main(["train", "--out", str(run), *(a for s in sets for a in ("--set", s))]) == 0
    assert main(["evaluate", str(run), "--episodes", "20", "--stochastic"]) == 0
    summary = json.loads((run / "eval" / "summary.json").read_text())
    assert summary["metrics"]["violations_per_episode"]["mean"] == 0.0
    assert main(["verify", str(run), "--backend", "builtin"]) == 0
    report = json.loads((run / "verify.json").read_text())
    assert {"steps", "cost", "ever_hazard", "no_violation", "spec"} <= set(report["properties"])
    assert report["results"]["ever_hazard"]["trajectory"]["builtin"] == 0.0
    assert report["results"]["no_violation"]["mc"]["value"] == 1.0


def test_without_a_predictor_the_shield_names_the_method_to_add() -> None:
    with pytest.raises(ConfigError, match=r"predict_labels\(candidates\).*shield_simulate: true"):
        _config(mode="shield").check_environment()


@pytest.mark.parametrize(
    ("labelling", "message"),
    [
        ("no_such_module_xyz:labels", "cannot import module 'no_such_module_xyz'"),
        (f"{__name__}:no_such_function", "does not exist"),
        (f"{__name__}:returns_list", "returned list; expected a mapping"),
        (f"{__name__}:returns_text", "returned 'yes' .* for label 'hazard'"),
        (f"{__name__}:env_labels", "reads 'pit', which labelling .*:env_labels does not"),
    ],
)
def test_bad_hooks_name_the_module_function(labelling: str, message: str) -> None:
    spec = "G !pit" if "pit" in message else "G !hazard"
    with pytest.raises(ConfigError, match=message) as info:
        _config(labelling=labelling, spec=spec).check_environment()
    assert labelling.split(":")[0] in str(info.value) or "no_such" in str(info.value)


def test_a_label_missing_on_a_later_step_names_the_hook() -> None:
    venv = build_venv(_config(labelling=f"{__name__}:forgets_later"))
    venv.reset()
    venv.step(np.array([1, 1]))  # position 3: labelled
    with pytest.raises(LabelError, match=r"forgets_later did not return label 'hazard'"):
        venv.step(np.array([1, 1]))  # position 4: the hook returns nothing


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"env": "serving", "env_kwargs": {"a": 1}}, "env_kwargs"),
        ({"env": "nuclear", "labelling": "m:f"}, "labelling"),
        ({"vec_env": "threads"}, "vec_env"),
        ({"wrappers": [{"a": 1, "b": 2}]}, r"wrappers\[0\]"),
        ({"labelling": "nocolon"}, "labelling"),
        ({"spec": ""}, "spec"),
        ({"env_options": {"max_steps": 3}}, "env_options"),
        ({"env": "gym:"}, "env"),
    ],
)
def test_bad_gym_fields_name_the_field(changes: dict[str, Any], field: str) -> None:
    with pytest.raises(ConfigError, match=rf"^{field}"):
        _config(**changes).check_environment()


def test_an_unknown_gym_id_is_a_one_line_error() -> None:
    with pytest.raises(ConfigError, match="Gymnasium has no environment 'NoSuchEnv-v9'"):
        _config(env="gym:NoSuchEnv-v9").check_environment()
