"""Fixed-seed train → evaluate → verify gives the pinned summary.json, verify.json and curves.

The pinned files in ``tests/data/pinned/`` were written by this test (``LTLSAFE_UPDATE_PINNED=1
pytest tests/test_pinned_outputs.py``) before the package's internals were restructured; a
refactor that changes no behaviour must reproduce them. Timings, paths and versions are
dropped before comparing; every other pinned value must be equal (floats to 1e-9 relative,
which is exact up to printing for the JSON round trip); new keys may appear. A change that
is meant to change results (Serving Robots' reward became the task's, with shaping moved to
the learner) re-pins the affected files and says so in its commit.

The cases cover each seam the constraint layer and the verifier cross: every mode
(the shield's tie-break by the policy's probabilities, the Lagrangian's re-shaped rollout),
the product observation, a random baseline, the trajectory DTMC with interval bounds, and
the exact induced chain of the Nuclear Plant.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from ltlsafe.cli import main
from ltlsafe.rundir import RunDir

PINNED = Path(__file__).parent / "data" / "pinned"
UPDATE = os.environ.get("LTLSAFE_UPDATE_PINNED") == "1"

TINY = [
    "total_timesteps=1024",
    "n_envs=8",
    "n_steps=64",
    "batch_size=256",
    "n_epochs=2",
    "env_options.max_steps=40",
    "progress_bar=false",
    "tensorboard=false",
]

#: case name → (config overrides, evaluate arguments, verify arguments).
CASES: dict[str, tuple[list[str], list[str], list[str]]] = {
    "serving-penalty": (
        ["env=serving", "mode=penalty", "seed=5"],
        [],
        ["--prop", 'P=? [F<=5 "collision"]'],
    ),
    "serving-shield": (
        ["env=serving", "mode=shield", "seed=6", "spec=G (min_dist >= 1.5)"],
        ["--stochastic"],
        [],
    ),
    "serving-lagrangian": (
        [
            "env=serving",
            "mode=lagrangian",
            "seed=7",
            "lagrangian_lr=0.5",
            "spec=G (min_dist >= 1.5)",
        ],
        ["--stochastic"],
        ["--abstraction", "round:0"],
    ),
    "serving-product": (
        [
            "env=serving",
            "mode=none",
            "seed=8",
            "product_obs=true",
            "spec=G (collision -> X !collision)",
        ],
        [],
        ["--no-intervals"],
    ),
    "nuclear-penalty": (
        ["env=nuclear", "mode=penalty", "seed=9"],
        ["--stochastic"],
        ["--induced", "--backend", "builtin"],
    ),
    "nuclear-random": (
        ["env=nuclear", "mode=none", "seed=10"],
        ["--random"],
        ["--induced", "--policy", "random"],
    ),
}

#: Keys whose values depend on the machine or the moment, not on the computation.
VOLATILE = {
    "run",
    "build_seconds",
    "policy_seconds",
    "states_per_second",
    "seconds",
    "check_seconds",
    "timings",
    "ltlsafe_version",
    "files",
}
PROGRESS_VOLATILE = {"steps_per_s", "time_s"}


def _stable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _stable(v) for k, v in obj.items() if k not in VOLATILE}
    if isinstance(obj, list):
        return [_stable(v) for v in obj]
    return obj


def _outputs(run: Path, policy: str) -> dict[str, Any]:
    files = RunDir(run, policy)
    rows = list(csv.DictReader(files.progress.open()))
    frame = pd.read_parquet(files.trajectories)
    return {
        "summary": json.loads(files.summary.read_text()),
        "verify": _stable(json.loads(files.verify.read_text())),
        "progress": [{k: v for k, v in r.items() if k not in PROGRESS_VOLATILE} for r in rows],
        "trajectories": {
            "columns": list(frame.columns),
            "rows": len(frame),
            "hash": int(pd.util.hash_pandas_object(frame, index=False).sum() % (2**61 - 1)),
        },
    }


def _assert_same(got: Any, want: Any, where: str) -> None:
    if isinstance(want, dict):
        # New keys may appear (a file can grow); every pinned key keeps its value.
        assert isinstance(got, dict), where
        missing = sorted(set(want) - set(got))
        assert not missing, f"{where}: keys {missing} are gone"
        for key in want:
            _assert_same(got[key], want[key], f"{where}.{key}")
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), where
        for i, (g, w) in enumerate(zip(got, want)):
            _assert_same(g, w, f"{where}[{i}]")
    elif isinstance(want, float) and isinstance(got, (int, float)):
        same = math.isclose(got, want, rel_tol=1e-9, abs_tol=1e-12)
        assert same or (math.isnan(got) and math.isnan(want)), f"{where}: {got!r} != {want!r}"
    else:
        assert got == want, f"{where}: {got!r} != {want!r}"


@pytest.mark.parametrize("case", sorted(CASES))
def test_fixed_seed_outputs_are_pinned(tmp_path: Path, case: str) -> None:
    overrides, evaluate_args, verify_args = CASES[case]
    run = tmp_path / case
    args = ["train", "--out", str(run)]
    for item in (*TINY, *overrides):
        args += ["--set", item]
    assert main(args) == 0
    assert main(["evaluate", str(run), "--episodes", "6", *evaluate_args]) == 0
    assert main(["verify", str(run), *verify_args]) == 0
    policy = "random" if "--random" in evaluate_args else "model"
    got = json.loads(json.dumps(_outputs(run, policy)))
    path = PINNED / f"{case}.json"
    if UPDATE:
        PINNED.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(got, indent=1, sort_keys=True) + "\n")
    want = json.loads(path.read_text())
    _assert_same(got, want, case)
