"""The prism backend and the exported files against the real PRISM.

Skipped with a reason where no PRISM is found: ``.ci/run`` unpacks a PRISM distribution
and sets ``LTLSAFE_PRISM``; locally, unpack one (``prism-dist``) and set
``LTLSAFE_PRISM=/path/to/prism-dist``. Each test starts PRISM's JVM once or twice (about
2 s each), so every chain is checked with all its properties in one PRISM run.
"""

from __future__ import annotations

import math
import re
import subprocess

import numpy as np
import pytest
import scipy.sparse as sp

from helpers.chains import PROPERTIES, agree, random_dtmc
from ltlsafe.verify import DTMC, check
from ltlsafe.verify.check.backends.prism import (
    FLAGS,
    parse_results,
    prism_executable,
    write_dtmc_files,
)

PRISM = prism_executable()
pytestmark = pytest.mark.skipif(
    PRISM is None,
    reason="no PRISM found: unpack a PRISM distribution (prism-dist) and set "
    "LTLSAFE_PRISM=<folder>/prism-dist (or put `prism` on PATH)",
)

#: Every operator, and "init" read after a start state (defect 1 of issue 12).
ALL_PROPERTIES = [
    *PROPERTIES,
    'P=? [X X !"a"]',
    'P=? [F "init"]',
    'P=? [G !"init"]',
    'P=? [F<=3 "init"]',
    'P=? [X "init"]',
]


def _assert_agree(dtmc: DTMC, props: list[str], rel: float = 1e-6) -> None:
    prism = check(dtmc, props, "prism")
    storm = check(dtmc, props, "storm")
    builtin = check(dtmc, props, "builtin")
    for prop, p, s, b in zip(props, prism, storm, builtin):
        assert agree(p, s, rel) and agree(p, b, rel), f"{prop}: prism {p} storm {s} builtin {b}"


@pytest.mark.parametrize(
    ("seed", "n_initial", "uniform"),
    [(1, 1, True), (2, 3, True), (3, 3, False), (4, 2, False)],
    ids=["one-initial", "uniform-initial", "non-uniform", "non-uniform-2"],
)
def test_prism_agrees_with_storm_and_builtin(seed, n_initial, uniform):
    dtmc = random_dtmc(seed, 30, n_absorbing=3, n_initial=n_initial, uniform_initial=uniform)
    _assert_agree(dtmc, ALL_PROPERTIES)


def test_start_state_keeps_init_right_in_prism():
    # The example: storm/builtin gave 1, 0, 1 and prism 0, 1, 0.
    m = np.array([[0.2, 0.8, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    d = DTMC(m, [0.4, 0.6, 0.0], {"done": np.array([False, False, True])}, {})
    props = ['P=? [F "init"]', 'P=? [G !"init"]', 'P=? [F<=3 "init"]', 'P=? [X !"done"]']
    assert check(d, props, "prism") == pytest.approx([1.0, 0.0, 1.0, 0.4 * 1.0 + 0.6 * 0.0])
    _assert_agree(d, props)


def _reflecting_walk(n: int = 101) -> DTMC:
    rows, cols, vals = [0, 0], [0, 1], [0.5, 0.5]
    for i in range(1, n - 1):
        rows += [i, i]
        cols += [i - 1, i + 1]
        vals += [0.5, 0.5]
    rows.append(n - 1)
    cols.append(n - 1)
    vals.append(1.0)
    done = np.arange(n) == n - 1
    return DTMC(
        sp.csr_array((vals, (rows, cols)), shape=(n, n)),
        np.eye(n)[0],
        {"done": done},
        {"steps": (~done).astype(float)},
    )


def test_slow_mixing_walk_converges_to_the_exact_value():
    # Expected steps from 0 to 100 with reflection at 0: (n-1) * n = 10,100 exactly. PRISM's
    # defaults fail here ("did not converge within 10000 iterations"); relative 1e-10 stops
    # at 10099.9959 (4e-7 off).
    steps = check(_reflecting_walk(), ['R{"steps"}=? [F "done"]'], "prism")[0]
    assert steps == pytest.approx(10_100.0, rel=1e-9)


def _run_prism(args: list[str], cwd, expected: int) -> list[float]:
    assert PRISM is not None
    done = subprocess.run(
        [PRISM, *args], cwd=cwd, capture_output=True, text=True, timeout=600, check=False
    )
    values = parse_results(done.stdout + done.stderr, expected)
    assert done.returncode == 0, done.stdout[-2000:]
    return values


@pytest.mark.parametrize("uniform", [False, True], ids=["start-state", "several-initial"])
def test_exported_files_give_the_toolkit_values_in_prism(tmp_path, uniform):
    # Defects 4 and 5: the exported .props with an added start state (every bound shifted,
    # X as X X, "init" kept) and with several equally likely initial states (averaged).
    d = random_dtmc(5, 25, n_absorbing=2, n_initial=3, uniform_initial=uniform)
    texts = [
        'R{"steps"}=? [C<=10]',
        'P=? [G<=8 !"done"]',
        'P=? [X "a"]',
        'P=? [F "init"]',
        'R{"r"}=? [F "done"]',
        'P=? ["a" U<=4 "b"]',
    ]
    files = write_dtmc_files(d, tmp_path / "chain", {f"p{i}": t for i, t in enumerate(texts)})
    assert files["start_state_added"] is (not uniform)
    assert files["averaged_over_init"] is uniform
    want = check(d, texts, "storm")
    explicit = files["prism_commands"]["explicit"].split()[1:]
    for args in (explicit, files["prism_commands"]["pm"].split()[1:]):
        got = _run_prism(args, tmp_path, len(texts))
        for text, g, w in zip(texts, got, want):
            assert agree(g, w, 1e-6), f"{' '.join(args[:2])}: {text}: prism {g} toolkit {w}"
    header = (tmp_path / "chain.pm").read_text().splitlines()[:8]
    assert any(" -ex " in line and "chain.props" in line for line in header)


def test_keyword_labels_are_renamed_and_prism_reads_the_chain(tmp_path):
    # Defect 7: a recorded label named like a PRISM keyword becomes label_<name>.
    import pandas as pd

    from ltlsafe.verify.build.from_trajectories import build_dtmc_from_trajectories

    df = pd.DataFrame(
        {
            "episode": np.array([0, 0, 1], np.int32),
            "t": np.array([0, 1, 0], np.int32),
            "obs_0": np.array([0.0, 1.0, 0.0], np.float32),
            "action_0": np.array([0, 1, 1], np.int16),
            "reward": np.zeros(3),
            "env_reward": np.zeros(3),
            "cost": np.zeros(3, np.float32),
            "verdict": np.zeros(3, np.int8),
            "monitor_0": np.zeros(3, np.int32),
            "terminated": np.array([False, True, True]),
            "truncated": np.zeros(3, bool),
            "intervened": np.zeros(3, bool),
            "label:F": np.array([False, True, False]),
            "label:max": np.array([True, False, False]),
        }
    )
    built = build_dtmc_from_trajectories(df)
    assert built.info["renamed_labels"] == {"F": "label_F", "max": "label_max"}
    props = ['P=? [F "label_F"]', 'P=? [G !"label_max"]']
    _assert_agree(built.dtmc, props)
    assert check(built.dtmc, props, "prism") == pytest.approx([0.5, 0.5])


def test_flags_are_what_the_backend_passes():
    # The exported commands and the backend use the same precision settings.
    assert " ".join(FLAGS) == "-ex -gs -absolute -epsilon 1e-10 -maxiters 10000000"
    assert re.fullmatch(r"PRISM version \S+", _version()), _version()


def _version() -> str:
    assert PRISM is not None
    out = subprocess.run([PRISM, "-version"], capture_output=True, text=True, timeout=120)
    return out.stdout.strip().splitlines()[0]


def test_infinite_expected_reward_is_inf_in_prism_too():
    m = np.array([[0, 0.5, 0.5], [0, 1, 0], [0, 0, 1]])
    d = DTMC(m, [1, 0, 0], {"done": [0, 1, 0]}, {"steps": [1, 0, 1]})
    values = check(d, ['R=? [F "done"]', 'P=? [F "done"]'], "prism")
    assert values[0] == math.inf and values[1] == pytest.approx(0.5, rel=1e-9)


# ---------------------------------------------------------------------- real runs
TINY = {
    "total_timesteps": 2048,
    "n_envs": 8,
    "n_steps": 64,
    "batch_size": 256,
    "n_epochs": 2,
    "progress_bar": False,
    "tensorboard": False,
}


@pytest.fixture(scope="module", params=["serving", "nuclear"])
def trained_run(request, tmp_path_factory):
    from ltlsafe.train import TrainConfig, evaluate, train

    env = request.param
    options = {"max_steps": 60} if env == "serving" else {"max_steps": 100, "visit_target": 2}
    config = TrainConfig.from_dict({"env": env, "mode": "penalty", "env_options": options, **TINY})
    run = tmp_path_factory.mktemp(env) / "run"
    train(config, run)
    evaluate(run, episodes=40, deterministic=False, seed=8)
    return env, run


def _compare_backends(result) -> int:
    compared = 0
    for chain in ("trajectory", "induced"):
        for name, entry in result.results.items():
            values = entry.get(chain) or {}
            if not {"prism", "storm", "builtin"} <= set(values):
                continue
            p, s, b = (float(values[k]) for k in ("prism", "storm", "builtin"))
            assert agree(p, s, 1e-6) and agree(p, b, 1e-6), f"{chain}.{name}: {p} {s} {b}"
            compared += 1
    return compared


@pytest.mark.parametrize("abstraction", ["exact", "labels", "round:0:obs"])
def test_prism_storm_builtin_agree_on_chains_of_real_runs(trained_run, abstraction):
    from ltlsafe.verify.pipeline import verify_run

    env, run = trained_run
    extra = ['P=? [F "init"]', 'P=? [G !"init"]', 'P=? [F<=3 "init"]', 'P=? [X !"done"]']
    result = verify_run(
        run,
        abstraction=abstraction,
        backends=("all",),
        properties=extra,
        induced=env == "nuclear" and abstraction == "exact",
        deterministic=False,
        intervals=False,
    )
    assert set(result.backends) == {"storm", "prism", "builtin"}
    assert _compare_backends(result) >= 8
    # "init" after PRISM's start state (defect 1): every backend says 1, 0, 1.
    for name, want in (("prop1", 1.0), ("prop2", 0.0), ("prop3", 1.0)):
        for backend in ("storm", "prism", "builtin"):
            assert result.results[name]["trajectory"][backend] == pytest.approx(want), name
    assert result.solvers["prism"]["criterion"] == "absolute (-absolute)"
