"""TrainConfig: YAML, --set overrides, validation before training, round trip."""

from __future__ import annotations

from pathlib import Path

import pytest

from ltlsafe.config import TrainConfig, apply_overrides, describe_fields, field_help
from ltlsafe.errors import ConfigError


def test_yaml_load_with_dotted_and_typed_overrides(tmp_path: Path) -> None:
    path = tmp_path / "c.yaml"
    path.write_text(
        "env: nuclear\nmode: penalty\nlearning_rate: 1e-3\nenv_options: {max_steps: 50}\n"
    )
    config = TrainConfig.load(
        path,
        [
            "learning_rate=6e-4",
            "env_options.move_failure_prob=0.2",
            "n_envs=8",
            "batch_size=128",
            "net_arch=[32, 32]",
        ],
    )
    assert config.env == "nuclear" and config.mode == "penalty"
    assert config.learning_rate == pytest.approx(6e-4)  # YAML 1.1 reads "6e-4" as a string
    assert config.env_options == {"max_steps": 50, "move_failure_prob": 0.2}
    assert config.n_envs == 8 and config.net_arch == [32, 32]
    assert config.resolved_spec == "G !exceed" and config.resolved_penalty_coef == 0.01
    assert TrainConfig.from_dict(config.to_dict()) == config


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"learning_rat": 0.1}, "unknown key 'learning_rat'.*did you mean 'learning_rate'"),
        (
            {"mode": "reward_machine"},
            "mode: unknown constraint mode .reward_machine.*allowed: none, penalty, lagrangian, shield",
        ),
        ({"learning_rate": -1e-3}, "learning_rate: must be a finite number > 0"),
        ({"env": "gridworld"}, "env: unknown environment 'gridworld'; allowed: serving, nuclear"),
        ({"batch_size": 10_000, "n_envs": 4, "n_steps": 8}, "batch_size"),
        ({"n_envs": "many"}, "n_envs: expected int"),
        ({"cost_limit": -1}, "cost_limit"),
        ({"gamma": 1.5}, "gamma"),
    ],
)
def test_bad_values_fail_with_the_field_name(data: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        TrainConfig.from_dict(data)


def test_spec_with_an_unknown_atom_fails_before_training() -> None:
    config = TrainConfig.from_dict({"spec": "G !explosion"})
    with pytest.raises(ConfigError, match="'explosion'.*labels available: .*collision"):
        config.check_environment()


def test_bad_environment_option_fails_before_training() -> None:
    with pytest.raises(ConfigError):
        TrainConfig.from_dict({"env_options": {"no_such_option": 1}}).check_environment()


def test_override_syntax_errors_and_help() -> None:
    with pytest.raises(ConfigError, match="key=value"):
        apply_overrides({}, ["learning_rate"])
    docs = field_help()
    assert set(docs) == set(TrainConfig.field_names())
    text = describe_fields()
    assert "lagrangian_lr" in text and "cost_limit" in text and "λ" in text
