"""Statistical model checking keeps its guarantee against the exact induced chain.

The policy is the uniformly random one on the Nuclear Plant, whose exact induced DTMC Storm
checks; each SMC run draws its own fresh episodes (disjoint seeds). Over repeated runs the
fraction of estimates farther than ε from Storm's value must be at most δ — and, to show
the check has teeth, an estimate from a tenth of the sample misses far more often.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ltlsafe.cli import main
from ltlsafe.envs.profile import get_profile
from ltlsafe.errors import ConfigError
from ltlsafe.rundir import RunDir
from ltlsafe.rundir.trajectories import read_trajectories
from ltlsafe.train import TrainConfig
from ltlsafe.train.evaluate import evaluate, write_baseline_config
from ltlsafe.verify import check
from ltlsafe.verify.build.induced import build_induced_dtmc
from ltlsafe.verify.sampling.smc import SmcOptions, okamoto_episodes, parse_threshold, run_smc

EPSILON, DELTA, RUNS = 0.05, 0.1, 30
#: Properties whose sampled semantics (episodes of <= 200 steps) is the induced chain's.
ESTIMATES = {
    "done30": 'P=? [F<=30 "done"]',
    "exceed": 'P=? [F<=200 "exceed"]',
    "battery": 'R{"battery"}=? [C<=200]',
}


@pytest.fixture(scope="module")
def nuclear_random(tmp_path_factory):
    config = TrainConfig.from_dict({"env": "nuclear", "env_options": {"max_steps": 200}})
    run = write_baseline_config(config, tmp_path_factory.mktemp("smc") / "run")
    evaluate(run, episodes=10, deterministic=False, seed=1, policy="random")
    rd = RunDir(run, "random")
    _, metadata = read_trajectories(rd.trajectories)
    profile = get_profile("nuclear")
    model = profile.make_model({"max_steps": 200})
    n = len(model.actions)
    induced = build_induced_dtmc(
        model,
        lambda obs: np.full((obs.shape[0], n), 1.0 / n),
        rewards=profile.rewards,
        safety_labels=profile.safety_labels,
    )
    exact = dict(zip(ESTIMATES, check(induced.dtmc, list(ESTIMATES.values()), "storm")))
    return rd, metadata, profile, exact


def _run(rd, metadata, profile, epsilon, seed, tests=None):
    return run_smc(
        rd,
        metadata,
        estimates=ESTIMATES,
        tests=tests,
        horizon=200,
        rewards=profile.rewards,
        safety_labels=profile.safety_labels,
        step_bounds=profile.step_bound_values({}),
        epsilon=epsilon,
        delta=DELTA,
        seed=seed,
    )


def test_okamoto_sample_size():
    assert okamoto_episodes(0.01, 0.05) == math.ceil(math.log(40) / (2 * 0.01**2)) == 18445
    with pytest.raises(ConfigError, match="epsilon"):
        okamoto_episodes(0.0, 0.05)


def test_estimates_miss_by_more_than_epsilon_at_most_delta_of_the_time(nuclear_random):
    rd, metadata, profile, exact = nuclear_random
    n = okamoto_episodes(EPSILON, DELTA)
    misses = dict.fromkeys(ESTIMATES, 0)
    few_misses = dict.fromkeys(ESTIMATES, 0)
    small = math.sqrt(math.log(2 / DELTA) / (2 * (n // 10)))  # epsilon of a tenth of the sample
    for r in range(RUNS):
        full = _run(rd, metadata, profile, EPSILON, seed=50_000 + r * n)
        tenth = _run(rd, metadata, profile, small, seed=900_000 + r * n)
        assert full["episodes_required"] == n and not full["skipped"]
        for name, value in exact.items():
            estimate = full["estimates"][name]
            misses[name] += abs(estimate["value"] - value) > estimate["epsilon_abs"]
            few_misses[name] += abs(tenth["estimates"][name]["value"] - value) > EPSILON
    for name in ESTIMATES:
        assert misses[name] <= DELTA * RUNS, (name, misses[name], exact[name])
    # The check is not vacuous: with n/10 episodes the probabilities miss ε far more often.
    for name in ("done30", "exceed"):
        assert few_misses[name] > DELTA * RUNS, (name, few_misses[name])
    assert full["estimates"]["battery"]["range"] == [0.0, 400.0]  # 2 moves of 1 unit, 200 steps


def test_sprt_verdicts_are_right_outside_the_indifference_region(nuclear_random):
    rd, metadata, profile, exact = nuclear_random
    p = exact["done30"]
    tests = {
        "below": f'P>={p - 0.1:.4f} [F<=30 "done"]',  # holds
        "above": f'P>={p + 0.1:.4f} [F<=30 "done"]',  # fails
        "at_most": f'P<={p + 0.1:.4f} [F<=30 "done"]',  # holds
    }
    want = {"below": "holds", "above": "fails", "at_most": "holds"}
    wrong = dict.fromkeys(tests, 0)
    for r in range(RUNS):
        out = run_smc(
            rd,
            metadata,
            estimates={},
            tests=tests,
            horizon=200,
            rewards=profile.rewards,
            safety_labels=profile.safety_labels,
            step_bounds={},
            epsilon=EPSILON,
            delta=DELTA,
            seed=3_000_000 + r * 5_000,
        )
        for name, result in out["tests"].items():
            assert result["episodes_used"] <= out["episodes_run"]
            wrong[name] += result["verdict"] != want[name]
    for name in tests:
        assert wrong[name] <= DELTA * RUNS, (name, wrong[name])


def test_threshold_queries_parse_and_bad_input_is_one_line(nuclear_random, capsys):
    q = parse_threshold('P>=0.99 [G !"collision"]')
    assert q is not None and (q.op, q.threshold, q.estimate) == (">=", 0.99, 'P=? [G !"collision"]')
    assert parse_threshold('P=? [F "done"]') is None
    with pytest.raises(ConfigError, match="θ"):
        parse_threshold('P>=1.5 [F "done"]')
    with pytest.raises(ConfigError, match="smc-test"):
        SmcOptions(tests=('P=? [F "done"]',))
    rd = nuclear_random[0]
    for args, message in [
        (["--smc", "--epsilon", "2"], "epsilon"),
        (["--smc", "--smc-test", 'P>=0.9 [F "nope"]'], "nope"),
        (["--smc-test", 'P>=0.9 [F "done"]'], "--smc-test needs --smc"),
        (["--validate", "-3"], "--validate"),
    ]:
        assert main(["verify", str(rd.root), "--policy", "random", *args]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], err


def test_verify_smc_writes_the_block(nuclear_random, capsys):
    rd = nuclear_random[0]
    args = ["verify", str(rd.root), "--policy", "random", "--no-intervals", "--smc"]
    args += ["--epsilon", "0.1", "--delta", "0.2", "--smc-test", 'P>=0.5 [F<=30 "done"]']
    assert main(args) == 0
    assert "SMC: epsilon 0.1" in capsys.readouterr().out
    from ltlsafe.rundir import read_json_object

    block = read_json_object(rd.verify)["smc"]
    assert block["episodes_required"] == okamoto_episodes(0.1, 0.2)
    assert set(block["estimates"]) >= {"battery", "steps", "exceed", "done"}
    assert block["tests"]["test1"]["verdict"] in ("holds", "fails")


def test_step_bounds_hold_on_recorded_steps(nuclear_random, tmp_path):
    # The per-step bounds that make expectations bounded are true bounds of real steps.
    for env, options in (("nuclear", {"max_steps": 60}), ("serving", {"max_steps": 60})):
        config = TrainConfig.from_dict({"env": env, "env_options": options})
        run = write_baseline_config(config, tmp_path / env)
        evaluate(run, episodes=30, deterministic=False, seed=4, policy="random")
        df, _ = read_trajectories(RunDir(run, "random").trajectories)
        bounds = get_profile(env).step_bound_values(options)
        assert bounds and set(bounds) <= set(df.columns)
        for column, bound in bounds.items():
            assert 0 < df[column].max() <= bound + 1e-12, (env, column)
