"""Exact integer codes for the distinct rows of a few columns, without a Python row loop.

:func:`factorize_rows` is what every abstraction keys its rows with (and what the trajectory
chain splits states by): each row's key columns are packed into 64-bit words, hashed in
numpy, the hashes factorised by :func:`pandas.factorize`, and every row compared with its
code's first row, so that a hash collision cannot merge two states.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np
import pandas as pd

from ltlsafe.errors import ConfigError

__all__ = ["factorize_rows"]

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
