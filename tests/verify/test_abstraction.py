"""Abstractions: the string forms, their errors, and exact vectorised row keys."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from ltlsafe.errors import ConfigError, LtlsafeError
from ltlsafe.testing import synthetic_random_walk
from ltlsafe.verify.build import rowkeys
from ltlsafe.verify.build.abstraction import factorize_rows, parse_abstraction


def _dict_codes(rows: list[tuple]) -> np.ndarray:
    seen: dict[tuple, int] = {}
    return np.array([seen.setdefault(r, len(seen)) for r in rows])


def test_factorize_rows_matches_a_dict_numbering():
    rng = np.random.default_rng(0)
    a = rng.integers(0, 3, size=(2000, 4)).astype(np.float32)
    b = rng.integers(0, 2, size=2000).astype(np.int16)
    codes, first = factorize_rows([a, b])
    expected = _dict_codes([(*map(float, r), int(x)) for r, x in zip(a, b)])
    np.testing.assert_array_equal(codes, expected)
    np.testing.assert_array_equal(codes[first], np.arange(len(first)))


def test_negative_zero_is_zero():
    codes, _ = factorize_rows([np.array([0.0, -0.0, 1.0], dtype=np.float32)])
    assert codes[0] == codes[1] != codes[2]


def test_hash_collision_falls_back_to_exact(monkeypatch):
    # Force every row to the same hash: the verification pass must notice and stay exact.
    monkeypatch.setattr(rowkeys, "_hash_rows", lambda cols: np.zeros(len(cols[0]), dtype=np.uint64))
    a = np.array([[1.0, 2.0], [1.0, 2.0], [3.0, 4.0]], dtype=np.float64)
    codes, first = factorize_rows([a, np.array([0, 0, 1])])
    np.testing.assert_array_equal(codes, [0, 0, 1])
    np.testing.assert_array_equal(first, [0, 2])


@pytest.mark.parametrize(
    ("text", "kind"),
    [
        ("exact", "exact"),
        ("round:2", "round"),
        ("round:-1", "round"),
        ("grid:0.5", "grid"),
        ("grid:1.0@0,1:obs", "grid"),
        ("labels", "labels"),
        ("labels:collision", "labels"),
    ],
)
def test_parse_forms(text, kind):
    a = parse_abstraction(text)
    assert a.kind == kind
    assert a.name == text


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("exakt", "allowed forms"),
        ("round:x", "integer number of decimals"),
        ("grid:0", "positive cell size"),
        ("grid:-1", "positive cell size"),
        ("grid:1@a,b", "comma-separated"),
    ],
)
def test_parse_errors_say_what_is_allowed(text, fragment):
    with pytest.raises(ConfigError, match=fragment):
        parse_abstraction(text)


def test_grid_dimension_out_of_range():
    df = synthetic_random_walk(3)
    with pytest.raises(ConfigError, match="dimension"):
        parse_abstraction("grid:1@0,7").keys(df)


def test_coarser_abstractions_refine_into_exact():
    df = synthetic_random_walk(50, obs_noise=True, seed=2)
    exact = parse_abstraction("exact").keys(df)
    for text in ("round:1", "grid:2@0", "grid:2@0:obs", "labels"):
        coarse = parse_abstraction(text).keys(df)
        assert coarse.n_keys <= exact.n_keys
        # Every exact state lies inside exactly one coarse state.
        pairs = pd.DataFrame({"e": exact.codes, "c": coarse.codes}).drop_duplicates()
        assert pairs["e"].is_unique, text


def test_grid_drops_unselected_dims_and_action():
    df = synthetic_random_walk(30, obs_noise=True)
    keys = parse_abstraction("grid:1.0@0:obs").keys(df)
    assert list(keys.representatives.columns) == ["obs_0"]
    assert keys.n_keys == df["obs_0"].nunique()


def test_labels_abstraction_uses_atoms_and_monitor():
    df = synthetic_random_walk(30)
    keys = parse_abstraction("labels", atoms=("collision",)).keys(df)
    assert list(keys.representatives.columns) == ["label:collision", "monitor_0"]
    assert keys.n_keys <= 4
    with pytest.raises(ConfigError, match="nope"):
        parse_abstraction("labels:nope").keys(df)


def test_user_function():
    df = synthetic_random_walk(20)
    keys = parse_abstraction(lambda d: (d["obs_0"].to_numpy() > 2).astype(int)).keys(df)
    assert keys.n_keys == 2
    with pytest.raises(LtlsafeError, match="shape"):
        parse_abstraction(lambda d: np.zeros(3, dtype=int)).keys(df)
    with pytest.raises(LtlsafeError, match="integers"):
        parse_abstraction(lambda d: np.zeros(len(d))).keys(df)


def test_wide_mixed_width_keys_match_a_dict_numbering():
    # > 64 key bits with every width (1, 2, 4, 8 bytes) and an odd number of packed words,
    # so the lane packing and the pairwise mixing are all exercised; -0.0 must equal 0.0.
    rng = np.random.default_rng(1)
    n = 3000
    f32 = rng.integers(-2, 3, size=(n, 5)).astype(np.float32)
    f32[rng.random(n) < 0.3, 0] = -0.0
    f64 = rng.integers(0, 2, size=n).astype(np.float64)
    i16 = rng.integers(0, 3, size=n).astype(np.int16)
    i8 = rng.integers(0, 2, size=n).astype(np.int8)
    flag = rng.random(n) < 0.5
    codes, first = factorize_rows([f32, f64, i16, i8, flag])
    rows = [
        (*(float(v) + 0.0 for v in r), float(x), int(y), int(z), bool(w))
        for r, x, y, z, w in zip(f32, f64, i16, i8, flag)
    ]
    np.testing.assert_array_equal(codes, _dict_codes(rows))
    np.testing.assert_array_equal(codes[first], np.arange(len(first)))
    assert np.all(np.diff(first) > 0)


def test_composite_keeps_every_part_and_dims_take_ranges():
    df = synthetic_random_walk(30, length=4, obs_noise=True, seed=3)
    combined = parse_abstraction("grid:2@0:obs+labels:collision")
    assert combined.kind == "composite" and [p.kind for p in combined.parts] == ["grid", "labels"]
    keys = combined.keys(df).codes
    grid = parse_abstraction("grid:2@0:obs").keys(df).codes
    labels = parse_abstraction("labels:collision").keys(df).codes
    # The composite key is the pair (grid key, labels key): same pair <=> same state.
    pairs = list(zip(grid.tolist(), labels.tolist()))
    np.testing.assert_array_equal(keys, _dict_codes(pairs))
    assert len(set(pairs)) > max(len(set(grid)), len(set(labels)))
    assert parse_abstraction("grid:1@0-1,1").dims == (0, 1)
    for bad in ("grid:1@3-1", "grid:1@a-b", "grid:1@0+nope"):
        with pytest.raises(ConfigError):
            parse_abstraction(bad)
