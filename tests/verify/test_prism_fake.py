"""The prism backend's side of the interface against a fake ``prism`` script.

The real PRISM runs in ``test_prism_real.py``; here a shell script records its command line
and prints canned output, which reaches the edge cases of the parser (infinities,
rationals, errors, missing results) and the command line without a JVM.
"""

from __future__ import annotations

import math
import os
import stat

import numpy as np
import pytest

from ltlsafe.verify import DTMC, available_backends, check
from ltlsafe.verify.check.backends import prism as prism_backend
from ltlsafe.verify.check.backends.prism import PrismError, PrismNotAvailable, parse_results

FAKE_PRISM = """#!/bin/sh
# A stand-in for PRISM: records its arguments and prints canned results.
echo "$@" > "{log}"
cat <<'OUT'
PRISM
=====
Model checking: P=? [ F "done" ]
Result: 0.25 (exact floating point)

Model checking: R{{1}}=? [ F "done" ]
Result: Infinity

Model checking: filter(avg, ...)
Result: 1.5E-7
OUT
"""


def _script(tmp_path, text: str):
    exe = tmp_path / "bin" / "prism"
    exe.parent.mkdir(parents=True, exist_ok=True)
    exe.write_text(text)
    exe.chmod(exe.stat().st_mode | stat.S_IEXEC)
    return exe


@pytest.fixture
def fake_prism(tmp_path, monkeypatch):
    log = tmp_path / "args.txt"
    exe = _script(tmp_path, FAKE_PRISM.format(log=log))
    monkeypatch.delenv("LTLSAFE_PRISM", raising=False)
    monkeypatch.setenv("PATH", f"{exe.parent}{os.pathsep}{os.environ['PATH']}")
    return log


def test_prism_backend_runs_prism_and_parses_results(fake_prism):
    m = np.array([[0.5, 0.5], [0, 1]])
    d = DTMC(m, [1, 0], {"done": [0, 1]}, {"steps": [1, 0]})
    assert "prism" in available_backends()
    values = check(d, ['P=? [F "done"]', 'R=? [F "done"]', 'P=? [G !"done"]'], "prism")
    assert values == [0.25, math.inf, 1.5e-7]  # the canned numbers, not PRISM's maths
    args = fake_prism.read_text().split()
    assert args[0] == "-importtrans" and args[1].endswith("model.tra")
    assert "-importlabels" in args and "-importstaterewards" in args and "-dtmc" in args
    # The solver flags: explicit engine, absolute stopping criterion, an iteration limit.
    assert args[-7:] == ["-ex", "-gs", "-absolute", "-epsilon", "1e-10", "-maxiters", "10000000"]
    assert args[args.index("-dtmc") + 1].endswith("model.props")


def test_ltlsafe_prism_names_the_launcher_or_its_folder(tmp_path, monkeypatch):
    exe = _script(tmp_path / "prism-dist", FAKE_PRISM.format(log=tmp_path / "log"))
    monkeypatch.setenv("PATH", "")
    monkeypatch.setenv("LTLSAFE_PRISM", str(exe))
    assert prism_backend.prism_executable() == str(exe)
    monkeypatch.setenv("LTLSAFE_PRISM", str(tmp_path / "prism-dist"))
    assert prism_backend.prism_executable() == str(exe)
    # A setting that names nothing runnable is no PRISM, not a fall-back to PATH.
    monkeypatch.setenv("LTLSAFE_PRISM", str(tmp_path / "nowhere"))
    assert prism_backend.prism_executable() is None


def test_prism_property_text_uses_reward_index_and_init_filter():
    from ltlsafe.verify.check.backends.prism import prism_property
    from ltlsafe.verify.properties.parser import resolve

    prop = resolve('R{"battery"}=? [C<=5]', [], ["steps", "battery"])
    assert prism_property(prop, {"steps": 1, "battery": 2}, False) == "R{2}=? [ C<=5 ]"
    p = resolve('P=? [F "done"]', ["done"], [])
    assert prism_property(p, {}, True) == 'filter(avg, P=? [ F "done" ], "init")'


def test_prism_result_parser_errors():
    with pytest.raises(PrismError, match="expected 2"):
        parse_results("Result: 0.5\n", 2)
    with pytest.raises(PrismError, match="Syntax error"):
        parse_results("Error: Syntax error (line 1).\n", 1)
    assert parse_results("Result: 1/3 (exact)\nResult: 2\n", 2) == [pytest.approx(1 / 3), 2.0]
    # What PRISM prints with an error estimate, and a Boolean where a number was expected.
    out = "Result: 10099.999999596803 (+/- 9.8E-10 estimated; rel err 9.7E-14)\n"
    assert parse_results(out, 1) == [pytest.approx(10099.999999596803, rel=1e-15)]
    with pytest.raises(PrismError, match="Boolean"):
        parse_results("Result: true\n", 1)
    with pytest.raises(PrismError, match="did not converge"):
        parse_results("Error: Iterative method did not converge within 10 iterations.\n", 1)


def test_prism_absent_is_a_clean_error(tmp_path, monkeypatch):
    monkeypatch.delenv("LTLSAFE_PRISM", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))
    assert not prism_backend.is_available()
    d = DTMC(np.eye(1), [1.0])
    with pytest.raises(PrismNotAvailable, match="PRISM is not installed \\(no `prism` on PATH"):
        check(d, ["P=? [F true]"], "prism")


def test_prism_backend_non_uniform_initial_uses_a_start_state(fake_prism, monkeypatch):
    captured = {}
    real_run = prism_backend.subprocess.run

    def spy(cmd, **kwargs):
        props = cmd[cmd.index("-dtmc") + 1]
        with open(props) as f:
            captured["props"] = f.read()
        with open(cmd[cmd.index("-importlabels") + 1]) as f:
            captured["lab"] = f.read()
        return real_run(cmd, **kwargs)

    monkeypatch.setattr(prism_backend.subprocess, "run", spy)
    m = np.array([[0.5, 0.5, 0], [0, 0, 1], [0, 0, 1]])
    d = DTMC(m, [0.3, 0.7, 0], {"done": [0, 0, 1]}, {"steps": [1, 1, 0]})
    check(d, ['P=? [F "done"]', 'R=? [F "done"]', 'P=? [G<=2 !"init"]'], "prism")
    lines = captured["props"].splitlines()
    assert lines[0] == 'P=? [ (true | "ltlsafe_start") U ("done" & !"ltlsafe_start") ]'
    assert lines[1] == 'R{1}=? [ F ("done" & !"ltlsafe_start") ]'
    # "init" of the original chain is its own label now (the start state is PRISM's init).
    assert lines[2] == 'P=? [ G<=3 (!"ltlsafe_init" | "ltlsafe_start") ]'
    lab = captured["lab"].splitlines()
    assert lab[0] == '0="init" 1="done" 2="ltlsafe_start" 3="ltlsafe_init"'
    assert lab[1:3] == ["0: 0 2", "1: 3"]
