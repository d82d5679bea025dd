"""`ltlsafe check` / `explain` on the inputs of issue 13: long flat chains, NaN signals, a CSV
with a byte-order mark, standard input and paths without an extension (``--format``).

Each case asserts the exit status and the message.
"""

from __future__ import annotations

import io
import json
import os
import sys
from pathlib import Path

import pytest

from ltlsafe.cli import main
from ltlsafe.logic import compile, evaluate, parse
from ltlsafe.logic.export import to_ltlf2dfa, to_prism


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    status = main(argv)
    out, err = capsys.readouterr()
    return status, out, err


def jsonl(path: Path, steps: list[dict[str, object]]) -> str:
    path.write_text("".join(json.dumps(s) + "\n" for s in steps))
    return str(path)


# --------------------------------------------------------------------------- long chains


@pytest.mark.parametrize("op", ["&", "|"])
def test_1500_operand_chain_of_not_collision_checks(
    op: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    formula = f" {op} ".join(["!collision"] * 1500)
    trace = jsonl(tmp_path / "t.jsonl", [{"collision": False}, {"collision": True}])
    status, out, err = run(["check", formula, trace], capsys)
    assert status == 0, err
    assert "verdict:    SATISFIED" in out  # only the first step counts (no G)
    status, out, err = run(["check", f"G ({formula})", trace], capsys)
    assert status == 1 and "verdict:    VIOLATED" in out and "at step 1 (line 2)" in out
    status, out, err = run(["explain", formula], capsys)
    assert status == 0, err
    automata = "1500 (3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, …" if op == "&" else "1 (3 states"
    assert f"automata: {automata}" in out
    assert out.count("!collision") >= 1500 and "prism:    P=? [ " in out


def test_1500_term_sum_and_xor_chain_check(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    trace = jsonl(tmp_path / "t.jsonl", [{"x": 0.001, "a": True}, {"x": 0.002, "a": False}])
    total = " + ".join(["x"] * 1500)
    status, out, err = run(["check", f"G ({total} > 1)", trace], capsys)
    assert status == 0, err
    assert "verdict:    SATISFIED" in out and "margin:     0.5 (minimum" in out
    xor = " xor ".join(["a"] * 1501)  # an odd number of a: a itself
    status, out, err = run(["check", f"G ({xor})", trace], capsys)
    assert status == 1 and "at step 1" in out
    status, out, err = run(["explain", xor], capsys)
    assert (
        status == 0 and "prism:    not exportable: the export of this formula would exceed" in out
    )


def test_long_chains_through_every_pass() -> None:
    f = parse(
        " & ".join(f"G (a{i % 7} -> F<=2 b)" for i in range(1200))
        + " & G ("
        + " - ".join(["x"] * 1200)
        + " < 1)"
    )
    assert parse(str(f)) == f and hash(parse(str(f))) == hash(f)
    assert repr(f).startswith("And(left=And(left=")
    assert len(to_prism(f)) > 10_000
    trace = [{**{f"a{i}": False for i in range(7)}, "b": False, "x": 1.0}] * 3
    assert compile(f).check(trace) == evaluate(f, trace)  # SATISFIED: True == 1
    ors = parse(" | ".join(["c"] * 1500))
    assert to_ltlf2dfa(ors).count("c") == 1500


def test_deep_nesting_is_a_one_line_error(capsys: pytest.CaptureFixture[str]) -> None:
    status, out, err = run(["explain", "X " * 2000 + "a"], capsys)
    assert status == 2 and out == ""
    assert "nested too deeply" in err and len(err.strip().splitlines()) <= 3


# --------------------------------------------------------------------------- NaN signals


@pytest.mark.parametrize("formula", ["G (min_dist < 0.5)", "G !(min_dist >= 0.5)"])
@pytest.mark.parametrize("name", ["t.jsonl", "t.csv"])
def test_nan_signal_is_bad_input_naming_step_and_signal(
    formula: str, name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / name
    if name.endswith(".csv"):
        path.write_text("min_dist\n0.1\nnan\n")
    else:
        path.write_text('{"min_dist": 0.1}\n{"min_dist": NaN}\n')
    status, out, err = run(["check", formula, str(path)], capsys)
    assert status == 2 and out == ""
    assert (
        "step 1 (line 3): signal 'min_dist' is NaN" in err
        if name.endswith(".csv")
        else ("step 1 (line 2): signal 'min_dist' is NaN" in err)
    )
    assert "NaN in a signal is bad input" in err and len(err.strip().splitlines()) == 1


# --------------------------------------------------------------------------- trace input


def test_csv_with_a_utf8_bom_keeps_its_first_column_name(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "excel.csv"
    path.write_bytes(b"\xef\xbb\xbfcollision,min_dist\r\nfalse,1.0\r\ntrue,0.2\r\n")
    status, out, err = run(["check", "G !collision", str(path)], capsys)
    assert status == 1, err
    assert "verdict:    VIOLATED" in out and "at step 1 (line 3)" in out
    bom_jsonl = tmp_path / "bom.jsonl"
    bom_jsonl.write_bytes(b'\xef\xbb\xbf{"collision": false}\n')
    status, out, err = run(["check", "G !collision", str(bom_jsonl)], capsys)
    assert status == 0, err


class _Stdin(io.StringIO):
    """Standard input with a binary ``buffer``, as the real one has."""

    def __init__(self, data: bytes) -> None:
        super().__init__()
        self.buffer = io.BytesIO(data)


def test_csv_and_jsonl_from_standard_input(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(sys, "stdin", _Stdin(b"\xef\xbb\xbfa,x\ntrue,1\nfalse,2\n"))
    status, out, err = run(["check", "G a", "-", "--format", "csv"], capsys)
    assert status == 1, err
    assert "trace:      - (2 steps" in out and "at step 1 (line 3)" in out
    monkeypatch.setattr(sys, "stdin", _Stdin(b'{"a": true}\n{"a": true}\n'))
    status, out, err = run(["check", "G a", "-"], capsys)
    assert status == 0 and "verdict:    SATISFIED" in out


def test_path_without_extension_needs_and_takes_format(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "trace"  # like /dev/fd/63 from <(zcat trace.csv.gz)
    path.write_text("a\n1\n1\n")
    status, out, err = run(["check", "G a", str(path)], capsys)
    assert status == 2 and out == ""
    assert "unknown trace format '(no extension)'" in err and "--format jsonl|json|csv" in err
    status, out, err = run(["check", "G a", str(path), "--format", "csv"], capsys)
    assert status == 0 and "verdict:    SATISFIED" in out
    status, out, err = run(["check", "G a", str(path), "--format", "jsonl"], capsys)
    assert status == 2 and "trace, line 1: not valid JSON" in err


@pytest.mark.skipif(not hasattr(os, "pipe"), reason="needs os.pipe")
def test_process_substitution_style_pipe(capsys: pytest.CaptureFixture[str]) -> None:
    read_fd, write_fd = os.pipe()
    os.write(write_fd, b'{"a": false}\n')
    os.close(write_fd)
    try:
        status, out, err = run(["check", "G a", f"/dev/fd/{read_fd}", "--format", "jsonl"], capsys)
    finally:
        os.close(read_fd)
    assert status == 1 and "verdict:    VIOLATED" in out, err


def test_unknown_format_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["check", "G a", "-", "--format", "yaml"])
    assert exc.value.code == 2
    assert "invalid choice: 'yaml'" in capsys.readouterr().err
