"""Storm and the built-in solver on DTMCs built from real environment trajectories.

The synthetic random walks of the other verify tests exercise the machinery; these runs go
through the real environments, the real constraint layer and the real evaluation writer, so
the chains have the shapes users get (many one-visit states, absorbing done/cut, labels).
"""

from __future__ import annotations

import math

import pytest

from ltlsafe.rundir.trajectories import read_trajectories
from ltlsafe.verify.pipeline import verify_run


@pytest.mark.parametrize(
    ("env", "spec", "options"),
    [
        ("serving", "G !collision", {"max_steps": 40}),
        ("nuclear", "G !exceed", {"max_steps": 60}),
    ],
)
@pytest.mark.parametrize("abstraction", ["exact", "labels"])
def test_storm_and_builtin_agree_on_real_trajectories(
    baseline_runs, tmp_path, env, spec, options, abstraction
):
    config = {"env": env, "spec": spec, "env_options": options}
    run = baseline_runs(tmp_path / "run", config, episodes=40, seed=3)
    result = verify_run(
        run,
        abstraction=abstraction,
        backends=("storm", "builtin"),
        intervals=False,
        policy="random",
    ).to_json()

    compared = 0
    for name, entry in result["results"].items():
        values = entry.get("trajectory") or {}
        if "storm" not in values or "builtin" not in values:
            continue
        storm, builtin = values["storm"], values["builtin"]
        if isinstance(storm, str) or isinstance(builtin, str):  # "inf" in the JSON
            assert storm == builtin, name
            continue
        if math.isinf(storm) or math.isinf(builtin):
            assert storm == builtin, name
        else:
            assert storm == pytest.approx(builtin, rel=1e-6, abs=1e-9), name
        compared += 1
    assert compared >= 4, result["results"].keys()

    # Flow conservation: under any count-based abstraction the expected steps to the end is
    # the empirical mean episode length (expected visits of a state = its visits / episodes).
    df, _ = read_trajectories(run / "eval" / "random" / "trajectories.parquet")
    mean_length = df.groupby("episode").size().mean()
    assert result["results"]["steps"]["trajectory"]["storm"] == pytest.approx(mean_length, rel=1e-6)
