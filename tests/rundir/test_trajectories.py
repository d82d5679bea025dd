"""Trajectory schema: round trip, validation messages, metadata."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from ltlsafe.errors import LtlsafeError
from ltlsafe.rundir.trajectories import (
    TrajectoryError,
    read_trajectories,
    trajectory_columns,
    validate_trajectories,
    write_trajectories,
)
from ltlsafe.testing import synthetic_random_walk

META = {"env_id": "toy/Walk-v0", "spec": "G !collision", "policy": "random", "seed": 3}


def test_round_trip_keeps_rows_dtypes_and_metadata(tmp_path):
    df = synthetic_random_walk(15, seed=1)
    path = write_trajectories(df, tmp_path / "eval" / "trajectories.parquet", META)
    back, meta = read_trajectories(path)
    pd.testing.assert_frame_equal(back, df)
    assert meta["env_id"] == "toy/Walk-v0"
    assert meta["episodes"] == 15
    assert meta["ltlsafe_version"]
    assert meta["env_options"] == {}
    # Plain pandas reads it in one call.
    assert len(pd.read_parquet(path)) == len(df)


def test_schema_order_and_dtypes(tmp_path):
    df = synthetic_random_walk(5, seed=2)
    # Shuffle columns and widen dtypes: the writer restores the schema.
    messy = df[list(reversed(df.columns))].astype({"episode": np.int64, "obs_0": np.float64})
    path = write_trajectories(messy, tmp_path / "t.parquet", META)
    back, _ = read_trajectories(path)
    assert list(back.columns[:6]) == ["episode", "t", "obs_0", "obs_1", "action_0", "reward"]
    assert back["episode"].dtype == np.int32
    assert back["obs_0"].dtype == np.float32
    assert back["action_0"].dtype == np.int16
    assert back["cost"].dtype == np.float32
    assert back["verdict"].dtype == np.int8
    assert back["monitor_0"].dtype == np.int32
    assert back["label:collision"].dtype == bool
    groups = trajectory_columns(back)
    assert set(groups.label_names) == {"collision", "at_goal"}
    assert set(groups.extras) == {"battery_used", "radiation"}


def test_missing_column_is_named():
    df = synthetic_random_walk(3).drop(columns=["truncated"])
    with pytest.raises(LtlsafeError, match="'truncated'"):
        validate_trajectories(df)


def test_misnamed_column_is_named():
    df = synthetic_random_walk(3).rename(columns={"terminated": "terminal"})
    with pytest.raises(TrajectoryError, match="terminal"):
        validate_trajectories(df)
    df2 = synthetic_random_walk(3).rename(columns={"obs_1": "obs1"})
    with pytest.raises(TrajectoryError, match="obs1"):
        validate_trajectories(df2)


def test_gap_in_numbered_columns():
    df = synthetic_random_walk(3).rename(columns={"obs_1": "obs_2"})
    with pytest.raises(TrajectoryError, match="obs"):
        validate_trajectories(df)


def test_episode_structure_is_checked():
    df = synthetic_random_walk(4, seed=5)
    bad = df.copy()
    bad.loc[0, "terminated"] = True  # not the last row of episode 0
    with pytest.raises(TrajectoryError, match="terminated"):
        validate_trajectories(bad)
    bad_t = df.copy()
    bad_t.loc[1, "t"] = 7
    with pytest.raises(TrajectoryError, match="'t'"):
        validate_trajectories(bad_t)


def test_wrong_dtype_is_named():
    df = synthetic_random_walk(2)
    df["terminated"] = df["terminated"].astype(str)
    with pytest.raises(TrajectoryError, match="terminated"):
        validate_trajectories(df)


def test_metadata_required_keys(tmp_path):
    with pytest.raises(TrajectoryError, match="env_id"):
        write_trajectories(synthetic_random_walk(2), tmp_path / "x.parquet", {"spec": None})
    assert not (tmp_path / "x.parquet").exists()


def test_read_missing_file(tmp_path):
    with pytest.raises(TrajectoryError, match="does not exist"):
        read_trajectories(tmp_path / "nope.parquet")


def test_synthetic_walk_has_both_endings():
    df = synthetic_random_walk(200, length=8, max_steps=20, seed=0)
    assert df["terminated"].sum() > 0
    assert df["truncated"].sum() > 0
    assert df.groupby("episode").size().max() <= 20
