"""Recorded evaluation trajectories: the schema, and its Parquet writer, reader and validator.

One row per environment step, columns in this order (docs/contracts.md, "Trajectories"):

==================  =========  ============================================================
column              dtype      meaning
==================  =========  ============================================================
``episode``         int32      episode index (rows of one episode are contiguous)
``t``               int32      step index within the episode, 0, 1, 2, …
``obs_0 … obs_{d-1}`` float32  the observation *before* the action
``action_0 …``      int16      the action taken (one entry per robot); float32 for ``Box``
``reward``          float64    the reward the agent was trained on (after any penalty)
``env_reward``      float64    the environment's reward (before the constraint)
``cost``            float32    monitor violations newly counted this step
``verdict``         int8       monitor verdict after this step (``ltlsafe.logic.Verdict``)
``monitor_0 …``     int32      automaton state after this step (zero or more columns)
``terminated``      bool       true only on the last row of an episode that ended
``truncated``       bool       true only on the last row of an episode cut by the step limit
``intervened``      bool       the shield replaced the agent's action
``label:<name>``    bool|f64   labels produced by this step (zero or more columns)
extras              float64    per-step quantities by name (``battery_used``, ``radiation``)
==================  =========  ============================================================

File metadata is a JSON object stored under the Parquet schema-metadata key ``ltlsafe``:
``env_id``, ``env_options``, ``spec``, ``policy`` (run id or ``"random"``),
``deterministic``, ``seed``, ``episodes``, ``ltlsafe_version``.

A Gymnasium environment brought in by a config (``env: gym:ID``, docs/own_env.md) records
its observation as :func:`gymnasium.spaces.flatten` makes it after the config's wrappers:
``Box`` entries in C order, ``Discrete(n)`` as an n-way one-hot, ``Dict``/``Tuple`` parts
concatenated in key order, cast to float32 (MiniGrid's 7×7×3 view: ``obs_0 … obs_146``,
row by row, 3 numbers per cell). A ``Discrete`` action is one column, ``action_0``; a
``Box`` (continuous) action of ``m`` entries is ``action_0 … action_{m-1}`` as float32, in
C order (the executed action, after any shield); its labels are what the config's labelling
hook returned. A table's action columns are all integer or all float.

The file is plain Parquet: ``pandas.read_parquet(path)`` reads the table in one call;
:func:`read_trajectories` also returns the metadata.
"""

from __future__ import annotations

import difflib
import json
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ltlsafe.atomic import atomic_path
from ltlsafe.errors import LtlsafeError

METADATA_KEY = b"ltlsafe"
#: Metadata keys a writer must supply; the rest get defaults (see :func:`write_trajectories`).
REQUIRED_METADATA = ("env_id", "spec", "policy")
METADATA_DEFAULTS: dict[str, Any] = {
    "env_options": {},
    "deterministic": None,
    "seed": None,
}

_OBS = re.compile(r"^obs_(\d+)$")
_ACTION = re.compile(r"^action_(\d+)$")
_MONITOR = re.compile(r"^monitor_(\d+)$")
_LABEL_PREFIX = "label:"
# Fixed scalar columns: (name, dtype), in schema order around the numbered groups.
_HEAD = (("episode", np.int32), ("t", np.int32))
_MIDDLE = (
    ("reward", np.float64),
    ("env_reward", np.float64),
    ("cost", np.float32),
    ("verdict", np.int8),
)
_FLAGS = (("terminated", np.bool_), ("truncated", np.bool_), ("intervened", np.bool_))
_FIXED = dict(_HEAD + _MIDDLE + _FLAGS)


class TrajectoryError(LtlsafeError):
    """A trajectory table or file does not follow the schema; the message names the column."""


@dataclass(frozen=True)
class TrajectoryColumns:
    """The column groups of a trajectory table, each in schema order.

    Attributes:
        obs: ``obs_0 … obs_{d-1}``.
        actions: ``action_0 … action_{m-1}``.
        monitor: ``monitor_0 …`` (may be empty).
        labels: ``label:<name>`` columns (may be empty).
        extras: the remaining per-step quantities (``battery_used``, ``radiation``, …).
    """

    obs: tuple[str, ...]
    actions: tuple[str, ...]
    monitor: tuple[str, ...]
    labels: tuple[str, ...]
    extras: tuple[str, ...]

    @property
    def label_names(self) -> tuple[str, ...]:
        """Label names without the ``label:`` prefix."""
        return tuple(c[len(_LABEL_PREFIX) :] for c in self.labels)

    def ordered(self) -> list[str]:
        """Every column in schema order."""
        return [
            *(n for n, _ in _HEAD),
            *self.obs,
            *self.actions,
            *(n for n, _ in _MIDDLE),
            *self.monitor,
            *(n for n, _ in _FLAGS),
            *self.labels,
            *self.extras,
        ]


def _numbered(columns: list[str], pattern: re.Pattern[str], group: str) -> tuple[str, ...]:
    found = sorted((int(m.group(1)), c) for c in columns if (m := pattern.match(c)))
    indices = [i for i, _ in found]
    if indices != list(range(len(indices))):
        raise TrajectoryError(
            f"trajectory columns {group}_* must be numbered 0..{len(indices) - 1} without gaps; "
            f"found {[c for _, c in found]}"
        )
    return tuple(c for _, c in found)


def trajectory_columns(df: pd.DataFrame) -> TrajectoryColumns:
    """Split the columns of ``df`` into the schema's groups (no dtype checks).

    Raises:
        TrajectoryError: a numbered group has gaps, or a column looks like a misnamed
            schema column (e.g. ``obs0``, ``labels:x``, ``action``).
    """
    cols = [str(c) for c in df.columns]
    obs = _numbered(cols, _OBS, "obs")
    actions = _numbered(cols, _ACTION, "action")
    monitor = _numbered(cols, _MONITOR, "monitor")
    labels = tuple(c for c in cols if c.startswith(_LABEL_PREFIX))
    grouped = set(obs) | set(actions) | set(monitor) | set(labels) | set(_FIXED)
    extras = []
    for c in cols:
        if c in grouped:
            continue
        # A near-miss of a schema name is almost always a writer bug, not an extra.
        if re.match(r"^(obs|action|monitor|label)", c) or difflib.get_close_matches(
            c, list(_FIXED), n=1, cutoff=0.85
        ):
            raise TrajectoryError(
                f"trajectory column {c!r} is not a schema column; expected obs_<i>, "
                f"action_<i>, monitor_<i>, label:<name> or one of {sorted(_FIXED)}"
            )
        extras.append(c)
    return TrajectoryColumns(obs, actions, monitor, labels, tuple(extras))


def _dtype_ok(series: pd.Series, want: type[np.generic]) -> bool:
    kind = series.dtype.kind
    if want is np.bool_:
        return kind == "b"
    if np.issubdtype(want, np.integer):
        return kind in "iu"
    return kind in "fiu"


def validate_trajectories(df: pd.DataFrame) -> TrajectoryColumns:
    """Check that ``df`` follows the trajectory schema.

    Checks column names (every fixed column present, numbered groups without gaps, no
    misnamed columns), dtype kinds (integers, floats, Booleans; exact widths are enforced by
    :func:`write_trajectories`, which casts), and episode structure: rows of an episode are
    contiguous with ``t = 0, 1, …``, ``terminated``/``truncated`` are true only on an
    episode's last row, never both, and no value is NaN where the schema forbids it.

    Args:
        df: a trajectory table.

    Returns:
        The column groups.

    Raises:
        TrajectoryError: naming the first offending column (and close matches for a missing
            one).
    """
    if not isinstance(df, pd.DataFrame):
        raise TrajectoryError(f"trajectories must be a pandas DataFrame, got {type(df).__name__}")
    cols = [str(c) for c in df.columns]
    missing = [name for name in _FIXED if name not in cols]
    groups = trajectory_columns(df)
    if not groups.obs:
        missing.append("obs_0")
    if not groups.actions:
        missing.append("action_0")
    if missing:
        hints = []
        for name in missing:
            close = difflib.get_close_matches(name, cols, n=1, cutoff=0.6)
            hints.append(f"{name!r}" + (f" (found {close[0]!r}?)" if close else ""))
        raise TrajectoryError(
            f"trajectories are missing required column(s) {', '.join(hints)}; "
            f"columns present: {cols}"
        )
    for name, want in _FIXED.items():
        if not _dtype_ok(df[name], want):
            raise TrajectoryError(
                f"trajectory column {name!r} has dtype {df[name].dtype}, expected {np.dtype(want)}"
            )
    for group, want in (
        (groups.obs, np.float32),
        (groups.actions, np.float32 if _continuous(df, groups) else np.int16),
        (groups.monitor, np.int32),
        (groups.extras, np.float64),
    ):
        for name in group:
            if not _dtype_ok(df[name], want):
                raise TrajectoryError(
                    f"trajectory column {name!r} has dtype {df[name].dtype}, "
                    f"expected {np.dtype(want)}"
                )
    for name in groups.labels:
        if df[name].dtype.kind not in "bfiu":
            raise TrajectoryError(
                f"trajectory column {name!r} has dtype {df[name].dtype}, expected bool or float64"
            )
    for name in (*(n for n, _ in _HEAD), *groups.actions, *groups.monitor):
        if df[name].isna().any():
            raise TrajectoryError(f"trajectory column {name!r} contains missing values")
    _validate_episodes(df)
    return groups


def _continuous(df: pd.DataFrame, groups: TrajectoryColumns) -> bool:
    """Whether the action columns hold a continuous action (a float ``action_0``)."""
    return bool(groups.actions) and df[groups.actions[0]].dtype.kind == "f"


def _validate_episodes(df: pd.DataFrame) -> None:
    n = len(df)
    if n == 0:
        return
    ep = df["episode"].to_numpy()
    t = df["t"].to_numpy()
    term = df["terminated"].to_numpy(dtype=bool)
    trunc = df["truncated"].to_numpy(dtype=bool)
    starts = np.flatnonzero(np.r_[True, ep[1:] != ep[:-1]])
    if len(np.unique(ep)) != len(starts):
        raise TrajectoryError(
            "trajectory column 'episode': the rows of an episode must be contiguous"
        )
    # Expected t: position within the run of equal episode ids.
    lengths = np.diff(np.r_[starts, n])
    expected_t = np.arange(n) - np.repeat(starts, lengths)
    bad = np.flatnonzero(t != expected_t)
    if bad.size:
        i = int(bad[0])
        raise TrajectoryError(
            f"trajectory column 't' must count 0, 1, 2, … within each episode; row {i} "
            f"(episode {ep[i]}) has t={t[i]}, expected {expected_t[i]}"
        )
    last = np.zeros(n, dtype=bool)
    last[np.r_[starts[1:] - 1, n - 1]] = True
    for name, flag in (("terminated", term), ("truncated", trunc)):
        bad = np.flatnonzero(flag & ~last)
        if bad.size:
            i = int(bad[0])
            raise TrajectoryError(
                f"trajectory column {name!r} is true on row {i} (episode {ep[i]}, t={t[i]}), "
                "which is not the episode's last row"
            )
    both = np.flatnonzero(term & trunc)
    if both.size:
        raise TrajectoryError(
            f"trajectory columns 'terminated' and 'truncated' are both true on row {int(both[0])}"
        )


def normalize_trajectories(df: pd.DataFrame) -> pd.DataFrame:
    """Return ``df`` with the schema's column order and exact dtypes (validated first).

    Raises:
        TrajectoryError: if ``df`` does not follow the schema.
    """
    groups = validate_trajectories(df)
    out = df.loc[:, groups.ordered()].copy()
    out.columns = pd.Index(groups.ordered())
    casts: dict[str, Any] = dict(_FIXED)
    casts.update({c: np.float32 for c in groups.obs})
    continuous = _continuous(df, groups)
    casts.update({c: np.float32 if continuous else np.int16 for c in groups.actions})
    casts.update({c: np.int32 for c in groups.monitor})
    casts.update({c: np.float64 for c in groups.extras})
    for c in groups.labels:
        casts[c] = np.bool_ if out[c].dtype.kind == "b" else np.float64
    for c in () if continuous else groups.actions:
        a = out[c].to_numpy()
        if a.size and (a.min() < np.iinfo(np.int16).min or a.max() > np.iinfo(np.int16).max):
            raise TrajectoryError(f"trajectory column {c!r} has values outside int16")
    out = out.astype(casts)
    return out.reset_index(drop=True)


def _complete_metadata(df: pd.DataFrame, metadata: Mapping[str, Any]) -> dict[str, Any]:
    from ltlsafe import __version__

    if not isinstance(metadata, Mapping):
        raise TrajectoryError(
            f"trajectory metadata must be a mapping, got {type(metadata).__name__}"
        )
    missing = [k for k in REQUIRED_METADATA if k not in metadata]
    if missing:
        raise TrajectoryError(
            f"trajectory metadata is missing key(s) {missing}; required: {list(REQUIRED_METADATA)}"
        )
    meta = {**METADATA_DEFAULTS, **dict(metadata)}
    meta.setdefault("episodes", int(df["episode"].nunique()))
    meta.setdefault("ltlsafe_version", __version__)
    try:
        json.dumps(meta, allow_nan=True)
    except (TypeError, ValueError) as exc:
        raise TrajectoryError(f"trajectory metadata must be JSON-serialisable: {exc}") from exc
    return meta


def write_trajectories(
    df: pd.DataFrame, path: str | os.PathLike[str], metadata: Mapping[str, Any]
) -> Path:
    """Validate, normalise and write a trajectory table to Parquet atomically.

    Args:
        df: one row per step (see the module docstring). Integer/float columns of another
            width are cast to the schema's dtypes; columns are put in schema order.
        path: target file, usually ``RUN/eval/trajectories.parquet``; parent folders are
            created.
        metadata: at least ``env_id``, ``spec`` (``None`` for no spec) and ``policy``;
            ``env_options`` (default ``{}``), ``deterministic``, ``seed`` (default ``None``),
            ``episodes`` (default: number of distinct episodes) and ``ltlsafe_version``
            (default: this version) are filled in when absent.

    Returns:
        The path written.

    Raises:
        TrajectoryError: the table or the metadata does not follow the schema.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    table_df = normalize_trajectories(df)
    meta = _complete_metadata(table_df, metadata)
    table = pa.Table.from_pandas(table_df, preserve_index=False)
    schema_meta = dict(table.schema.metadata or {})
    schema_meta[METADATA_KEY] = json.dumps(meta).encode("utf-8")
    table = table.replace_schema_metadata(schema_meta)
    target = Path(path)
    with atomic_path(target) as tmp:
        pq.write_table(table, tmp)
    return target


def read_trajectories(path: str | os.PathLike[str]) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Read a trajectory file written by :func:`write_trajectories`.

    Returns:
        ``(df, metadata)``; the table is validated.

    Raises:
        TrajectoryError: the file is missing, is not Parquet, or breaks the schema.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    p = Path(path)
    if not p.is_file():
        raise TrajectoryError(f"trajectory file {str(p)!r} does not exist")
    try:
        table = pq.read_table(p)
    except (pa.ArrowInvalid, OSError) as exc:
        raise TrajectoryError(f"trajectory file {str(p)!r} is not readable Parquet: {exc}") from exc
    raw = (table.schema.metadata or {}).get(METADATA_KEY)
    metadata: dict[str, Any] = json.loads(raw.decode("utf-8")) if raw else {}
    df = table.to_pandas()
    validate_trajectories(df)
    return df, metadata


def episode_starts(df: pd.DataFrame) -> np.ndarray:
    """Row indices where episodes begin (rows of an episode are contiguous)."""
    ep = df["episode"].to_numpy()
    if ep.size == 0:
        return np.zeros(0, dtype=np.int64)
    return np.flatnonzero(np.r_[True, ep[1:] != ep[:-1]])
