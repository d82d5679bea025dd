"""``ltlsafe check`` and ``ltlsafe explain``: the temporal logic on the command line.

``check FORMULA TRACE`` runs a recorded trace (JSON Lines or CSV, one step per line) through
the compiled monitor and prints the verdict, the first violating step, the violation count
and, for formulas with numeric predicates, the robustness margin. Exit status: 0 satisfied,
1 violated, 3 pending (a truncated trace with open obligations), 2 bad input.

``explain FORMULA`` prints the canonical formula, its atoms and signals, the automata the
monitor compiles it into, and its PRISM/Storm export.

Registration only touches argparse; numpy and the compiler are imported by the handlers.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ltlsafe.errors import LabelError, LtlsafeError

if TYPE_CHECKING:
    from ltlsafe.logic.syntax import Formula

__all__ = ["read_trace", "register"]

EXIT_SATISFIED, EXIT_VIOLATED, EXIT_BAD_INPUT, EXIT_PENDING = 0, 1, 2, 3

Step = dict[str, Any]


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``check`` and ``explain`` sub-commands."""
    check = subparsers.add_parser(
        "check",
        help="check a recorded trace against an LTL formula",
        description=(
            "Check a recorded trace against an LTL formula (finite-trace semantics: docs/logic.md). "
            "Exit status: 0 satisfied, 1 violated, 3 pending (truncated prefix), 2 bad input."
        ),
    )
    check.add_argument("formula", help="the formula, e.g. 'G !collision & G (min_dist >= 0.5)'")
    check.add_argument(
        "trace",
        help="trace file: .jsonl/.ndjson (one JSON object per step), .json (an array of "
        "objects, or JSON Lines), .csv (a header row of label names), or '-' for standard "
        "input (JSON Lines unless --format says otherwise)",
    )
    check.add_argument(
        "--format",
        choices=FORMATS,
        help="the trace's format when its name does not say (standard input, or a path "
        "without a .jsonl/.json/.csv extension such as a process substitution); default "
        "from the extension, jsonl for '-'",
    )
    check.add_argument(
        "--truncated",
        action="store_true",
        help="the trace is a prefix cut by a step limit, not a complete episode: open "
        "obligations are pending (exit 3) instead of violated",
    )
    check.set_defaults(handler=_bounded_depth(run_check))

    explain = subparsers.add_parser(
        "explain",
        help="show how a formula is parsed, compiled and exported",
        description="Print the canonical formula, its atoms and signals, the automata sizes "
        "and the PRISM/Storm export.",
    )
    explain.add_argument("formula", help="the formula to explain")
    explain.set_defaults(handler=_bounded_depth(run_explain))


# --------------------------------------------------------------------------- trace files


def _csv_value(text: str) -> bool | int | float | str | None:
    """A CSV cell: true/false (any case), an int, a float, '' (missing) or other text."""
    s = text.strip()
    if not s:
        return None
    low = s.lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return int(s)
    except ValueError:
        pass
    try:
        return float(s)
    except ValueError:
        return s  # text in a column the formula does not read is fine


def _json_lines(lines: Iterator[str], source: str) -> tuple[list[Step], list[int]]:
    steps: list[Step] = []
    line_numbers: list[int] = []
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            obj = json.loads(line)
        except json.JSONDecodeError as exc:
            raise LtlsafeError(
                f"{source}, line {number}: not valid JSON ({exc.msg} at column {exc.colno}); "
                'each line must be one JSON object, e.g. {"collision": false}'
            ) from None
        if not isinstance(obj, dict):
            raise LtlsafeError(
                f"{source}, line {number}: expected a JSON object (one step, label -> value), "
                f"got {type(obj).__name__}"
            )
        steps.append(obj)
        line_numbers.append(number)
    return steps, line_numbers


#: Trace formats by name (``--format``) and the file extensions that imply them.
FORMATS = ("jsonl", "json", "csv")
_SUFFIX_FORMAT = {".jsonl": "jsonl", ".ndjson": "jsonl", ".json": "json", ".csv": "csv"}


def _read_text(path: str) -> str:
    """The text of a trace file or of standard input (``-``), without a UTF-8 BOM."""
    try:
        if path == "-":
            buffer = getattr(sys.stdin, "buffer", None)
            raw = buffer.read() if buffer is not None else sys.stdin.read().encode("utf-8")
            return raw.decode("utf-8-sig")
        # utf-8-sig: a byte-order mark (Excel writes one) is not part of the first name
        return Path(path).read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        where = "standard input" if path == "-" else f"trace file {path!r}"
        raise LtlsafeError(f"cannot read {where}: {reason}") from None


def read_trace(path: str, fmt: str | None = None) -> tuple[list[Step], list[int]]:
    """Read a trace file into steps (label name -> value) and each step's line number.

    Args:
        path: A ``.jsonl``/``.ndjson``/``.json``/``.csv`` file, or ``-`` for standard input.
        fmt: ``jsonl``, ``json`` or ``csv``; default: from the extension (``-``: ``jsonl``).
            Needed for a path without a known extension (e.g. ``<(zcat trace.csv.gz)``).

    Raises:
        LtlsafeError: the file cannot be read, has an unknown extension and no ``fmt``, a
            malformed line (the message gives its number) or no steps.
    """
    source = "<stdin>" if path == "-" else path
    if fmt is None:
        suffix = Path(path).suffix.lower()
        fmt = "jsonl" if path == "-" else _SUFFIX_FORMAT.get(suffix)
        if fmt is None:
            raise LtlsafeError(
                f"unknown trace format {suffix or '(no extension)'!r} of {path!r}: use .jsonl "
                "(JSON Lines, one object per step), .json or .csv, or say which with "
                "--format jsonl|json|csv"
            )
    elif fmt not in FORMATS:
        raise LtlsafeError(f"--format: unknown trace format {fmt!r}; allowed: {', '.join(FORMATS)}")
    text = _read_text(path)
    if fmt == "csv":
        steps, numbers = _csv_rows(text, source)
    elif fmt == "json" and text.lstrip().startswith("["):
        steps, numbers = _json_array(text, source)
    else:
        steps, numbers = _json_lines(iter(text.splitlines()), source)
    if not steps:
        raise LtlsafeError(
            f"trace {path!r} has no steps: a verdict is never given on an empty trace"
        )
    return steps, numbers


def _json_array(text: str, path: str) -> tuple[list[Step], list[int]]:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise LtlsafeError(f"{path}, line {exc.lineno}: not valid JSON ({exc.msg})") from None
    if not all(isinstance(s, dict) for s in data):
        raise LtlsafeError(f"{path}: a .json trace must be an array of objects (one per step)")
    return list(data), [0] * len(data)


def _csv_rows(text: str, path: str) -> tuple[list[Step], list[int]]:
    reader = csv.reader(text.splitlines())
    header = next(reader, None)
    if not header:
        return [], []
    names = [h.strip() for h in header]
    steps: list[Step] = []
    numbers: list[int] = []
    for row in reader:
        if not any(cell.strip() for cell in row):
            continue
        if len(row) != len(names):
            raise LtlsafeError(
                f"{path}, line {reader.line_num}: {len(row)} values for {len(names)} columns "
                f"({', '.join(names)})"
            )
        steps.append({n: v for n, v in zip(names, map(_csv_value, row)) if v is not None})
        numbers.append(reader.line_num)
    return steps, numbers


# --------------------------------------------------------------------------- formula facts


def _names(f: Formula) -> tuple[set[str], set[str]]:
    """Boolean atom names and numeric signal names of a formula (no recursion: long chains)."""
    from ltlsafe.logic.syntax import Arith, Atom, Const, Neg, Num, Predicate, Signal

    atoms: set[str] = set()
    signals: set[str] = set()
    stack: list[Any] = [f]
    while stack:
        g = stack.pop()
        if isinstance(g, Atom):
            atoms.add(g.name)
        elif isinstance(g, Signal):
            signals.add(g.name)
        elif isinstance(g, (Const, Num)):
            continue
        elif isinstance(g, (Predicate, Arith)) or hasattr(g, "left"):
            stack += [g.left, g.right]
        elif isinstance(g, Neg) or hasattr(g, "operand"):
            stack.append(g.operand)
    return atoms, signals


def _validate(
    steps: Sequence[Step], lines: Sequence[int], atoms: set[str], signals: set[str]
) -> None:
    """Every step has every label the formula reads, of the right type (clear messages)."""
    have = sorted({k for s in steps for k in s})
    for i, step in enumerate(steps):
        where = f"step {i}" + (f" (line {lines[i]})" if lines[i] else "")
        for name in sorted(atoms | signals):
            if name not in step:
                raise LabelError(
                    f"{where} has no label {name!r}, which the formula reads; labels in the "
                    f"trace: {', '.join(have) if have else '(none)'}"
                )
            value = step[name]
            numeric = isinstance(value, (int, float))  # bool is an int: fine for both
            if name in atoms and not (isinstance(value, bool) or value in (0, 1)):
                raise LtlsafeError(
                    f"{where}: atom {name!r} is {value!r}; an atom needs true/false (or 0/1)"
                )
            if name in signals and not numeric:
                raise LtlsafeError(f"{where}: signal {name!r} is {value!r}; it needs a number")
            if name in signals and value != value:  # the one rule (docs/logic.md)
                raise LtlsafeError(
                    f"{where}: signal {name!r} is NaN; NaN in a signal is bad input (no "
                    "comparison with it has a truth value). Replace it by a number or drop "
                    "the step"
                )


# --------------------------------------------------------------------------- handlers


def _compile(text: str) -> tuple[Formula, Any]:
    from ltlsafe.logic import compile as compile_monitor
    from ltlsafe.logic.parser import parse

    formula = parse(text)
    return formula, compile_monitor(formula)


def _bounded_depth(handler: Any) -> Any:
    """Turn a RecursionError into a one-line error (exit 2).

    Flat chains of thousands of ``&``, ``|``, ``xor``, ``+`` … are handled without recursion
    and nesting is bounded by the parser; this is the net for whatever else a formula could
    nest deeply enough to reach Python's recursion limit.
    """

    def run(args: argparse.Namespace) -> int:
        try:
            result: int = handler(args)
        except RecursionError:
            raise LtlsafeError(
                "the formula is nested too deeply to process (Python's recursion limit); "
                "use fewer nested operators, e.g. a flat conjunction instead of nested ones"
            ) from None
        return result

    run.__doc__ = handler.__doc__
    return run


def run_check(args: argparse.Namespace) -> int:
    """Handler of ``ltlsafe check``; returns the exit status."""
    from ltlsafe.logic import Verdict

    formula, monitor = _compile(args.formula)
    steps, lines = read_trace(args.trace, getattr(args, "format", None))
    atoms, signals = _names(formula)
    _validate(steps, lines, atoms, signals)

    # Step by step, as online (the single-environment step, plain Python): the first step
    # whose verdict becomes VIOLATED is a bad prefix.
    state = monitor.reset_one()
    first_violation: int | None = None
    violations = 0
    worst_margin, worst_step = math.inf, -1
    for i, step in enumerate(steps):
        state, verdict, count = monitor.step_one(state, step)
        violations += count
        if first_violation is None and verdict == Verdict.VIOLATED:
            first_violation = i
        if signals:
            m = monitor.margin_one(step)
            if m != m:  # a computed NaN (0/0): the margin is undefined from here on
                if worst_margin == worst_margin:
                    worst_margin, worst_step = m, i
            elif m < worst_margin:
                worst_margin, worst_step = m, i
    final = Verdict(monitor.final_one(state, truncated=args.truncated))

    kind = "truncated prefix" if args.truncated else "complete episode"
    print(f"formula:    {formula}")
    print(f"trace:      {args.trace} ({len(steps)} steps, {kind})")
    print(f"verdict:    {final.name}")
    if first_violation is not None:
        where = f" (line {lines[first_violation]})" if lines[first_violation] else ""
        print(f"violated:   at step {first_violation}{where}, counting from 0")
    elif final == Verdict.VIOLATED:
        print(f"violated:   at the end (step {len(steps) - 1}): an obligation was never met")
    # On a complete trace, obligations still open at the end (a request whose deadline runs
    # past the last step) are violations too; on a prefix they are merely pending.
    at_end = 0 if args.truncated else monitor.final_violations_one(state)
    detail = f" ({violations} online, {at_end} open at the end)" if at_end else ""
    print(f"violations: {violations + at_end}{detail}")
    if signals:
        print(f"margin:     {worst_margin:g} (minimum over the trace, at step {worst_step})")
    if final == Verdict.SATISFIED:
        return EXIT_SATISFIED
    return EXIT_VIOLATED if final == Verdict.VIOLATED else EXIT_PENDING


def run_explain(args: argparse.Namespace) -> int:
    """Handler of ``ltlsafe explain``; returns 0 (2 on a malformed formula)."""
    from ltlsafe.logic.export import to_prism

    formula, monitor = _compile(args.formula)
    atoms, signals = _names(formula)
    states = list(monitor.n_states)
    print(f"formula:  {formula}")
    print(f"atoms:    {', '.join(sorted(atoms)) or '(none)'}")
    print(f"signals:  {', '.join(sorted(signals)) or '(none)'}")
    shown = ", ".join(map(str, states[:12])) + (", …" if len(states) > 12 else "")
    print(
        f"automata: {len(states)} ({shown} states"
        f"{' respectively' if len(states) > 1 else ''}; one per top-level conjunct)"
    )
    try:
        prism = f"P=? [ {to_prism(formula)} ]"
        if signals:
            prism += f"   (the model must declare {', '.join(sorted(signals))})"
    except LtlsafeError as exc:
        prism = f"not exportable: {exc}"
    print(f"prism:    {prism}")
    return 0
