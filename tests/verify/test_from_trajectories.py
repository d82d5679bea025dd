"""DTMCs built from trajectories: structure, rewards, labels, and what the abstraction changes."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest

from ltlsafe.errors import LtlsafeError
from ltlsafe.testing import SYNTHETIC_REWARDS, SYNTHETIC_SAFETY_LABELS, synthetic_random_walk
from ltlsafe.verify import check
from ltlsafe.verify.build.from_trajectories import build_dtmc_from_trajectories as build_any
from ltlsafe.verify.build.from_trajectories import prism_label_name

END = '("done" | "cut")'
STEPS = f'R{{"steps"}}=? [F {END}]'
BATTERY = f'R{{"battery"}}=? [F {END}]'
COLLISIONS = f'R{{"collisions"}}=? [F {END}]'


def build_dtmc_from_trajectories(df, abstraction="exact", **kw):
    """The builder with the synthetic walk's reward structures and safety label."""
    kw.setdefault("rewards", SYNTHETIC_REWARDS)
    kw.setdefault("safety_labels", SYNTHETIC_SAFETY_LABELS)
    return build_any(df, abstraction, **kw)


def _walk(**kw):
    # Positions 0..length are revisited many times per episode (the walk goes back and forth).
    defaults = {"n_episodes": 200, "length": 6, "max_steps": 25, "seed": 4}
    return synthetic_random_walk(**{**defaults, **kw})


def test_structure_absorbing_states_initial_and_counts():
    df = _walk()
    built = build_dtmc_from_trajectories(df, "exact")
    d = built.dtmc
    done, cut = built.done_state, built.cut_state
    k = built.keys.n_keys
    assert d.n_states == k + built.info["end_states"]
    ends = np.arange(k, d.n_states)
    assert (d.transitions[ends, ends] == 1.0).all()  # every end state is absorbing
    assert d.labels["done"][done] and d.labels["cut"][cut]
    assert not (d.labels["done"][:k] | d.labels["cut"][:k]).any()
    assert (d.labels["done"][ends] ^ d.labels["cut"][ends]).all()
    # Counts: one per recorded step; rows normalised.
    assert d.counts is not None and d.counts.sum() == len(df)
    np.testing.assert_allclose(d.transitions.sum(axis=1), 1.0)
    # Initial distribution = empirical distribution of first states.
    first_codes = built.keys.codes[df.index[df["t"] == 0]]
    expected = np.bincount(first_codes, minlength=d.n_states) / built.episodes
    np.testing.assert_allclose(d.initial, expected)
    # Episode endings: terminated -> a done state, truncated -> a cut state.
    n_term = int(df["terminated"].sum())
    assert built.visits[d.labels["done"]].sum() == n_term
    assert built.visits[d.labels["cut"]].sum() == built.episodes - n_term
    assert 0 < n_term < built.episodes  # the data has both kinds


def _reference_counts(df):
    """A plain dict-loop construction of the transition counts (independent oracle): a
    state is (observation, action, episode start, labels of the step that entered it); an
    end state is (how the episode ended, labels of its last step)."""
    ids: dict[tuple, int] = {}
    counts: dict[tuple[int, tuple], int] = defaultdict(int)
    obs = df[["obs_0", "obs_1", "action_0"]].to_numpy().tolist()
    labels = list(zip(df["label:collision"], df["label:at_goal"], df["verdict"] == 2, strict=True))
    ep = df["episode"].tolist()
    term = df["terminated"].tolist()
    for i, row in enumerate(obs):
        start = i == 0 or ep[i - 1] != ep[i]
        entered = (False,) * 3 if start else labels[i - 1]
        s = ids.setdefault((*row, start, *entered), len(ids))
        if i + 1 < len(obs) and ep[i + 1] == ep[i]:
            nxt: tuple = (*obs[i + 1], False, *labels[i])
        else:
            nxt = ("done" if term[i] else "cut", *labels[i])
        counts[(s, nxt)] += 1
    return ids, counts


def test_counts_match_a_dict_loop():
    df = _walk(n_episodes=40)
    built = build_dtmc_from_trajectories(df, "exact")
    ids, counts = _reference_counts(df)
    assert built.keys.n_keys == len(ids)
    d = built.dtmc
    names = ("collision", "at_goal", "violated")
    ends = {}
    for j in range(built.keys.n_keys, d.n_states):
        how = "done" if d.labels["done"][j] else "cut"
        ends[(how, *(bool(d.labels[n][j]) for n in names))] = j
    c = d.counts.toarray()
    for (s, nxt), n in counts.items():
        j = ends[nxt] if nxt[0] in ("done", "cut") else ids[nxt]
        assert c[s, j] == n
    assert c.sum() == sum(counts.values())


@pytest.mark.parametrize("backend", ["storm", "builtin"])
def test_exact_expected_steps_is_the_mean_episode_length(backend):
    # Why this holds (even with revisits, as in this walk): the empirical chain is the MLE
    # P(s, s') = n(s, s') / N_s. Every visit of s has exactly one successor, and every visit
    # is either an episode start (I_s of them) or entered from a predecessor, so
    #     N_s' = I_s' + sum_s n(s, s') = E * mu_s' + sum_s P(s, s') N_s,
    # i.e. v = N / E solves the expected-visits equation v = mu + P^T v. Every state can
    # reach done/cut (along its recorded episode), so absorption is almost sure and the
    # solution is unique: expected visits = N_s / E, expected steps = sum_s N_s / E = the
    # number of steps / E = the mean episode length. The same argument gives every reward:
    # sum_s (N_s / E) * mean_s(q) = (sum of q over all steps) / E.
    df = _walk()
    assert df.groupby("episode")["obs_0"].apply(lambda s: s.duplicated().any()).any()
    built = build_dtmc_from_trajectories(df, "exact")
    lengths = df.groupby("episode").size()
    totals = df.groupby("episode")[["battery_used", "label:collision"]].sum()
    steps, battery, collisions = check(built.dtmc, [STEPS, BATTERY, COLLISIONS], backend=backend)
    assert steps == pytest.approx(lengths.mean(), rel=1e-8)
    assert battery == pytest.approx(totals["battery_used"].mean(), rel=1e-8)
    assert collisions == pytest.approx(totals["label:collision"].mean(), rel=1e-8)


def test_flow_argument_holds_for_any_abstraction():
    # The argument above never used the abstraction: even one state for everything
    # (a geometric chain) reproduces the mean episode length.
    df = _walk()
    mean_len = df.groupby("episode").size().mean()
    for a in ("round:0", "grid:2@0", "labels", lambda d: np.zeros(len(d), dtype=np.int64)):
        built = build_dtmc_from_trajectories(df, a)
        (steps,) = check(built.dtmc, [STEPS], backend="builtin")
        assert steps == pytest.approx(mean_len, rel=1e-9)


def test_coarser_abstraction_changes_probabilities():
    # With noisy observations every step is its own exact state: the exact chain is a tree
    # that replays each episode with probability 1/E, so P(F<=k done) is the empirical
    # fraction of episodes that terminated within k steps. Merging states (grid cells on the
    # position only) creates paths no episode took, and the value moves.
    df = _walk(obs_noise=True)
    k = 12
    lengths = df.groupby("episode").size()
    terminated = df.groupby("episode")["terminated"].any()
    empirical = float(((lengths <= k) & terminated).mean())
    prop = f'P=? [F<={k} "done"]'
    (exact,) = check(build_dtmc_from_trajectories(df, "exact").dtmc, [prop], backend="builtin")
    (coarse,) = check(build_dtmc_from_trajectories(df, "grid:1@0").dtmc, [prop], backend="builtin")
    assert exact == pytest.approx(empirical, abs=1e-12)
    assert abs(coarse - empirical) > 0.01
    # No collision: exact = the empirical fraction; the coarse chain differs.
    no_coll = float((df.groupby("episode")["label:collision"].sum() == 0).mean())
    (p_exact,) = check(build_dtmc_from_trajectories(df, "exact").dtmc, ['P=? [G !"collision"]'])
    assert p_exact == pytest.approx(no_coll, abs=1e-9)


def test_rewards_are_state_means_and_labels_are_those_entered_with():
    df = _walk(n_episodes=30)
    built = build_dtmc_from_trajectories(df, "grid:100:obs")  # one abstract state
    d = built.dtmc
    k = built.keys.n_keys
    assert built.info["abstract_states"] == 1
    # ... split by the labels of the step that entered it: each state's visits share them.
    visits = built.visits[:k]
    for name, column in (("battery", "battery_used"), ("radiation", "radiation")):
        assert visits @ d.rewards[name][:k] == pytest.approx(df[column].sum())
        assert (d.rewards[name][k:] == 0).all()
    assert (d.rewards["steps"][:k] == 1.0).all() and d.rewards["steps"][built.done_state] == 0.0
    table = built.state_table()
    for name in ("collision", "at_goal", "violated"):
        assert np.array_equal(d.labels[name], table[f"entered:{name}"].to_numpy(dtype=bool))
    # A state entered by a collision step carries the label; the start state does not.
    assert d.labels["collision"].any() and not d.labels["collision"][d.initial > 0].any()


def test_negative_reward_column_is_rejected():
    df = _walk(n_episodes=5)
    df.loc[0, "battery_used"] = -1.0
    with pytest.raises(LtlsafeError, match="battery_used"):
        build_dtmc_from_trajectories(df, "exact")


def test_empty_trajectories_are_rejected():
    df = _walk(n_episodes=5).iloc[:0]
    with pytest.raises(LtlsafeError, match="empty"):
        build_dtmc_from_trajectories(df, "exact")


def test_prism_label_names():
    assert prism_label_name("in_room4") == "in_room4"
    assert prism_label_name("a-b") == "a_b"
    assert prism_label_name("4x") == "_4x"
    assert prism_label_name("init") == "label_init"


@pytest.mark.parametrize("episodes", [7, 25])
def test_storm_and_builtin_agree_on_path_like_trajectory_chains(episodes):
    # The paper's exact abstraction on continuous observations gives a chain of long
    # disjoint paths (every step its own state). The 25-episode case (5002 states) once
    # made the builtin's iterative solve diverge (2.7e39 instead of 200): a regression test.
    df = synthetic_random_walk(episodes, length=1000, max_steps=200, obs_noise=True, seed=1)
    d = build_dtmc_from_trajectories(df, "exact").dtmc
    props = [STEPS, BATTERY, 'P=? [F<=150 "cut"]']
    np.testing.assert_allclose(
        check(d, props, backend="storm"), check(d, props, backend="builtin"), rtol=1e-6
    )


def test_built_chain_passes_the_full_validation():
    # The builder skips DTMC's O(nnz) re-validation (valid by construction): check the
    # invariants it relies on by running the full validation on its output.
    for abstraction in ("exact", "round:0", "labels"):
        d = build_dtmc_from_trajectories(_walk(obs_noise=True), abstraction).dtmc
        d._validate()
        assert d.transitions.has_sorted_indices
        again = d.transitions.copy()
        again.sum_duplicates()
        again.eliminate_zeros()
        assert again.nnz == d.transitions.nnz
        assert d.transitions.dtype == np.float64 and d.initial.dtype == np.float64
        assert all(v.dtype == bool for v in d.labels.values())


def test_infinite_reward_column_is_rejected():
    df = _walk()
    df["battery_used"] = np.where(np.arange(len(df)) == 3, np.inf, df["battery_used"])
    with pytest.raises(LtlsafeError, match="infinite"):
        build_dtmc_from_trajectories(df, "exact")
