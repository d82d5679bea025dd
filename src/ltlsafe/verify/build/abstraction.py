"""State abstractions: map every recorded step to an abstract DTMC state (an integer key).

An abstraction turns a trajectory table (one row per step) into one integer key per row:
the abstract state the row's step leaves. Rows with equal keys share an abstract state;
the trajectory DTMC splits each one further by the labels of the step that entered it
(:mod:`ltlsafe.verify.build.from_trajectories`). The string forms accepted by
:func:`parse_abstraction` (and by ``ltlsafe verify --abstraction``):

``exact``
    The paper's mapping: each distinct (observation, action) tuple is a state.
``round:D``
    Observations rounded to ``D`` decimals (``D`` may be negative: ``round:-1`` rounds to
    tens), together with the action.
``grid:CELL[@DIMS]``
    ``floor(obs / CELL)`` on the observation dimensions ``DIMS`` (comma-separated indices,
    default all), together with the action; e.g. ``grid:1.0@0,1,2,3,4,5`` keeps the
    robots' grid cells of the Serving floor and drops the seat flags.
``bins:N[@DIMS]``
    Scale-aware cells: each selected observation dimension (``DIMS`` as for ``grid``,
    default all) is cut into ``N`` equal-width bins over its range in the table being
    abstracted, so one number sets the resolution of every dimension whatever its units
    (Pendulum's cos θ, sin θ in [-1, 1] and θ̇ in [-8, 8]; HalfCheetah's 17 reals). A
    column's range ``[lo, hi]`` is its 1st to 99th percentile (numpy's linear
    interpolation), or its minimum to maximum when those two are equal; a column with a
    single value is one bin. A value ``x`` is in bin ``floor(N · (x − lo) / (hi − lo))``
    clipped to ``0 … N−1``: values beyond the range fall into the end bins, and ``hi``
    itself into the last. Discrete (integer) actions are kept as they are, float (``Box``)
    action columns are cut into ``N`` bins by the same rule (a raw float action would make
    nearly every step a state of its own). The edges are the table's own: a chain built
    from other episodes has other edges.
``labels`` or ``labels:A,B,…``
    The valuation of the spec's Boolean atoms (the ``label:<atom>`` columns; all Boolean
    label columns when the atoms are not known) × the monitor's automaton state (the
    ``monitor_*`` columns) *before* the step: labels and monitor state are recorded after
    each step, so a row's key is the previous row's (an episode's first row has its own key:
    no label, monitor state -1).

``round``, ``grid`` and ``bins`` accept a suffix ``:obs`` (``round:2:obs``,
``grid:1.0@0,1:obs``, ``bins:5:obs``) that drops the action from the key, a further
coarsening. ``DIMS`` may hold ranges (``@0-5,9``).
``A+B+…`` keeps the key columns of every part: ``grid:2@0-5:obs+grid:1@6-18:obs+labels:collision``
is each robot's 2-unit grid cell, the seat flags and the collision label (with the monitor
state). A Python callable ``f(df) -> keys`` (one integer per row) is a user abstraction.

Keys are computed without a Python loop over rows: each row's key columns are hashed to 64
bits in numpy, the hashes factorised by :func:`pandas.factorize`, and every row is compared
with its key's first row so that a hash collision cannot merge two states
(:func:`~ltlsafe.verify.build.rowkeys.factorize_rows`).

:func:`continuous_observations` decides whether a table's observations are continuous (what
``verify --validate`` adds ``bins`` candidates for).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ltlsafe.errors import ConfigError, LtlsafeError
from ltlsafe.rundir.trajectories import episode_starts, trajectory_columns
from ltlsafe.verify.build.rowkeys import factorize_rows

__all__ = [
    "ABSTRACTION_FORMS",
    "AbstractKeys",
    "Abstraction",
    "KeyFunction",
    "continuous_observations",
    "factorize_rows",
    "parse_abstraction",
]

#: A user abstraction: the trajectory table → one integer key per row.
KeyFunction = Callable[[pd.DataFrame], np.ndarray]

ABSTRACTION_FORMS = (
    "exact, round:D, grid:CELL[@DIMS], bins:N[@DIMS], labels[:A,B,...] (round/grid/bins "
    "take :obs), A+B+... of these, or module:function (the table -> one integer key per row)"
)


class AbstractKeys:
    """The abstract state of every row.

    Attributes:
        codes: (n_rows,) int64 in ``0 … n_keys-1``, numbered in order of first appearance.
        first: (n_keys,) the row of each key's first visit.
    """

    def __init__(
        self, codes: np.ndarray, first: np.ndarray, columns: dict[str, np.ndarray]
    ) -> None:
        self.codes = codes
        self.first = first
        self._columns = columns
        self._representatives: pd.DataFrame | None = None

    @property
    def n_keys(self) -> int:
        """Number of distinct abstract states."""
        return len(self.first)

    @property
    def representatives(self) -> pd.DataFrame:
        """One row per key: the key columns' values at the key's first visit (computed on
        first use; for reading a DTMC state back)."""
        if self._representatives is None:
            self._representatives = pd.DataFrame(
                {name: values[self.first] for name, values in self._columns.items()}
            )
        return self._representatives

    def refined(
        self, codes: np.ndarray, first: np.ndarray, extra: dict[str, np.ndarray]
    ) -> AbstractKeys:
        """Keys that split these by more per-row columns (``codes``/``first`` over the
        combined key; ``extra`` the added columns, for the representatives)."""
        return AbstractKeys(codes, first, {**self._columns, **extra})


@dataclass(frozen=True)
class Abstraction:
    """A named mapping from trajectory rows to abstract states.

    Use :func:`parse_abstraction` to make one. ``name`` is the canonical string form (or
    ``"function:<name>"`` for a user function).
    """

    name: str
    kind: str
    decimals: int | None = None
    cell: float | None = None
    bins: int | None = None
    dims: tuple[int, ...] | None = None
    with_action: bool = True
    atoms: tuple[str, ...] | None = None
    function: KeyFunction | None = field(default=None, compare=False)
    parts: tuple[Abstraction, ...] = ()

    def key_columns(self, df: pd.DataFrame) -> dict[str, np.ndarray]:
        """The 1-D columns whose value tuple is the abstract state of a row, by name."""
        if self.kind == "composite":
            # Each part's columns under its own prefix: two parts may read one column.
            return {
                f"{i}:{name}": values
                for i, part in enumerate(self.parts)
                for name, values in part.key_columns(df).items()
            }
        groups = trajectory_columns(df)
        out: dict[str, np.ndarray] = {}
        if self.kind in ("exact", "round", "grid", "bins"):
            obs_cols = list(groups.obs)
            if self.dims is not None:
                bad = [d for d in self.dims if d >= len(obs_cols)]
                if bad:
                    raise ConfigError(
                        f"abstraction {self.name!r}: observation dimension(s) {bad} do not "
                        f"exist; the observation has {len(obs_cols)} dimensions (0-based)"
                    )
                obs_cols = [obs_cols[d] for d in self.dims]
            for c in obs_cols:
                x = df[c].to_numpy()
                if self.kind == "round":
                    assert self.decimals is not None  # set by the parser
                    # Rounded in the observation's own precision (float32): a function
                    # of the value, and half the key bytes of float64.
                    x = np.round(x, self.decimals)
                elif self.kind == "grid":
                    assert self.cell is not None
                    x = self._grid_cells(c, x)
                elif self.kind == "bins":
                    x = self._bin_indices(c, x)
                out[c] = x
            if self.with_action:
                for c in groups.actions:
                    a = df[c].to_numpy()
                    float_action = self.kind == "bins" and a.dtype.kind == "f"
                    out[c] = self._bin_indices(c, a) if float_action else a
        elif self.kind == "labels":
            # The state before a step is where the previous step led: its labels and monitor
            # state (an episode's first row: none, and monitor state -1).
            starts = episode_starts(df)
            for c in self._label_columns(df, groups.labels):
                out[c] = _previous(df[c].to_numpy(dtype=bool), starts, False)
            for c in groups.monitor:
                out[c] = _previous(df[c].to_numpy(), starts, -1)
        else:  # pragma: no cover - parse_abstraction only makes the kinds above
            raise ConfigError(f"unknown abstraction kind {self.kind!r}")
        if not out:
            raise ConfigError(
                f"abstraction {self.name!r} has no key columns in these trajectories "
                "(no observation/action columns selected, or no Boolean label:* / monitor_* "
                "columns for 'labels')"
            )
        return out

    def _grid_cells(self, column: str, x: np.ndarray) -> np.ndarray:
        """The grid cell index of each value: integers, or, for cells too small for an
        integer index, the exact ``floor`` values as floats (no two values merge)."""
        assert self.cell is not None  # set by the parser
        with np.errstate(over="ignore", invalid="ignore"):
            cells = np.floor(x.astype(np.float64) / self.cell)
        if cells.size == 0:
            return cells.astype(np.int32)
        if not np.isfinite(cells).all():
            finite = np.isfinite(x)
            what = "is NaN or infinite" if not finite.all() else "exceeds the float range"
            raise ConfigError(
                f"abstraction {self.name!r}: a value of {column} {what} in cells of "
                f"{self.cell:g} (the cell index has no finite value); use a larger CELL"
            )
        largest = np.abs(cells).max()
        if largest < 2**31 - 1:
            return cells.astype(np.int32)
        if largest < 2**62:
            return cells.astype(np.int64)
        return cells  # beyond int64: the float floor values themselves key without overflow

    def _bin_indices(self, column: str, x: np.ndarray) -> np.ndarray:
        """The bin of each value of one column, int32 in ``0 … N-1`` (the rule of the
        module docstring: ``N`` equal-width bins over the 1st-99th percentile range)."""
        assert self.bins is not None  # set by the parser
        v = x.astype(np.float64)
        if v.size == 0:
            return np.zeros(0, dtype=np.int32)
        if not np.isfinite(v).all():
            raise ConfigError(
                f"abstraction {self.name!r}: a value of {column} is NaN or infinite, which "
                "no bin holds"
            )
        lo, hi = (float(q) for q in np.percentile(v, BIN_PERCENTILES))
        if not hi > lo:  # most values equal: the full range still separates the others
            lo, hi = float(v.min()), float(v.max())
        if not hi > lo:
            return np.zeros(len(v), dtype=np.int32)
        with np.errstate(over="ignore"):  # a tiny range: huge indices, clipped below
            index = np.floor(self.bins * (v - lo) / (hi - lo))
        return np.clip(index, 0, self.bins - 1).astype(np.int32)

    def _label_columns(self, df: pd.DataFrame, labels: tuple[str, ...]) -> list[str]:
        boolean = [c for c in labels if df[c].dtype.kind == "b"]
        if self.atoms is None:
            return boolean
        present = {c[len("label:") :] for c in boolean}
        missing = [a for a in self.atoms if a not in present]
        if missing:
            numeric = {c[len("label:") :] for c in labels} - present
            # Numeric signals (min_dist, …) have no finite valuation; they are skipped.
            missing = [a for a in missing if a not in numeric]
        if missing:
            raise ConfigError(
                f"abstraction {self.name!r}: atom(s) {missing} have no Boolean label column; "
                f"Boolean labels recorded: {sorted(present)}"
            )
        return [f"label:{a}" for a in self.atoms if a in present]

    def keys(self, df: pd.DataFrame) -> AbstractKeys:
        """Compute the abstract state of every row of ``df``.

        Raises:
            ConfigError: the abstraction does not fit the table (a dimension or an atom that
                does not exist, a user function returning the wrong shape or type).
        """
        if self.kind == "function":
            assert self.function is not None
            try:
                raw = np.asarray(self.function(df))
            except LtlsafeError:
                raise
            except Exception as exc:  # the user's function: any exception is its own fault
                from ltlsafe.envs.generic.hooks import describe_exception

                raise ConfigError(
                    f"abstraction {self.name!r} failed on these trajectories: "
                    f"{describe_exception(exc)}"
                ) from exc
            if raw.shape != (len(df),):
                raise ConfigError(
                    f"abstraction {self.name!r} returned shape {raw.shape}; expected one key per "
                    f"row, shape ({len(df)},)"
                )
            if raw.dtype.kind not in "iub":
                raise ConfigError(
                    f"abstraction {self.name!r} returned dtype {raw.dtype}; expected integers"
                )
            codes, first = factorize_rows([raw])
            return AbstractKeys(codes, first, {"key": raw})
        columns = self.key_columns(df)
        codes, first = factorize_rows(list(columns.values()))
        return AbstractKeys(codes, first, columns)


def _previous(values: np.ndarray, starts: np.ndarray, fill: object) -> np.ndarray:
    """Each row's previous row's value within its episode; ``fill`` on the first rows."""
    out = np.empty_like(values)
    out[1:] = values[:-1]
    out[starts] = fill
    return out


#: The percentiles a ``bins`` column's range runs between (a robust range: a few extreme
#: values do not stretch every bin).
BIN_PERCENTILES = (1.0, 99.0)
#: The largest ``N`` of ``bins:N``.
MAX_BINS = 1_000_000
#: An observation column with more distinct values than this, some not whole numbers, is
#: continuous (:func:`continuous_observations`).
CONTINUOUS_DISTINCT = 20


def continuous_observations(df: pd.DataFrame) -> bool:
    """Whether the table's observations are continuous: some observation column holds a
    value that is not a whole number and more than :data:`CONTINUOUS_DISTINCT` distinct
    values.

    Observations are recorded as float32 whatever the space, so the dtype does not tell:
    grid positions, one-hot encodings, images and flags are whole numbers, and a few
    fractional levels (a dial in halves) are discrete too. One vectorised pass per column.
    """
    for c in trajectory_columns(df).obs:
        x = df[c].to_numpy()
        if x.dtype.kind != "f" or not len(x):
            continue
        with np.errstate(invalid="ignore"):
            fractional = bool(np.any(x != np.floor(x)))
        if fractional and len(pd.unique(x)) > CONTINUOUS_DISTINCT:
            return True
    return False


def _parse_suffix(body: str) -> tuple[str, bool]:
    if body.endswith(":obs"):
        return body[: -len(":obs")], False
    return body, True


def parse_abstraction(
    spec: str | KeyFunction | Abstraction, *, atoms: Sequence[str] | None = None
) -> Abstraction:
    """Parse an abstraction from its string form (see the module docstring) or wrap a callable.

    Args:
        spec: ``"exact"``, ``"round:2"``, ``"grid:1.0@0,1"``, ``"labels"``, …, a callable
            ``df -> keys`` or an :class:`Abstraction` (returned as is).
        atoms: for ``labels``, the spec's atoms (``Monitor.atoms``); an explicit
            ``labels:A,B`` list wins.

    Raises:
        ConfigError: the string is not one of the forms; the message lists them.
    """
    if isinstance(spec, Abstraction):
        return spec
    if callable(spec):
        name = getattr(spec, "__name__", type(spec).__name__)
        return Abstraction(name=f"function:{name}", kind="function", function=spec)
    if not isinstance(spec, str):
        raise ConfigError(f"abstraction must be a string or a callable, got {type(spec).__name__}")
    text = spec.strip()
    pieces = [p.strip() for p in re.split(r"\+(?=[A-Za-z])", text)]
    if len(pieces) > 1:
        parts = tuple(_parse_one(p, atoms) for p in pieces)
        return Abstraction(name="+".join(p.name for p in parts), kind="composite", parts=parts)
    return _parse_one(text, atoms)


#: The largest observation index ``@DIMS`` may name (a typo of a huge range is refused
#: before it becomes a list of that many indices).
MAX_DIMENSION = 1_000_000


def _parse_dims(text: str, dims_text: str) -> tuple[int, ...]:
    """``0,1,4-6`` → ``(0, 1, 4, 5, 6)`` (first appearance order, no repeats)."""
    out: list[int] = []
    for part in (p.strip() for p in dims_text.split(",")):
        match = re.fullmatch(r"(\d+)(?:-(\d+))?", part)
        if not match or (match.group(2) and int(match.group(2)) < int(match.group(1))):
            raise ConfigError(
                f"abstraction {text!r}: @DIMS must be comma-separated observation indices or "
                f"ranges (e.g. @0,1,2 or @0-5), got {dims_text!r}"
            )
        low, high = int(match.group(1)), int(match.group(2) or match.group(1))
        if high > MAX_DIMENSION:
            raise ConfigError(
                f"abstraction {text!r}: observation dimension {high} is beyond the largest "
                f"index allowed, {MAX_DIMENSION:,} (an observation has fewer dimensions)"
            )
        out += range(low, high + 1)
    return tuple(dict.fromkeys(out))


def _parse_one(text: str, atoms: Sequence[str] | None) -> Abstraction:
    """One abstraction form (no ``+``)."""
    if text == "exact":
        return Abstraction(name="exact", kind="exact")
    if text == "labels" or text.startswith("labels:"):
        explicit = text[len("labels:") :] if text.startswith("labels:") else ""
        names = tuple(a.strip() for a in explicit.split(",") if a.strip()) if explicit else None
        chosen = names if names is not None else (tuple(atoms) if atoms is not None else None)
        return Abstraction(name=text, kind="labels", atoms=chosen)
    if text.startswith("round:"):
        body, with_action = _parse_suffix(text[len("round:") :])
        if not re.fullmatch(r"-?\d+", body):
            raise ConfigError(
                f"abstraction {text!r}: round:D needs an integer number of decimals D, got "
                f"{body!r}; allowed forms: {ABSTRACTION_FORMS}"
            )
        return Abstraction(name=text, kind="round", decimals=int(body), with_action=with_action)
    if text.startswith("grid:"):
        body, with_action = _parse_suffix(text[len("grid:") :])
        cell_text, at, dims_text = body.partition("@")
        try:
            cell = float(cell_text)
        except ValueError:
            cell = math.nan
        if not (math.isfinite(cell) and cell > 0):
            raise ConfigError(
                f"abstraction {text!r}: grid:CELL needs a positive cell size, got "
                f"{cell_text!r}; allowed forms: {ABSTRACTION_FORMS}"
            )
        if at and not dims_text.strip():
            raise ConfigError(
                f"abstraction {text!r}: '@' needs the observation dimensions after it "
                "(e.g. grid:1@0,1 or grid:1@0-5), or leave out '@' for every dimension"
            )
        dims = _parse_dims(text, dims_text) if dims_text else None
        return Abstraction(name=text, kind="grid", cell=cell, dims=dims, with_action=with_action)
    if text.startswith("bins:"):
        return _parse_bins(text)
    if _TARGET.fullmatch(text):  # a user function, as a config names it
        from ltlsafe.envs.generic.hooks import load_target

        function = load_target("abstraction", text)
        return Abstraction(name=text, kind="function", function=function)
    raise ConfigError(f"unknown abstraction {text!r}; allowed forms: {ABSTRACTION_FORMS}")


def _parse_bins(text: str) -> Abstraction:
    """``bins:N[@DIMS][:obs]``."""
    body, with_action = _parse_suffix(text[len("bins:") :])
    count_text, at, dims_text = body.partition("@")
    if not re.fullmatch(r"\d+", count_text.strip()) or not 1 <= int(count_text) <= MAX_BINS:
        raise ConfigError(
            f"abstraction {text!r}: bins:N needs a whole number of bins N from 1 to "
            f"{MAX_BINS:,}, got {count_text!r}; allowed forms: {ABSTRACTION_FORMS}"
        )
    if at and not dims_text.strip():
        raise ConfigError(
            f"abstraction {text!r}: '@' needs the observation dimensions after it "
            "(e.g. bins:5@0,1 or bins:5@0-5), or leave out '@' for every dimension"
        )
    dims = _parse_dims(text, dims_text) if dims_text else None
    return Abstraction(
        name=text, kind="bins", bins=int(count_text), dims=dims, with_action=with_action
    )


#: ``module:function`` (a user abstraction named in a config or on the command line).
_TARGET = re.compile(r"[A-Za-z_][\w.]*:[A-Za-z_][\w.]*")
