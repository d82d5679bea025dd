"""``ltlsafe mc`` on hostile or damaged PRISM files: exit 2, one line, nothing allocated."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from ltlsafe.cli import main as cli_main

LAB = '0="init" 1="done"\n0: 0\n1: 1\n'


def main(argv: list[str]) -> int:
    """``ltlsafe mc ARGV``."""
    return cli_main(["mc", *argv])


def _run(tmp_path: Path, tra: str, lab: str = LAB, prop: str = 'P=? [F "done"]') -> list[str]:
    (tmp_path / "m.tra").write_text(tra)
    (tmp_path / "m.lab").write_text(lab)
    return ["--tra", str(tmp_path / "m.tra"), "--lab", str(tmp_path / "m.lab"), "--prop", prop]


def _one_line(capsys: pytest.CaptureFixture[str]) -> str:
    out = capsys.readouterr()
    assert out.out == "" and "Traceback" not in out.err and out.err.count("\n") == 1, out.err
    assert out.err.startswith("ltlsafe mc: error: ")
    return out.err


@pytest.mark.parametrize("states", [2_000_000_000, 30_000_000])
def test_a_state_count_the_file_cannot_hold(tmp_path, capsys, states: int) -> None:
    argv = _run(tmp_path, f"{states} 4\n0 1 1\n1 1 1\n0 0 0\n1 0 0\n")
    assert main(argv) == 2
    err = _one_line(capsys)
    assert f"m.tra:1: header says {states} states but only 4 transitions" in err


def test_a_transition_count_the_file_cannot_hold(tmp_path, capsys) -> None:
    argv = _run(tmp_path, "2 2000000000\n0 1 1\n1 1 1\n")
    assert main(argv) == 2
    assert "header says 2000000000 transitions, but a file of" in _one_line(capsys)


@pytest.mark.slow
def test_the_huge_header_is_refused_under_a_small_memory_limit(tmp_path) -> None:
    # Before, numpy asked for 14.9 GiB; now nothing of the header's size is allocated, so the
    # command gives its one-line error within 1.5 GiB of address space (imports included).
    argv = _run(tmp_path, "2000000000 4\n0 1 1\n1 1 1\n0 0 0\n1 0 0\n")
    script = (
        "import resource, sys\n"
        "limit = 1536 * 2**20\n"
        "resource.setrlimit(resource.RLIMIT_AS, (limit, limit))\n"
        "from ltlsafe.cli import main\n"
        "sys.exit(main(['mc', *sys.argv[1:]]))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script, *argv, "--backend", "builtin"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    if "MemoryError" in done.stderr and "import" in done.stderr:
        pytest.skip("the interpreter cannot import numpy/scipy under this memory limit here")
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr and "header says 2000000000 states" in done.stderr


def test_a_label_index_given_twice(tmp_path, capsys) -> None:
    argv = _run(tmp_path, "2 2\n0 1 1\n1 1 1\n", lab='0="init" 0="done"\n0: 0\n1: 0\n')
    assert main(argv) == 2
    err = _one_line(capsys)
    assert 'label index 0 appears twice in the header ("init" and "done")' in err
    assert 'no "init" label' not in err


def test_more_rewards_than_states(tmp_path, capsys) -> None:
    argv = _run(tmp_path, "2 2\n0 1 1\n1 1 1\n")
    srew = tmp_path / "m.srew"
    srew.write_text("2 3\n0 1\n1 1\n0 2\n")
    assert main([*argv, "--srew", str(srew)]) == 2
    assert "header says 3 non-zero rewards, more than the 2 states" in _one_line(capsys)


@pytest.mark.parametrize(
    ("prop", "operator"), [('P=? [F X "done"]', "X"), ('P=? [G F "done"]', "F")]
)
def test_a_nested_path_operator_is_named_as_such(tmp_path, capsys, prop: str, operator: str):
    argv = _run(tmp_path, "2 2\n0 1 1\n1 1 1\n", prop=prop)
    assert main(argv) == 2
    err = _one_line(capsys)
    assert f"nested path operator {operator!r} is not supported" in err
    assert f'write "{operator}"' not in err


def test_x_x_is_a_property_not_an_error(tmp_path, capsys) -> None:
    lab = '0="init" 1="done"\n0: 0\n2: 1\n'
    argv = _run(tmp_path, "3 3\n0 1 1\n1 2 1\n2 2 1\n", lab=lab, prop='P=? [X X "done"]')
    assert main([*argv, "--backend", "builtin"]) == 0
    assert capsys.readouterr().out.split() == ["1.0"]
