"""``bins:N[@DIMS][:obs]``: every observation dimension in N equal-width bins over its robust
range, and the ``bins`` candidates ``verify --validate`` adds for continuous observations."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from ltlsafe.errors import ConfigError
from ltlsafe.testing import synthetic_random_walk
from ltlsafe.verify.build.abstraction import continuous_observations, parse_abstraction
from ltlsafe.verify.build.from_trajectories import build_dtmc_from_trajectories
from ltlsafe.verify.sampling.validation import (
    CONTINUOUS_CANDIDATES,
    GENERIC_CANDIDATES,
    candidate_abstractions,
)

#: value → its bin among 5 over [0, 10] (edges 0, 2, 4, 6, 8, 10): the outliers -50 and
#: 1000 lie beyond the 1st-99th percentile range and are clipped into the end bins.
EXPECTED = {-50.0: 0, 0.0: 0, 1.9: 0, 2.0: 1, 5.5: 2, 7.99: 3, 9.99: 4, 10.0: 4, 1000.0: 4}


def _table() -> pd.DataFrame:
    """101 rows whose obs_0 has 1st percentile 0 and 99th percentile 10 exactly (numpy's
    linear rule on 101 sorted values: the second and the second-to-last), shuffled."""
    df = synthetic_random_walk(60, seed=1).head(101).copy()
    middle = [v for v in EXPECTED if 0.0 < v < 10.0]
    fill = np.linspace(0.5, 9.5, 99 - 2 - len(middle))
    values = np.array([-50.0, 0.0, *middle, *fill, 10.0, 1000.0], dtype=np.float32)
    assert len(values) == 101
    values = np.random.default_rng(0).permutation(values)
    df["obs_0"] = values
    df["obs_1"] = values * np.float32(1000.0) + np.float32(7.0)  # other units, same shape
    return df


def test_bins_cut_a_dimension_over_its_1st_to_99th_percentile() -> None:
    df = _table()
    columns = parse_abstraction("bins:5@0:obs").key_columns(df)
    assert list(columns) == ["obs_0"]
    got = dict(zip(df["obs_0"].tolist(), columns["obs_0"].tolist()))
    for value, expected in EXPECTED.items():
        assert got[float(np.float32(value))] == expected, value
    assert columns["obs_0"].dtype == np.int32


def test_one_number_sets_the_resolution_whatever_the_units() -> None:
    df = _table()
    columns = parse_abstraction("bins:5:obs").key_columns(df)
    assert list(columns) == ["obs_0", "obs_1"]
    np.testing.assert_array_equal(columns["obs_0"], columns["obs_1"])  # 1000x and shifted
    assert parse_abstraction("bins:5:obs").keys(df).n_keys == 5


def test_dims_and_the_action() -> None:
    df = _table()
    assert list(parse_abstraction("bins:3@1").key_columns(df)) == ["obs_1", "action_0"]
    # A discrete action is kept as it is ...
    kept = parse_abstraction("bins:3@1").key_columns(df)["action_0"]
    np.testing.assert_array_equal(kept, df["action_0"].to_numpy())
    # ... a float (Box) action is cut into N bins by the same rule.
    df["action_0"] = np.linspace(-2.0, 2.0, len(df)).astype(np.float32)
    binned = parse_abstraction("bins:4@1").key_columns(df)["action_0"]
    assert binned.dtype == np.int32 and set(binned.tolist()) == {0, 1, 2, 3}
    assert binned[0] == 0 and binned[-1] == 3 and np.all(np.diff(binned) >= 0)
    # round/grid keep a float action as recorded (unchanged).
    assert parse_abstraction("grid:1@1").key_columns(df)["action_0"].dtype == np.float32


def test_degenerate_ranges() -> None:
    df = _table()
    df["obs_1"] = np.float32(3.0)
    assert set(parse_abstraction("bins:5@1:obs").key_columns(df)["obs_1"].tolist()) == {0}
    # 1st and 99th percentiles equal, but two values beyond: the full range separates them.
    rare = np.zeros(len(df), dtype=np.float32)
    rare[0], rare[1] = -1.0, 1.0
    df["obs_1"] = rare
    binned = parse_abstraction("bins:2@1:obs").key_columns(df)["obs_1"]
    assert binned[0] == 0 and binned[1] == 1 and set(binned[2:].tolist()) == {1}


def test_bins_compose_and_build_a_chain() -> None:
    df = synthetic_random_walk(40, obs_noise=True, seed=4)
    combined = parse_abstraction("bins:3:obs+labels")
    assert combined.name == "bins:3:obs+labels"
    assert [p.kind for p in combined.parts] == ["bins", "labels"]
    alone = parse_abstraction("bins:3:obs").keys(df).n_keys
    assert combined.keys(df).n_keys >= alone
    built = build_dtmc_from_trajectories(df, "bins:3:obs+labels", atoms=("collision",))
    assert built.abstraction.name == "bins:3:obs+labels" and built.dtmc.n_states > 2
    # Coarser than exact, which gives the noisy walk one state per step.
    assert built.info["abstract_states"] < parse_abstraction("exact").keys(df).n_keys


@pytest.mark.parametrize("text", ["bins:0", "bins:x", "bins:2.5", "bins:", "bins:5@", "bins:-1"])
def test_bad_bins_are_refused_saying_what_is_allowed(text: str) -> None:
    with pytest.raises(ConfigError, match=r"bins:N|'@' needs") as caught:
        parse_abstraction(text)
    assert "\n" not in str(caught.value)


def test_a_non_finite_value_is_refused_naming_the_column() -> None:
    df = _table()
    df.loc[df.index[3], "obs_1"] = np.nan
    with pytest.raises(ConfigError, match="obs_1 is NaN or infinite"):
        parse_abstraction("bins:5").keys(df)


def test_continuous_observations_and_the_candidates() -> None:
    assert continuous_observations(synthetic_random_walk(20, obs_noise=True))
    assert not continuous_observations(synthetic_random_walk(20))  # whole-number positions
    halves = synthetic_random_walk(20)
    halves["obs_1"] = (np.arange(len(halves)) % 4 / 2).astype(np.float32)  # 4 levels
    assert not continuous_observations(halves)
    assert candidate_abstractions() == GENERIC_CANDIDATES  # discrete: as before
    scaled = candidate_abstractions(continuous=True)
    assert list(scaled) == [*GENERIC_CANDIDATES, *CONTINUOUS_CANDIDATES]
    assert {"bins:2", "bins:5:obs", "bins:8:obs+labels"} <= set(scaled)
    # An environment naming its own abstractions keeps its candidates (Serving's cells*).
    named = candidate_abstractions({"cells5": "grid:5:obs"}, continuous=True)
    assert list(named) == [*GENERIC_CANDIDATES, "cells5"]
