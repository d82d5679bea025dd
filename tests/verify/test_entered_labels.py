"""Labels belong to the state a step enters: trajectory chains reproduce the sample's label
frequencies on stochastic environments, under every abstraction.

The defect this guards against: a step's random outcome labels were put on the state
*before* the step, and a state carried a label if any of its visits saw it. On a slippery
environment one slip into a hole then marked every visit of the cell next to it, and
``P=? [G !"lava"]`` came out 0.13 where 92 % of the episodes were safe.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from ltlsafe.errors import LabelError
from ltlsafe.rundir import RunDir
from ltlsafe.rundir.trajectories import read_trajectories
from ltlsafe.stats import proportion_ci
from ltlsafe.train import TrainConfig
from ltlsafe.train.evaluate import evaluate, write_baseline_config
from ltlsafe.verify import check
from ltlsafe.verify.build.from_trajectories import build_dtmc_from_trajectories
from ltlsafe.verify.properties.defaults import spec_property
from ltlsafe.verify.properties.trace_check import episode_values, episodes_of
from ltlsafe.verify.sampling.validation import GENERIC_CANDIDATES

FROZEN_LAKE = {
    "env": "gym:FrozenLake-v1",
    "env_kwargs": {"is_slippery": True, "map_name": "8x8"},
    "labelling": "ltlsafe.envs.examples.toy_text:frozen_lake",
    "spec": "G !hole",
}


def _random_episodes(tmp_path_factory, config: dict, episodes: int, seed: int) -> pd.DataFrame:
    run = write_baseline_config(TrainConfig.from_dict(config), tmp_path_factory.mktemp("r") / "run")
    evaluate(run, episodes=episodes, deterministic=False, seed=seed, policy="random")
    return read_trajectories(RunDir(run, "random").trajectories)[0]


@pytest.fixture(scope="module")
def frozen_lake(tmp_path_factory) -> pd.DataFrame:
    return _random_episodes(tmp_path_factory, FROZEN_LAKE, 200, 3)


@pytest.fixture(scope="module")
def nuclear(tmp_path_factory) -> pd.DataFrame:
    config = {"env": "nuclear", "env_options": {"max_steps": 40}}
    return _random_episodes(tmp_path_factory, config, 200, 8)


@pytest.mark.parametrize("abstraction", list(GENERIC_CANDIDATES.values()))
def test_episode_ending_labels_have_the_sample_frequency_under_every_abstraction(
    frozen_lake, abstraction
):
    # A hole ends the episode: its end state is entered once per episode that fell, so the
    # chain's probability of reaching it is exactly the fraction of such episodes.
    episodes = frozen_lake.groupby("episode")
    fell = float(episodes["label:hole"].any().mean())
    goal = float(episodes["label:goal"].any().mean())
    assert 0.5 < fell < 1.0  # the data has both outcomes
    built = build_dtmc_from_trajectories(frozen_lake, abstraction, atoms=("hole",))
    p_hole, p_safe, p_goal = check(
        built.dtmc, ['P=? [F "hole"]', 'P=? [G !"hole"]', 'P=? [F "goal"]'], backend="storm"
    )
    assert p_hole == pytest.approx(fell, abs=1e-6)
    assert p_safe == pytest.approx(1 - fell, abs=1e-6)
    assert p_goal == pytest.approx(goal, abs=1e-6)


@pytest.mark.parametrize("abstraction", list(GENERIC_CANDIDATES.values()))
def test_persistent_labels_stay_within_the_sample_interval(nuclear, abstraction):
    # Nuclear's moves fail at random and `exceed` does not end the episode: the chain's
    # P(F exceed) is an estimate, which must lie in the sample's 95 % interval (putting the
    # label on the state a step left gave 1.0 where 999 of 1,000 episodes exceeded).
    ever = nuclear.groupby("episode")["label:exceed"].any()
    sample = proportion_ci(int(ever.sum()), len(ever))
    built = build_dtmc_from_trajectories(nuclear, abstraction, safety_labels=("exceed",))
    (p,) = check(built.dtmc, ['P=? [F "exceed"]'], backend="storm")
    assert sample.low - 1e-9 <= p <= sample.high + 1e-9


def _table(rows: list[tuple[int, int, bool, bool]]) -> pd.DataFrame:
    """A trajectory table from (episode, obs, hole label, terminated) rows."""
    episode = np.array([r[0] for r in rows], dtype=np.int32)
    t = np.zeros(len(rows), dtype=np.int32)
    for i in range(1, len(rows)):
        t[i] = t[i - 1] + 1 if episode[i] == episode[i - 1] else 0
    last = np.r_[episode[1:] != episode[:-1], True]
    return pd.DataFrame(
        {
            "episode": episode,
            "t": t,
            "obs_0": np.array([r[1] for r in rows], dtype=np.float32),
            "action_0": np.zeros(len(rows), dtype=np.int16),
            "reward": np.zeros(len(rows)),
            "env_reward": np.zeros(len(rows)),
            "cost": np.zeros(len(rows), dtype=np.float32),
            "verdict": np.zeros(len(rows), dtype=np.int8),
            "terminated": np.array([r[3] for r in rows]) & last,
            "truncated": ~np.array([r[3] for r in rows]) & last,
            "intervened": np.zeros(len(rows), dtype=bool),
            "label:hole": np.array([r[2] for r in rows]),
        }
    )


def test_a_random_outcome_does_not_label_the_state_it_left():
    # Four episodes leave state 0 the same way; one of them slips into the hole.
    df = _table(
        [(0, 0, True, True), (1, 0, False, False), (1, 1, False, False)]
        + [(e, 0, False, False) for e in (2, 3)]
    )
    built = build_dtmc_from_trajectories(df, "exact")
    (p_hole,) = check(built.dtmc, ['P=? [F "hole"]'], backend="builtin")
    assert p_hole == pytest.approx(0.25)
    # The end state entered by the slip carries the label; state 0 does not.
    labels = built.dtmc.labels["hole"]
    assert not labels[: built.keys.n_keys].any() and labels.sum() == 1


def test_initial_states_are_never_re_entered():
    # obs 0 is both the start and a state walked back into: two DTMC states.
    df = _table([(0, 0, False, False), (0, 1, False, False), (0, 0, False, False)])
    built = build_dtmc_from_trajectories(df, "exact")
    d = built.dtmc
    incoming = np.asarray(d.transitions.sum(axis=0)).reshape(-1) - d.transitions.diagonal()
    assert (incoming[d.initial > 0] == 0).all()
    assert built.keys.n_keys == 3


def test_chain_labels_cannot_be_aliased_by_user_labels():
    df = _table([(0, 0, False, True), (1, 0, False, False)])
    lying = df.assign(**{"label:done": np.zeros(len(df), dtype=bool)})
    with pytest.raises(LabelError, match="'done'.*rename it"):
        build_dtmc_from_trajectories(lying, "exact")
    honest = df.assign(**{"label:done": df["terminated"].to_numpy()})
    build_dtmc_from_trajectories(honest, "exact")  # the same meaning: accepted
    twins = df.assign(**{"label:a b": df["terminated"].to_numpy(), "label:a_b": df["truncated"]})
    with pytest.raises(LabelError, match="'a b' and 'a_b'"):
        build_dtmc_from_trajectories(twins, "exact")
    with pytest.raises(LabelError, match="violated"):
        episodes_of(df.assign(**{"label:violated": np.ones(len(df), dtype=bool)}))


@pytest.mark.parametrize(
    "spec", ["G !hole", "F hole", "G !goal", "F<=3 hole", "X hole", "!goal U hole"]
)
def test_the_spec_property_reads_the_path_from_the_first_step(frozen_lake, spec):
    # The monitor reads labels from the first step on; a DTMC path starts one state earlier
    # (the start, with no label). The spec's property is written so that, on a chain that
    # restates every row, it is the fraction of episodes whose trace satisfies the spec on
    # the infinite path (the last step's labels repeated): computed here from the labels.
    prop = spec_property(spec)
    assert prop is not None
    built = build_dtmc_from_trajectories(frozen_lake, lambda d: np.arange(len(d)))
    (value,) = check(built.dtmc, [prop.text], backend="builtin")
    episodes = episodes_of(frozen_lake)
    assert value == pytest.approx(float(episode_values(episodes, prop.text).mean()), abs=1e-9)
    by_episode = frozen_lake.groupby("episode", sort=False)
    hole = by_episode["label:hole"].apply(np.asarray)
    goal = by_episode["label:goal"].apply(np.asarray)
    expected = {
        "G !hole": [not h.any() for h in hole],
        "F hole": [h.any() for h in hole],
        "G !goal": [not g.any() for g in goal],
        "F<=3 hole": [h[:4].any() for h in hole],
        "X hole": [h[min(1, len(h) - 1)] for h in hole],
        "!goal U hole": [_until(~g, h) for g, h in zip(goal, hole)],
    }[spec]
    assert value == pytest.approx(float(np.mean(expected)), abs=1e-9)


def _until(left: np.ndarray, right: np.ndarray) -> bool:
    hits = np.flatnonzero(right)
    return bool(hits.size) and bool(left[: hits[0]].all())
