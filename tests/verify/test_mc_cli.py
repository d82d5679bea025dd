"""``ltlsafe mc`` end to end on PRISM explicit files written to tmp_path."""

from __future__ import annotations

import numpy as np
import pytest

from ltlsafe.cli import main as cli_main
from ltlsafe.verify import DTMC
from ltlsafe.verify.commands import format_value
from ltlsafe.verify.model import prism_io


def main(argv: list[str]) -> int:
    """``ltlsafe mc ARGV``."""
    return cli_main(["mc", *argv])


@pytest.fixture
def files(tmp_path):
    # 0 -> 0 (0.75) | done (0.25): 4 expected steps; 2 is a trap that never reaches done
    tra = tmp_path / "m.tra"
    tra.write_text("3 4\n0 0 0.75\n0 1 0.25\n1 1 1\n2 2 1\n")
    lab = tmp_path / "m.lab"
    lab.write_text('0="init" 1="done" 2="trap"\n0: 0\n1: 1\n2: 2\n')
    srew = tmp_path / "m.srew"
    srew.write_text("3 2\n0 1\n2 1\n")
    return tra, lab, srew


@pytest.mark.parametrize("backend", ["storm", "builtin"])
def test_mc_prints_one_value_per_property_in_order(files, capsys, backend):
    tra, lab, srew = files
    argv = ["--tra", str(tra), "--lab", str(lab), "--srew", str(srew), "--backend", backend]
    argv += ["--prop", 'R=? [F "done"]', "--prop", 'P=? [F<=2 "done"]', "--prop", 'P=? [F "trap"]']
    assert main(argv) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 3
    assert float(lines[0]) == pytest.approx(4.0, rel=1e-8)
    assert float(lines[1]) == pytest.approx(1 - 0.75**2, rel=1e-12)
    assert float(lines[2]) == 0.0


def test_mc_prints_inf(files, tmp_path, capsys):
    tra, _, srew = files
    lab = tmp_path / "two.lab"  # start in 0 or in the trap: "done" is not reached surely
    lab.write_text('0="init" 1="done"\n0: 0\n1: 1\n2: 0\n')
    argv = ["--tra", str(tra), "--lab", str(lab), "--srew", str(srew), "--prop", 'R=? [F "done"]']
    assert main(argv) == 0
    assert capsys.readouterr().out == "inf\n"


def test_mc_on_files_written_by_the_dtmc_writer(tmp_path, capsys):
    m = np.array([[0.0, 0.5, 0.5], [0, 0, 1], [0, 0, 1]])
    d = DTMC(m, [1, 0, 0], {"done": [0, 0, 1]}, {"steps": [1, 1, 0], "battery": [2, 0.5, 0]})
    f = prism_io.write_prism_explicit(d, tmp_path / "chain")
    argv = ["--tra", str(f.tra), "--lab", str(f.lab)]
    for path in f.srew.values():
        argv += ["--srew", str(path)]
    argv += ["--prop", 'R{"battery"}=? [F "done"]', "--prop", 'R{"steps"}=? [F "done"]']
    assert main(argv) == 0
    assert capsys.readouterr().out.split() == ["2.25", "1.5"]


@pytest.mark.parametrize(
    ("prop", "message"),
    [
        ("P=? [F done]", 'labels are quoted in PRISM: write "done"'),
        ('P=? [F "finish"]', 'unknown label "finish"'),
        ('R{"battery"}=? [F "done"]', 'unknown reward structure "battery"'),
    ],
)
def test_mc_bad_property_is_a_one_line_error(files, capsys, prop, message):
    tra, lab, srew = files
    argv = ["--tra", str(tra), "--lab", str(lab), "--srew", str(srew), "--prop", 'P=? [F "done"]']
    assert main([*argv, "--prop", prop]) == 2
    out = capsys.readouterr()
    assert out.out == ""  # nothing half-printed
    assert out.err.startswith("ltlsafe mc: error: ")
    assert message in out.err
    assert out.err.count("\n") == 1


def test_mc_bad_file_is_a_one_line_error(files, tmp_path, capsys):
    _, lab, _ = files
    bad = tmp_path / "bad.tra"
    bad.write_text("3 4\n0 0 0.5\n0 1 0.25\n1 1 1\n2 2 1\n")
    assert main(["--tra", str(bad), "--lab", str(lab), "--prop", 'P=? [F "done"]']) == 2
    err = capsys.readouterr().err
    assert "row 0 (state 0) sums to 0.75" in err and err.count("\n") == 1


def test_mc_unnamed_reward_with_two_files_is_an_error(files, tmp_path, capsys):
    tra, lab, srew = files
    other = tmp_path / "m.other.srew"
    other.write_text("3 1\n0 5\n")
    argv = ["--tra", str(tra), "--lab", str(lab), "--srew", str(srew), "--srew", str(other)]
    assert main([*argv, "--prop", 'R=? [F "done"]']) == 2
    assert "needs exactly one reward structure" in capsys.readouterr().err


def test_format_value():
    assert format_value(float("inf")) == "inf"
    assert format_value(0.1) == "0.1"


def test_mc_through_the_ltlsafe_entry_point(files, capsys):
    from ltlsafe.cli import build_parser

    choices = build_parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    if "mc" not in choices:
        pytest.skip("ltlsafe.verify.commands does not register mc yet")
    tra, lab, srew = files
    argv = ["mc", "--tra", str(tra), "--lab", str(lab), "--srew", str(srew)]
    assert cli_main([*argv, "--prop", 'R=? [F "done"]', "--backend", "builtin"]) == 0
    assert float(capsys.readouterr().out) == pytest.approx(4.0, rel=1e-9)
    assert cli_main([*argv, "--prop", 'P=? [F "nope"]']) == 2
    assert 'unknown label "nope"' in capsys.readouterr().err
