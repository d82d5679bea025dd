"""User code and bad values in a Gymnasium environment fail as one line naming the culprit.

A wrapper, labelling hook or environment that raises, a hook with the wrong signature, a
``gymnasium.make`` argument the environment refuses, NaN rewards or observations, a label
that changes kind or does not fit a float: each is an :class:`~ltlsafe.errors.LtlsafeError`
(exit 2 from the CLI, no traceback) that names the config field or hook and quotes the
user's exception, also when the copies run in subprocesses (``vec_env: subproc``, where an
exception inside a copy used to end in a bare ``EOFError``). The default labelling also
reads ``info["labels"]`` given as a set of the names of the atoms that hold.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces

from helpers.cli import set_args
from ltlsafe.cli import main
from ltlsafe.config import TrainConfig
from ltlsafe.envs.profile import get_profile
from ltlsafe.errors import ConfigError, LabelError, LtlsafeError
from ltlsafe.rollout.venv import build_venv


class Corridor(gymnasium.Env):  # type: ignore[type-arg]
    """Positions 0 … 4 from 2; action 1 right, 0 left; ``hazard`` at 0, the end at 4.

    ``fault`` picks what goes wrong, on step ``at`` of an episode (1 = the first step).
    """

    observation_space = spaces.Box(0.0, 4.0, (1,), np.float32)
    action_space = spaces.Discrete(2)
    fault = ""
    at = 3

    def reset(self, *, seed: int | None = None, options: Any = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        self.pos, self.t = 2, 0
        return np.array([self.pos], np.float32), {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        self.t += 1
        self.pos = int(np.clip(self.pos + (1 if int(action) == 1 else -1), 0, 4))
        now = self.t == self.at
        obs = np.array([self.pos], np.float32)
        reward = 0.0
        info: dict[str, Any] = {"hazard": self.pos == 0}
        if now and self.fault == "raise":
            raise RuntimeError("the corridor collapsed")
        if now and self.fault == "nan_reward":
            reward = float("nan")
        if now and self.fault == "nan_obs":
            obs[0] = np.nan
        if self.fault == "flip" and self.t > 1:
            info["hazard"] = 0.3  # Boolean on the first step, then a number
        if self.fault == "huge":
            info["big"] = 10**400
        if self.fault == "names":  # MASA's convention: the names of the atoms that hold
            info["labels"] = {"hazard"} if self.pos == 0 else set()
        return obs, reward, self.pos == 4, False, info


FAULTS = ("raise", "nan_reward", "nan_obs", "flip", "huge", "names")
for _fault in FAULTS:
    _name = f"Corridor_{_fault}"
    globals()[_name] = type(_name, (Corridor,), {"fault": _fault})
    _id = f"ltlsafe-faults/Corridor-{_fault}-v0"
    if _id not in gymnasium.envs.registry:
        gymnasium.register(id=_id, entry_point=f"{__name__}:{_name}", max_episode_steps=8)


def env_of(fault: str) -> str:
    """The config's ``env`` for a corridor with ``fault`` (the module is imported first, so a
    subprocess copy finds the id too)."""
    return f"gym:{__name__}:ltlsafe-faults/Corridor-{fault}-v0"


class RaisesInInit(gymnasium.Wrapper):  # type: ignore[type-arg]
    def __init__(self, env: Any, size: int = 1) -> None:
        raise ValueError(f"size {size} is not a size")


class RaisesInStep(gymnasium.Wrapper):  # type: ignore[type-arg]
    def step(self, action: Any) -> Any:
        if getattr(self.env.unwrapped, "t", 0) >= 2:  # after the probe step
            raise ZeroDivisionError("division by zero in my wrapper")
        return self.env.step(action)


def raising_labels(obs: Any, action: Any, info: Any, env: Any) -> dict[str, Any]:
    if env.t >= 2:  # the probe step (the first) passes: the failure is inside training
        raise KeyError("no_such_sensor")
    return {"hazard": env.pos == 0}


def two_parameters(obs: Any, action: Any) -> dict[str, Any]:
    return {"hazard": False}


BASE = {
    "spec": "G !hazard",
    "total_timesteps": 64,
    "n_envs": 2,
    "n_steps": 32,
    "batch_size": 32,
    "n_epochs": 1,
    "progress_bar": False,
    "tensorboard": False,
}


def _train(tmp_path: Path, capsys: Any, **changes: Any) -> str:
    """``ltlsafe train`` with ``changes``; asserts exit 2 and one line; returns the line."""
    config = {**BASE, "env": env_of("names"), **changes}
    sets = set_args(config)
    capsys.readouterr()
    assert main(["train", "--out", str(tmp_path / "run"), *sets]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert not (tmp_path / "run" / "config.json").exists()  # no half run is left
    return lines[0]


@pytest.mark.parametrize("vec_env", ["dummy", "subproc"])
@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        (
            {"wrappers": [{f"{__name__}:RaisesInInit": {"size": 7}}]},
            r"wrappers\[0\]: .*:RaisesInInit\(size=7\) raised ValueError: size 7 is not a size",
        ),
        (
            {"wrappers": [f"{__name__}:RaisesInStep"]},
            r"wrappers\[0\] .*:RaisesInStep: step raised ZeroDivisionError: division by zero",
        ),
        (
            {"labelling": f"{__name__}:raising_labels"},
            r"labelling: .*:raising_labels raised KeyError: 'no_such_sensor'",
        ),
        (
            {"env": env_of("raise")},
            r"env '.*Corridor-raise-v0': step raised RuntimeError: the corridor collapsed",
        ),
    ],
)
def test_user_code_that_raises_is_named_with_its_exception(
    tmp_path: Path, capsys: Any, vec_env: str, changes: dict[str, Any], expected: str
) -> None:
    line = _train(tmp_path, capsys, vec_env=vec_env, **changes)
    assert "EOFError" not in line
    assert __import__("re").search(expected, line), line


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        ({"labelling": "os:system"}, "labelling: os:system takes (command); a labelling hook is"),
        ({"labelling": f"{__name__}:two_parameters"}, "takes (obs, action); a labelling hook"),
        (
            {"env": "gym:FrozenLake-v1", "env_kwargs": {"map_name": "9x9"}, "spec": "G !x"},
            "env_kwargs {'map_name': '9x9'}: gymnasium.make('FrozenLake-v1') raised KeyError",
        ),
        (
            {"wrappers": [{"gymnasium.wrappers:TimeLimit": {"max_episode_steps": -5}}]},
            "TimeLimit(max_episode_steps=-5) raised ValueError: Expect the `max_episode_steps`",
        ),
        ({"env": "gym:FrozenLak-v1"}, "Did you mean: `FrozenLake`?"),
        (
            {"env": env_of("nan_reward")},
            "returned a reward with NaN or infinite values (copy 0, step 3",
        ),
        (
            {"env": env_of("nan_obs")},
            "returned an observation with NaN or infinite values (copy 0, step 3",
        ),
        ({"env": env_of("flip")}, "label 'hazard' = 0.3 on step 2 of copy 0; it was Boolean"),
        ({"env": env_of("huge")}, "label 'big' = an integer of 1329 bits, too large for a float"),
    ],
)
def test_bad_hooks_and_values_are_one_line_errors(
    tmp_path: Path, capsys: Any, changes: dict[str, Any], expected: str
) -> None:
    assert expected in _train(tmp_path, capsys, **changes)


def test_the_user_frames_are_the_chained_cause() -> None:
    options = {"labelling": f"{__name__}:raising_labels"}
    core = get_profile(env_of("names")).make_core(1, options)
    core.reset(seed=0)
    core.step(np.zeros((1, 1), np.int64))
    with pytest.raises(ConfigError, match="raising_labels raised KeyError") as info:
        core.step(np.zeros((1, 1), np.int64))
    core.close()
    assert isinstance(info.value, LtlsafeError)


def test_the_debug_variable_prints_the_user_frames(
    tmp_path: Path, capsys: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("LTLSAFE_DEBUG", "1")
    config = {**BASE, "env": env_of("names"), "wrappers": [f"{__name__}:RaisesInInit"]}
    sets = set_args(config)
    assert main(["train", "--out", str(tmp_path / "run"), *sets]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and "in __init__" in err and "size 1 is not a size" in err
    assert err.strip().splitlines()[-1].startswith("ltlsafe train: error: wrappers[0]")


def test_a_label_that_changes_kind_or_overflows_is_a_label_error() -> None:
    # The overflow is found on the probe step, the change of kind on the second step.
    for fault in ("flip", "huge"):
        with pytest.raises(LabelError):
            venv = build_venv(TrainConfig.from_dict({**BASE, "env": env_of(fault)}))
            try:
                venv.reset()
                for _ in range(3):
                    venv.step(np.zeros(venv.num_envs, np.int64))
            finally:
                venv.close()


def test_a_set_of_names_in_info_labels_gives_the_spec_atoms() -> None:
    profile = get_profile(env_of("names"))
    options = profile.core_options({"env": env_of("names"), "spec": "G !hazard & F goal"})
    core = profile.make_core(1, options)
    assert set(core.label_names) == {"hazard", "goal"}
    core.reset(seed=0)
    seen = []
    for _ in range(3):  # 2 → 1 → 0: the hazard holds on the second step only
        _, _, _, _, labels, _ = core.step(np.zeros((1, 1), np.int64))
        assert labels["hazard"].dtype == bool and not labels["goal"].any()
        seen.append(bool(labels["hazard"][0]))
    core.close()
    assert seen == [False, True, True]


def test_a_set_of_names_without_a_spec_says_what_to_give() -> None:
    core_options = {"labelling": ""}
    with pytest.raises(ConfigError, match="collection of atom names"):
        get_profile(env_of("names")).make_core(1, core_options)
