"""PRISM files for a :class:`~ltlsafe.verify.model.dtmc.DTMC`: explicit and PRISM-language.

* PRISM explicit: ``.tra`` (``states transitions`` then ``i j p``), ``.lab`` (``0="init"
  1="done"`` then ``i: 0 1``), ``.srew`` (``states nonzeros`` then ``i r``, one reward
  structure per file, named by a ``# Reward structure "name"`` header as PRISM 4.8+ writes).
  The ``init`` label carries only a *set*, so a DTMC whose initial distribution is not
  uniform on its support cannot be written exactly; call :meth:`DTMC.with_start_state` first.
* PRISM language (``.pm`` + ``.props``): one command per state; for people and for PRISM.
  Parsing it is super-linear in Storm (docs/design.md, "Model checking"), so checkers
  never build models from it.

Separate from :mod:`ltlsafe.verify.model.dtmc`, which holds the chain type and its validation:
file formats are I/O, not part of what a DTMC is. This module imports ``dtmc``, never the
other way round.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from ltlsafe import atomic
from ltlsafe.verify.model.dtmc import DTMC, DTMCError, _check_name

__all__ = [
    "ExplicitFiles",
    "lab_text",
    "read_prism_explicit",
    "srew_text",
    "to_prism_language",
    "tra_text",
    "write_prism_explicit",
    "write_prism_language",
]

_PathLike = str | os.PathLike[str]


def _require_set_initial(dtmc: DTMC, what: str) -> None:
    support = dtmc.initial_states
    if not np.allclose(dtmc.initial[support], 1.0 / support.size, rtol=0, atol=1e-12):
        raise DTMCError(
            f"{what} can only express a set of initial states (uniform), but this DTMC's "
            "initial distribution is not uniform on its support; call "
            "dtmc.with_start_state() first (step-bounded properties then shift by one)"
        )


# ---------------------------------------------------------------------- PRISM explicit
@dataclass(frozen=True)
class ExplicitFiles:
    """Paths written by :func:`write_prism_explicit`."""

    tra: Path
    lab: Path
    srew: dict[str, Path]


def write_prism_explicit(dtmc: DTMC, stem: _PathLike, *, headers: bool = True) -> ExplicitFiles:
    """Write ``stem.tra``, ``stem.lab`` and ``stem.<reward>.srew`` (one per reward).

    Probabilities are written with 17 significant digits, so reading them back gives
    the same floats.

    Args:
        dtmc: the chain.
        stem: path prefix of the files.
        headers: start each ``.srew`` with a ``# Reward structure "name"`` comment
            (PRISM >= 4.8 style; turn off for older readers).

    Returns:
        The paths written.

    Raises:
        DTMCError: if the initial distribution is not uniform on its support.
    """
    _require_set_initial(dtmc, "PRISM's .lab file")
    stem = Path(stem)
    tra, lab = stem.with_name(stem.name + ".tra"), stem.with_name(stem.name + ".lab")
    atomic.write_text(tra, tra_text(dtmc))
    atomic.write_text(lab, lab_text(dtmc))
    srew: dict[str, Path] = {}
    for name in dtmc.rewards:
        path = stem.with_name(f"{stem.name}.{name}.srew")
        atomic.write_text(path, srew_text(dtmc, name, header=headers))
        srew[name] = path
    return ExplicitFiles(tra=tra, lab=lab, srew=srew)


def tra_text(dtmc: DTMC) -> str:
    """The ``.tra`` file contents of ``dtmc``."""
    m = dtmc.transitions
    rows = np.repeat(np.arange(dtmc.n_states), np.diff(m.indptr))
    body = _format_columns(rows, m.indices, m.data)
    return f"{dtmc.n_states} {dtmc.n_transitions}\n{body}"


def lab_text(dtmc: DTMC) -> str:
    """The ``.lab`` file contents of ``dtmc`` (``init`` is label 0)."""
    names = ["init", *dtmc.labels]
    header = " ".join(f'{i}="{name}"' for i, name in enumerate(names))
    masks = [dtmc.initial > 0, *dtmc.labels.values()]
    matrix = np.stack(masks, axis=1)
    lines = [header]
    for state in np.flatnonzero(matrix.any(axis=1)):
        ids = " ".join(str(i) for i in np.flatnonzero(matrix[state]))
        lines.append(f"{state}: {ids}")
    return "\n".join(lines) + "\n"


def srew_text(dtmc: DTMC, name: str, *, header: bool = True) -> str:
    """The ``.srew`` file of ``dtmc``'s reward structure ``name`` (non-zero entries only)."""
    values = dtmc.rewards[name]
    nz = np.flatnonzero(values)
    body = _format_columns(nz, None, values[nz])
    top = f'# Reward structure "{name}"\n# State rewards\n' if header else ""
    return f"{top}{dtmc.n_states} {nz.size}\n{body}"


def read_prism_explicit(
    tra: _PathLike,
    lab: _PathLike,
    srew: _PathLike | Sequence[_PathLike] | Mapping[str, _PathLike] | None = None,
    *,
    dtmc_type: type[DTMC] = DTMC,
) -> DTMC:
    """Read PRISM explicit files as PRISM reads them.

    Args:
        tra: the transitions file.
        lab: the labels file; its ``init`` label gives the initial states (uniform over
            them); ``deadlock`` is dropped (PRISM recomputes it).
        srew: one ``.srew`` path, several, or a mapping name → path. A file's reward
            name is the mapping key, else its ``# Reward structure "name"`` header, else
            the file name's middle part (``m.steps.srew`` → ``steps``), else ``reward``.
        dtmc_type: the class to build (:class:`DTMC` or a subclass).

    Returns:
        The validated chain.

    Raises:
        DTMCError: naming the file and line that is malformed.
    """
    matrix = _read_tra(Path(tra))
    n = matrix.shape[0]
    initial_mask, labels = _read_lab(Path(lab), n)
    if not initial_mask.any():
        raise DTMCError(f'{lab}: no state has the "init" label; PRISM needs an initial state')
    initial = initial_mask / initial_mask.sum()
    rewards: dict[str, np.ndarray] = {}
    items: list[tuple[str | None, Path]]
    if srew is None:
        items = []
    elif isinstance(srew, Mapping):
        items = [(str(k), Path(v)) for k, v in srew.items()]
    elif isinstance(srew, (str, os.PathLike)):
        items = [(None, Path(srew))]
    else:
        items = [(None, Path(p)) for p in srew]
    for given, path in items:
        name, values = _read_srew(path, n)
        name = given or name
        if name in rewards:
            raise DTMCError(f"{path}: reward structure {name!r} given twice")
        rewards[name] = values
    try:
        return dtmc_type(matrix, initial, labels, rewards)
    except DTMCError as exc:
        raise DTMCError(f"{tra}: {exc}") from None


# ---------------------------------------------------------------------- PRISM language
def to_prism_language(dtmc: DTMC, comment: str = "") -> str:
    """The chain as a PRISM-language DTMC module (one command per state).

    Args:
        dtmc: the chain.
        comment: extra header lines (each written as a ``//`` comment), e.g. how to check it.

    Raises:
        DTMCError: if the initial distribution is not uniform on its support.
    """
    _require_set_initial(dtmc, "a PRISM-language file")
    n = dtmc.n_states
    m = dtmc.transitions
    init = dtmc.initial_states
    lines = ["// Generated by ltlsafe: one command per state."]
    lines += [f"// {line}".rstrip() for line in comment.splitlines()]
    lines += ["dtmc", ""]
    if init.size == 1:
        lines += ["module chain", f"  s : [0..{n - 1}] init {int(init[0])};"]
    else:
        lines += ["module chain", f"  s : [0..{n - 1}];"]
    for state in range(n):
        lo, hi = m.indptr[state], m.indptr[state + 1]
        updates = " + ".join(
            f"{_fmt(p)} : (s'={int(j)})" for j, p in zip(m.indices[lo:hi], m.data[lo:hi])
        )
        lines.append(f"  [] s={state} -> {updates};")
    lines += ["endmodule", ""]
    if init.size > 1:
        lines += ["init", "  " + _state_set(init), "endinit", ""]
    for name, mask in dtmc.labels.items():
        lines.append(f'label "{name}" = {_state_set(np.flatnonzero(mask))};')
    lines.append("")
    for name, values in dtmc.rewards.items():
        lines.append(f'rewards "{name}"')
        for rs in np.flatnonzero(values):
            lines.append(f"  s={int(rs)} : {_fmt(values[rs])};")
        if not values.any():  # PRISM rejects an empty rewards block
            lines.append("  true : 0;")
        lines += ["endrewards", ""]
    return "\n".join(lines)


def write_prism_language(
    dtmc: DTMC,
    pm: _PathLike,
    props: _PathLike | None = None,
    properties: Sequence[str] = (),
    *,
    comment: str = "",
) -> None:
    """Write the ``.pm`` model and (if ``props`` is given) the properties, one a line.

    ``comment`` becomes header lines of the ``.pm`` (:func:`to_prism_language`).

    Raises:
        DTMCError: if the initial distribution is not uniform on its support.
    """
    atomic.write_text(pm, to_prism_language(dtmc, comment))
    if props is not None:
        atomic.write_text(props, "".join(f"{p}\n" for p in properties))


# ---------------------------------------------------------------------- formatting helpers
def _fmt(value: float) -> str:
    return repr(float(value))


def _state_set(states: np.ndarray) -> str:
    if states.size == 0:
        return "false"
    return " | ".join(f"s={int(s)}" for s in states)


def _format_columns(rows: np.ndarray, cols: np.ndarray | None, values: np.ndarray) -> str:
    # repr of a Python float is the shortest text that reads back as the same float
    if cols is None:
        return "".join(f"{r} {v!r}\n" for r, v in zip(rows.tolist(), values.tolist()))
    return "".join(
        f"{r} {c} {v!r}\n" for r, c, v in zip(rows.tolist(), cols.tolist(), values.tolist())
    )


# ---------------------------------------------------------------------- readers
def _data_lines(path: Path) -> list[tuple[int, str]]:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise DTMCError(f"cannot read {path}: {exc.strerror or exc}") from None
    return [
        (i + 1, line.strip())
        for i, line in enumerate(text.splitlines())
        if line.strip() and not line.lstrip().startswith("#")
    ]


def _header(path: Path, lines: list[tuple[int, str]], what: str) -> tuple[int, int]:
    if not lines:
        raise DTMCError(f"{path}: empty file; expected a first line '{what}'")
    lineno, text = lines[0]
    parts = text.split()
    if len(parts) != 2 or not all(p.isdigit() for p in parts):
        raise DTMCError(f"{path}:{lineno}: expected '{what}' (two integers), got {text!r}")
    return int(parts[0]), int(parts[1])


def _first_data_line(path: Path) -> list[tuple[int, str]]:
    """The header line alone (as ``_data_lines`` would give it), without reading the rest."""
    try:
        with path.open(encoding="utf-8") as f:
            for i, line in enumerate(f):
                if line.strip() and not line.lstrip().startswith("#"):
                    return [(i + 1, line.strip())]
    except OSError as exc:
        raise DTMCError(f"cannot read {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise DTMCError(f"cannot read {path}: not a UTF-8 text file") from None
    return []


def _read_tra(path: Path) -> sp.csr_array:
    first = _first_data_line(path)
    n, m = _header(path, first, "states transitions")
    _check_tra_counts(path, first[0][0], n, m)
    fast = _fast_table(path, first[0][0], (np.int64, np.int64, np.float64)) if m else None
    if fast is not None and fast[0].size == m:
        rows, cols, vals = fast
        if min(rows.min(), cols.min()) >= 0 and max(rows.max(), cols.max()) < n:
            return sp.csr_array((vals, (rows, cols)), shape=(n, n))
    # Slow path, line by line, to name the offending line.
    lines = _data_lines(path)
    body = lines[1:]
    if len(body) != m:
        raise DTMCError(f"{path}: header says {m} transitions, file has {len(body)}")
    rows = np.empty(m, dtype=np.int64)
    cols = np.empty(m, dtype=np.int64)
    vals = np.empty(m, dtype=np.float64)
    for k, (lineno, text) in enumerate(body):
        parts = text.split()
        try:
            if len(parts) != 3:
                raise ValueError
            rows[k], cols[k], vals[k] = int(parts[0]), int(parts[1]), float(parts[2])
        except ValueError:
            raise DTMCError(
                f"{path}:{lineno}: expected 'source target probability', got {text!r}"
            ) from None
        if not (0 <= rows[k] < n and 0 <= cols[k] < n):
            raise DTMCError(f"{path}:{lineno}: state index out of range 0..{n - 1} in {text!r}")
    return sp.csr_array((vals, (rows, cols)), shape=(n, n))


def _check_tra_counts(path: Path, lineno: int, n: int, m: int) -> None:
    """Refuse header counts the file cannot hold, before anything of their size is allocated.

    Every transition takes a line of at least five bytes (``0 1 1``), and every state of a
    DTMC has a transition (its row sums to 1), so ``n <= m <= size / 5``: a header that asks
    for more (``2000000000 4`` in a five-line file) would otherwise have numpy allocate
    gigabytes for a matrix of that many rows before the lines are counted.
    """
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise DTMCError(f"cannot read {path}: {exc.strerror or exc}") from None
    if m > size // 5:
        raise DTMCError(
            f"{path}:{lineno}: header says {m} transitions, but a file of {size} bytes holds "
            f"at most {size // 5} transition lines"
        )
    if n > m:
        raise DTMCError(
            f"{path}:{lineno}: header says {n} states but only {m} transitions; every state "
            f"of a DTMC needs at least one transition"
        )


def _fast_table(path: Path, skip: int, dtypes: tuple[type, ...]) -> tuple[np.ndarray, ...] | None:
    """The data lines after ``skip`` lines as columns, or None if anything looks off.

    pandas' C parser reads millions of lines per second; on any irregularity the caller
    falls back to the line-by-line reader, which names the offending line.
    """
    import pandas as pd

    try:
        frame = pd.read_csv(
            path,
            sep=r"\s+",
            header=None,
            skiprows=skip,
            comment="#",
            dtype={i: t for i, t in enumerate(dtypes)},
            engine="c",
        )
    except (ValueError, pd.errors.ParserError, pd.errors.EmptyDataError, OverflowError):
        return None
    if frame.shape[1] != len(dtypes) or frame.isna().to_numpy().any():
        return None
    return tuple(frame[i].to_numpy() for i in range(len(dtypes)))


_LAB_HEADER = re.compile(r'\s*(\d+)\s*=\s*"([^"]*)"')


def _read_lab(path: Path, n: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    lines = _data_lines(path)
    if not lines:
        raise DTMCError(f'{path}: empty file; expected a first line like 0="init" 1="done"')
    lineno, header = lines[0]
    names: dict[int, str] = {}
    pos = 0
    while pos < len(header):
        match = _LAB_HEADER.match(header, pos)
        if not match:
            if header[pos:].strip() == "":
                break
            raise DTMCError(f'{path}:{lineno}: expected index="name" pairs, got {header[pos:]!r}')
        index, name = int(match.group(1)), match.group(2)
        if index in names:
            raise DTMCError(
                f'{path}:{lineno}: label index {index} appears twice in the header ("{names[index]}" '
                f'and "{name}"); give every label its own index'
            )
        names[index] = name
        pos = match.end()
    if "init" not in names.values():
        raise DTMCError(f'{path}:{lineno}: no "init" label in the header {header!r}')
    masks = {i: np.zeros(n, dtype=bool) for i in names}
    for lineno, text in lines[1:]:
        state_text, sep, ids_text = text.partition(":")
        try:
            if not sep:
                raise ValueError
            state = int(state_text)
            ids = [int(x) for x in ids_text.split()]
        except ValueError:
            raise DTMCError(f"{path}:{lineno}: expected 'state: label ids', got {text!r}") from None
        if not 0 <= state < n:
            raise DTMCError(f"{path}:{lineno}: state {state} out of range 0..{n - 1}")
        for i in ids:
            if i not in masks:
                raise DTMCError(f"{path}:{lineno}: label index {i} is not in the header")
            masks[i][state] = True
    initial = np.zeros(n, dtype=bool)
    labels: dict[str, np.ndarray] = {}
    for i, name in names.items():
        if name == "init":
            initial = masks[i]
        elif name != "deadlock":
            _check_name("label", name)
            labels[name] = masks[i]
    return initial, labels


_REWARD_HEADER = re.compile(r'#\s*Reward structure\s+"([^"]*)"')


def _read_srew(path: Path, n: int) -> tuple[str, np.ndarray]:
    first = _first_data_line(path)
    name = None
    with path.open(encoding="utf-8") as f:  # the name header comes before the data
        for raw in f:
            match = _REWARD_HEADER.match(raw.strip())
            if match:
                name = match.group(1)
                break
            if raw.strip() and not raw.lstrip().startswith("#"):
                break
    if not name:
        parts = path.name.split(".")
        name = parts[-2] if len(parts) >= 3 else "reward"
    _check_name("reward", name)
    states, nz = _header(path, first, "states nonzeros")
    if states != n:
        raise DTMCError(f"{path}: header says {states} states, the .tra file has {n}")
    if nz > n:
        raise DTMCError(f"{path}: header says {nz} non-zero rewards, more than the {n} states")
    values = np.zeros(n)
    fast = _fast_table(path, first[0][0], (np.int64, np.float64)) if nz else None
    if fast is not None and fast[0].size == nz and fast[0].min() >= 0 and fast[0].max() < n:
        values[fast[0]] = fast[1]
        return name, _checked_rewards(path, values)
    lines = _data_lines(path)
    body = lines[1:]
    if len(body) != nz:
        raise DTMCError(f"{path}: header says {nz} non-zero rewards, file has {len(body)}")
    for lineno, text in body:
        parts = text.split()
        try:
            if len(parts) != 2:
                raise ValueError
            state, value = int(parts[0]), float(parts[1])
        except ValueError:
            raise DTMCError(f"{path}:{lineno}: expected 'state reward', got {text!r}") from None
        if not 0 <= state < n:
            raise DTMCError(f"{path}:{lineno}: state {state} out of range 0..{n - 1}")
        values[state] = value
    return name, _checked_rewards(path, values)


def _checked_rewards(path: Path, values: np.ndarray) -> np.ndarray:
    """``values``, or a :class:`DTMCError` naming the ``.srew`` file and the first bad state
    (a negative reward used to be reported against the ``.tra`` file)."""
    bad = np.flatnonzero(~np.isfinite(values) | (values < 0))
    if bad.size:
        state = int(bad[0])
        raise DTMCError(
            f"{path}: state {state} has reward {values[state]:g}; state rewards must be finite "
            f"and >= 0 (Storm's and PRISM's expected-reward checks need them so; "
            f"{bad.size} state(s) break this)"
        )
    return values
