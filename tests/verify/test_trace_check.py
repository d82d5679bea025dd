"""Properties on recorded episodes agree with the DTMC that restates them, and with MC.

A trajectory DTMC with one state per recorded row (a user abstraction numbering the rows)
has exactly the episodes' path distribution, so every property's model-checked value must
be the mean of its per-episode values, and those per-episode values are the sample
quantities (episode totals, label frequencies) computed here directly from the table.
"""

from __future__ import annotations

import numpy as np
import pytest

from ltlsafe.envs.profile import get_profile
from ltlsafe.rundir import RunDir
from ltlsafe.rundir.trajectories import read_trajectories
from ltlsafe.train import TrainConfig
from ltlsafe.train.evaluate import evaluate, write_baseline_config
from ltlsafe.verify import check
from ltlsafe.verify.build.from_trajectories import build_dtmc_from_trajectories
from ltlsafe.verify.properties.trace_check import episode_values, episodes_of

FORMS = [
    'P=? [F "violated"]',
    'P=? [G !"violated"]',
    'P=? [F<=7 "done"]',
    'P=? [G<=5 !"cut"]',
    'P=? [!"violated" U "done"]',
    'P=? [!"violated" U<=9 ("done" | "cut")]',
    'P=? [X !"init"]',
    'P=? [X X X "done"]',
    'P=? [F<=2 "init"]',
    'P=? [F<=0 "init"]',
    'P=? [F<=4 "violated"]',
    'P=? [F<=30 ("done" | "cut")]',
    'P=? [F<=29 "cut"]',
    'P=? [G<=29 !"cut"]',
    'P=? [true U<=30 "cut"]',
    'P=? [!"init" U "init"]',
    'P=? [!"violated" U "violated"]',
    'R{"steps"}=? [F ("done" | "cut")]',
    'R{"steps"}=? [C<=6]',
    'R{"cost"}=? [C<=30]',
]
ENV_FORMS = {
    "serving": [
        'P=? [F "collision"]',
        'R{"battery"}=? [C<=12]',
        'R{"collisions"}=? [F "done" | "cut"]',
    ],
    "nuclear": [
        'P=? [F<=11 "exceed"]',
        'R{"radiation"}=? [F "done" | "cut"]',
        'P=? [F "in_room4"]',
    ],
}


@pytest.fixture(scope="module", params=["serving", "nuclear"])
def recorded(request, tmp_path_factory):
    env = request.param
    config = TrainConfig.from_dict({"env": env, "env_options": {"max_steps": 30}})
    run = write_baseline_config(config, tmp_path_factory.mktemp(env) / "run")
    evaluate(run, episodes=60, deterministic=False, seed=5, policy="random")
    df, _ = read_trajectories(RunDir(run, "random").trajectories)
    return env, df


def test_episode_means_are_the_values_of_the_chain_that_restates_them(recorded):
    env, df = recorded
    profile = get_profile(env)
    built = build_dtmc_from_trajectories(
        df,
        lambda d: np.arange(len(d)),
        rewards=profile.rewards,
        safety_labels=profile.safety_labels,
    )
    episodes = episodes_of(df, profile.rewards, profile.safety_labels)
    forms = [*FORMS, *ENV_FORMS[env]]
    for form, value in zip(forms, check(built.dtmc, forms, "builtin")):
        mean = float(episode_values(episodes, form).mean())
        assert mean == pytest.approx(value, rel=1e-9, abs=1e-12), form


def test_episode_values_are_the_sample_quantities(recorded):
    env, df = recorded
    profile = get_profile(env)
    episodes = episodes_of(df, profile.rewards, profile.safety_labels)
    by_episode = df.groupby("episode", sort=False)
    lengths = by_episode.size().to_numpy()
    terminated = by_episode["terminated"].any().to_numpy()
    expected = {
        'R{"steps"}=? [F "done" | "cut"]': lengths,
        'R{"steps"}=? [C<=12]': np.minimum(lengths, 12),
        'P=? [F "done"]': terminated,
        'P=? [F<=25 "done"]': terminated & (lengths <= 25),
        'P=? [G !"violated"]': ~by_episode["verdict"].apply(lambda v: (v == 2).any()).to_numpy(),
    }
    for column in profile.rewards.values():
        text = f'R{{"{_reward_name(profile, column)}"}}=? [F "done" | "cut"]'
        expected[text] = by_episode[column].sum().to_numpy().astype(float)
    for label in profile.safety_labels:
        expected[f'P=? [F "{label}"]'] = by_episode[f"label:{label}"].any().to_numpy()
        # A label of step t holds at position t + 1: within k steps = in the first k steps.
        first_k = df[df["t"] < 7].groupby("episode", sort=False)[f"label:{label}"].any()
        expected[f'P=? [F<=7 "{label}"]'] = first_k.reindex(by_episode.size().index).to_numpy()
    for text, values in expected.items():
        np.testing.assert_allclose(episode_values(episodes, text), values, err_msg=text)


def _reward_name(profile, column):
    return next(name for name, col in profile.rewards.items() if col == column)


def test_unreached_reward_target_is_infinite_and_unknown_labels_are_errors(recorded):
    env, df = recorded
    profile = get_profile(env)
    episodes = episodes_of(df, profile.rewards, profile.safety_labels)
    values = episode_values(episodes, 'R{"steps"}=? [F "done"]')
    truncated = episodes.labels["cut"][episodes.starts + episodes.lengths]
    assert np.isinf(values[truncated]).all() and np.isfinite(values[~truncated]).all()
    assert np.array_equal(values[~truncated], episodes.lengths[~truncated])
    from ltlsafe.errors import LabelError

    with pytest.raises(LabelError, match="nope"):
        episode_values(episodes, 'P=? [F "nope"]')


def test_short_episodes_reach_the_end_state_under_next_and_until():
    # Episodes of 2-4 steps: X^k lands on the end state exactly when k >= the length.
    from ltlsafe.testing import synthetic_random_walk

    df = synthetic_random_walk(300, length=2, max_steps=4, seed=11)
    rewards = {"battery": "battery_used"}
    built = build_dtmc_from_trajectories(df, lambda d: np.arange(len(d)), rewards=rewards)
    episodes = episodes_of(df, rewards)
    assert set(episodes.lengths) >= {2, 3, 4}
    forms = [
        'P=? [X X "done"]',
        'P=? [X X X "done"]',
        'P=? [X X X X "cut"]',
        'P=? [X X "collision"]',
        'P=? ["collision" U "done"]',
        'P=? [!"done" U<=2 "done"]',
        'R{"battery"}=? [F "done" | "cut"]',
        'R{"battery"}=? [C<=3]',
    ]
    for form, value in zip(forms, check(built.dtmc, forms, "builtin")):
        assert float(episode_values(episodes, form).mean()) == pytest.approx(value, abs=1e-12), form
