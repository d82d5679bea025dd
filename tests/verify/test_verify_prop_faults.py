"""``ltlsafe verify --prop``: a property the user asked for is never skipped silently."""

from __future__ import annotations

import json

import pytest

from ltlsafe.cli import main
from ltlsafe.rundir.trajectories import write_trajectories
from ltlsafe.testing import synthetic_random_walk


def _run(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(
        json.dumps({"env": "serving", "env_options": {"max_steps": 25}, "spec": "G !collision"})
    )
    df = synthetic_random_walk(20, length=6, max_steps=25, seed=3)
    meta = {"env_id": "ltlsafe/ServingRobots-v0", "spec": "G !collision", "policy": "random"}
    write_trajectories(df, run / "eval" / "trajectories.parquet", meta)
    return run


@pytest.mark.parametrize(
    ("prop", "message"),
    [
        ('P=? [F "no_such_label"]', 'unknown label "no_such_label"'),
        ('R{"no_such_reward"}=? [F "done"]', 'unknown reward structure "no_such_reward"'),
    ],
)
def test_an_unresolvable_prop_is_exit_2(tmp_path, capsys, prop: str, message: str) -> None:
    run = _run(tmp_path)
    status = main(["verify", str(run), "--backend", "builtin", "--prop", prop])
    err = capsys.readouterr().err
    assert status == 2, err
    assert "Traceback" not in err and err.count("\n") == 1
    assert err.startswith("ltlsafe verify: error: --prop") and message in err
    assert not (run / "verify.json").exists()


def test_a_good_prop_still_checks(tmp_path, capsys) -> None:
    run = _run(tmp_path)
    assert main(["verify", str(run), "--backend", "builtin", "--prop", 'P=? [F "done"]']) == 0
    assert "prop1" in json.loads((run / "verify.json").read_text())["properties"]
