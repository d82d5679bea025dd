"""Abstraction strings that used to pass silently or overflow are refused or keyed exactly."""

from __future__ import annotations

import warnings

import pytest

from ltlsafe.errors import ConfigError
from ltlsafe.testing import synthetic_random_walk
from ltlsafe.verify.build.abstraction import MAX_DIMENSION, parse_abstraction


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("grid:1@", "'@' needs the observation dimensions"),
        ("grid:1@ :obs", "'@' needs the observation dimensions"),
        ("grid:1@0-999999999", f"beyond the largest index allowed, {MAX_DIMENSION:,}"),
    ],
)
def test_malformed_grids_are_refused(text: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        parse_abstraction(text)


def test_a_tiny_grid_cell_keys_without_overflow() -> None:
    # Noisy observations: every step is its own value, so no two rows may share a key.
    df = synthetic_random_walk(5, obs_noise=True, seed=1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the old int64 cast warned and merged values
        tiny = parse_abstraction("grid:1e-30").keys(df)
    assert tiny.n_keys == parse_abstraction("exact").keys(df).n_keys > 50


def test_a_cell_too_small_for_a_float_is_refused() -> None:
    df = synthetic_random_walk(2, seed=1)
    obs = [c for c in df.columns if c.startswith("obs_")]
    df[obs[0]] = 1e30
    with pytest.raises(ConfigError, match="exceeds the float range.*use a larger CELL"):
        parse_abstraction("grid:1e-300").keys(df)


def _raises(df):
    raise ZeroDivisionError("my key function divided by zero")


def test_a_key_function_that_raises_is_named_with_its_exception() -> None:
    df = synthetic_random_walk(2, seed=1)
    with pytest.raises(
        ConfigError, match="failed on these trajectories: ZeroDivisionError: my key"
    ) as info:
        parse_abstraction(_raises).keys(df)
    assert isinstance(info.value.__cause__, ZeroDivisionError)  # LTLSAFE_DEBUG shows it
