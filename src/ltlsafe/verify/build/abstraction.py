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
``labels`` or ``labels:A,B,…``
    The valuation of the spec's Boolean atoms (the ``label:<atom>`` columns; all Boolean
    label columns when the atoms are not known) × the monitor's automaton state (the
    ``monitor_*`` columns) *before* the step: labels and monitor state are recorded after
    each step, so a row's key is the previous row's (an episode's first row has its own key:
    no label, monitor state -1).

``round`` and ``grid`` accept a suffix ``:obs`` (``round:2:obs``, ``grid:1.0@0,1:obs``) that
drops the action from the key, a further coarsening. ``DIMS`` may hold ranges (``@0-5,9``).
``A+B+…`` keeps the key columns of every part: ``grid:2@0-5:obs+grid:1@6-18:obs+labels:collision``
is each robot's 2-unit grid cell, the seat flags and the collision label (with the monitor
state). A Python callable ``f(df) -> keys`` (one integer per row) is a user abstraction.

Keys are computed without a Python loop over rows: each row's key columns are hashed to 64
bits in numpy, the hashes factorised by :func:`pandas.factorize`, and every row is compared
with its key's first row so that a hash collision cannot merge two states
(:func:`factorize_rows`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ltlsafe.errors import ConfigError, LtlsafeError
from ltlsafe.rundir.trajectories import episode_starts, trajectory_columns

#: A user abstraction: the trajectory table → one integer key per row.
KeyFunction = Callable[[pd.DataFrame], np.ndarray]

ABSTRACTION_FORMS = (
    "exact, round:D, grid:CELL[@DIMS], labels[:A,B,...] (round/grid take :obs), "
    "A+B+... of these, or module:function (the table -> one integer key per row)"
)


_MIX_1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX_2 = np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_SHIFT_29 = np.uint64(29)
_SHIFT_32 = np.uint64(32)


def _columns(blocks: Sequence[np.ndarray]) -> list[np.ndarray]:
    """Split 1-D/2-D inputs into a list of 1-D columns."""
    cols: list[np.ndarray] = []
    for block in blocks:
        b = np.asarray(block)
        cols.extend([b] if b.ndim == 1 else [b[:, j] for j in range(b.shape[1])])
    return cols


_UINT = {1: np.uint8, 2: np.uint16, 4: np.uint32, 8: np.uint64}


def _width(col: np.ndarray) -> int:
    """Bytes of one value of a key column (bool counts as one byte)."""
    if col.dtype.kind == "b":
        return 1
    if col.dtype.kind not in "iuf" or col.dtype.itemsize not in _UINT:
        raise ConfigError(f"abstraction key columns must be numeric or bool, got {col.dtype}")
    return int(col.dtype.itemsize)


def _bits(col: np.ndarray) -> np.ndarray:
    """The value bits of a 1-D column as unsigned integers of the same width."""
    width = _width(col)
    if col.dtype.kind == "f":
        col = col + col.dtype.type(0)  # -0.0 + 0.0 == +0.0: one key for both zeros
    elif col.dtype.kind == "b":
        col = col.view(np.uint8)
    return np.ascontiguousarray(col).view(_UINT[width])


def _layout(columns: Sequence[np.ndarray]) -> list[list[tuple[int, int]]]:
    """Pack the columns into 64-bit words: per word, (column index, byte offset) pairs.

    Columns are taken widest first, so every column lands at an offset that is a multiple of
    its own width (widths are powers of two): each column can then be written into a word
    buffer through an aligned, strided view, with no shifting and no 64-bit temporaries.
    """
    order = sorted(range(len(columns)), key=lambda j: -_width(columns[j]))
    words: list[list[tuple[int, int]]] = []
    used = 8
    for j in order:
        width = _width(columns[j])
        if used + width > 8:
            words.append([])
            used = 0
        words[-1].append((j, used))
        used += width
    return words


def _fill_word(
    buffer: np.ndarray, columns: Sequence[np.ndarray], slots: list[tuple[int, int]]
) -> None:
    """Write one word's columns into ``buffer`` ((n,) uint64) at their byte offsets."""
    if sum(_width(columns[j]) for j, _ in slots) < 8:
        buffer[:] = 0  # unused bytes must not carry the previous word's values
    for j, offset in slots:
        col = columns[j]
        width = _width(col)
        lanes = buffer.view(_UINT[width]).reshape(len(buffer), 8 // width)
        if col.dtype.kind == "f":
            # Written through a float view so that -0.0 + 0.0 == +0.0 happens in place.
            target = buffer.view(col.dtype).reshape(len(buffer), 8 // width)[:, offset // width]
            np.add(col, col.dtype.type(0), out=target)
        else:
            src = col.view(np.uint8) if col.dtype.kind == "b" else col
            lanes[:, offset // width] = src.view(_UINT[width])


def _iter_words(columns: Sequence[np.ndarray]) -> Iterator[np.ndarray]:
    """Each row's key bits as 64-bit words, yielded one word (1-D uint64) at a time.

    Equal rows give equal words and distinct rows distinct word sequences (bitwise, with
    -0.0 as 0.0). The yielded array is one reused buffer: consume it before the next word.
    """
    buffer = np.empty(len(columns[0]), dtype=np.uint64)
    for slots in _layout(columns):
        _fill_word(buffer, columns, slots)
        yield buffer


def _key_width(columns: Sequence[np.ndarray]) -> int:
    return sum(8 * _width(c) for c in columns)


def _xor_word(
    h: np.ndarray, columns: Sequence[np.ndarray], slots: list[tuple[int, int]], scratch: np.ndarray
) -> None:
    """``h ^= word`` for one packed word, column by column through aligned lane views of
    ``h`` (no word buffer is materialised: one strided read-modify-write per column)."""
    n = len(h)
    for j, offset in slots:
        col = columns[j]
        width = _width(col)
        if col.dtype.kind == "f":
            # -0.0 + 0.0 == +0.0 (one key for both zeros), computed into reused scratch memory.
            src = np.add(col, col.dtype.type(0), out=scratch[: n * width].view(col.dtype))
        else:
            src = col.view(np.uint8) if col.dtype.kind == "b" else col
        lane = h.view(_UINT[width]).reshape(n, 8 // width)[:, offset // width]
        np.bitwise_xor(lane, src.view(_UINT[width]), out=lane)


def _hash_rows(columns: Sequence[np.ndarray]) -> np.ndarray:
    """A 64-bit hash of every row: multiply-xorshift per packed word, splitmix finaliser.

    The multiply carries a word's bits upwards and the xorshift brings the high bits back
    down, after *every* word (mixing only every other word measurably collided on rounded
    Serving observations). Quality only matters for speed: :func:`factorize_rows` resolves
    collisions exactly. All arithmetic is in place on preallocated arrays, one memory pass
    per operation.
    """
    n = len(columns[0])
    h = np.full(n, _GOLDEN, dtype=np.uint64)
    tmp = np.empty(n, dtype=np.uint64)
    scratch = np.empty(8 * n, dtype=np.uint8)
    with np.errstate(over="ignore"):
        for slots in _layout(columns):
            _xor_word(h, columns, slots, scratch)
            np.multiply(h, _MIX_1, out=h)
            np.right_shift(h, _SHIFT_29, out=tmp)
            np.bitwise_xor(h, tmp, out=h)
        np.multiply(h, _MIX_2, out=h)
        np.right_shift(h, _SHIFT_32, out=tmp)
        np.bitwise_xor(h, tmp, out=h)
    return h


def _factorize_exact(columns: Sequence[np.ndarray]) -> np.ndarray:
    """Collision-free fallback: factorise column by column, combining codes pairwise."""
    codes = np.zeros(len(columns[0]), dtype=np.int64)
    for col in columns:
        c, uniques = pd.factorize(col, use_na_sentinel=False)
        # codes and c are both < n, so the mixed code fits in int64 for any realistic n;
        # re-densify after every column to keep it small.
        combined = codes * max(len(uniques), 1) + c.astype(np.int64)
        codes = pd.factorize(combined)[0].astype(np.int64)
    return codes


def factorize_rows(blocks: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Give every distinct row of the given columns a dense integer code, without a row loop.

    Rows are packed into 64-bit words, hashed (vectorised over the words) and the hashes
    factorised by :func:`pandas.factorize`; then every row's words are compared with its
    code's first row, so a hash collision is detected (and the exact column-by-column
    method used instead): the result is exact, not probabilistic. Equality is bitwise,
    except that -0.0 equals 0.0.

    Args:
        blocks: equal-length arrays, each 1-D (one column) or 2-D ``(n, k)`` (k columns);
            a row is the tuple of all their values.

    Returns:
        ``(codes, first)``: ``codes`` (n,) int64 in ``0 … k-1``, numbered in order of first
        appearance; ``first`` (k,) the row index of each code's first appearance.
    """
    if not len(blocks):
        raise ValueError("factorize_rows needs at least one column")
    columns = _columns(blocks)
    n = len(columns[0])
    if n == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    if _key_width(columns) <= 64:  # the whole key fits in one word: factorise it directly
        word = next(iter(_iter_words(columns)))  # a fresh buffer: nothing else uses it
        codes = pd.factorize(word, size_hint=n)[0].astype(np.int64, copy=False)
        return codes, _first_occurrence(codes)
    codes = pd.factorize(_hash_rows(columns), size_hint=n)[0].astype(np.int64, copy=False)
    is_first = _is_first(codes)
    if _same_rows(columns, codes, is_first):
        return codes, np.flatnonzero(is_first)
    # A 64-bit hash collision merged two distinct rows: astronomically rare, but the
    # result must be exact, so redo it without hashing.
    codes = _factorize_exact(columns)
    return codes, _first_occurrence(codes)


def _same_rows(columns: Sequence[np.ndarray], codes: np.ndarray, is_first: np.ndarray) -> bool:
    """Whether every row equals its code's first row (so no collision merged two keys).

    Only rows that share a code with an earlier row can hide a collision: those (few, when
    most keys are distinct) are compared with their code's first row, value by value.
    """
    first = np.flatnonzero(is_first)
    later = np.flatnonzero(~is_first)
    rep = first[codes[later]]
    return all(np.array_equal(_bits(c[rep]), _bits(c[later])) for c in columns)


def _first_occurrence(codes: np.ndarray) -> np.ndarray:
    return np.flatnonzero(_is_first(codes)).astype(np.int64, copy=False)


def _is_first(codes: np.ndarray) -> np.ndarray:
    # pandas numbers codes by first appearance, so a row is its code's first visit exactly
    # where the running maximum of the codes grows.
    new = np.empty(len(codes), dtype=bool)
    new[0] = True
    np.greater(codes[1:], np.maximum.accumulate(codes)[:-1], out=new[1:])
    return new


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
        if self.kind in ("exact", "round", "grid"):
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
                out[c] = x
            if self.with_action:
                for c in groups.actions:
                    out[c] = df[c].to_numpy()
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
    if _TARGET.fullmatch(text):  # a user function, as a config names it
        from ltlsafe.envs.generic.hooks import load_target

        function = load_target("abstraction", text)
        return Abstraction(name=text, kind="function", function=function)
    raise ConfigError(f"unknown abstraction {text!r}; allowed forms: {ABSTRACTION_FORMS}")


#: ``module:function`` (a user abstraction named in a config or on the command line).
_TARGET = re.compile(r"[A-Za-z_][\w.]*:[A-Za-z_][\w.]*")
