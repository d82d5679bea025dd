"""The explicit-model interface: its checks, its transition-model adapter, and its producers
(toy-text ``P`` tables, MASA-style transition matrices, a config's ``model`` hook)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from ltlsafe.envs.explicit_model import CUT, TERMINATED, ExplicitModel, ExplicitTransitionModel
from ltlsafe.envs.generic.hooks import Labeller
from ltlsafe.envs.generic.models import gym_model, matrix_model, table_model
from ltlsafe.envs.profile import get_profile
from ltlsafe.errors import ConfigError
from ltlsafe.train import TrainConfig
from ltlsafe.verify.build.induced import build_induced_dtmc

HERE = __name__


def _chain_model(**changes) -> ExplicitModel:
    """Three states in a row, two actions: 0 stays, 1 moves right w.p. 0.5; state 2 ends."""
    nxt = np.array([[[0, 0], [1, 0]], [[1, 1], [2, 1]], [[2, 2], [2, 2]]])
    probs = np.array([[[1, 0], [0.5, 0.5]], [[1, 0], [0.5, 0.5]], [[1, 0], [1, 0]]])
    fields = {
        "next_states": nxt,
        "probs": probs,
        "rewards": np.where(nxt == 2, 1.0, 0.0),
        "terminated": nxt == 2,
        "initial": np.array([1.0, 0.0, 0.0]),
        "observations": np.eye(3, dtype=np.float32),
        "labels": {"end": nxt == 2},
        "source": "chain",
    }
    fields.update(changes)
    return ExplicitModel(**fields)


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"probs": lambda p: p * np.where(np.arange(3)[:, None, None] == 1, 0.9, 1.0)}, "sum to"),
        ({"probs": lambda p: np.where(p == 0.5, np.nan, p)}, "is NaN"),
        ({"probs": lambda p: np.where(p == 0.5, np.array([1.5, -0.5]), p)}, "negative"),
        ({"next_states": lambda n: np.where(n == 2, 7, n)}, "successor 7 is outside"),
        ({"rewards": lambda r: np.where(r == 1.0, np.nan, r)}, "reward is NaN"),
    ],
    ids=["sum", "nan", "negative", "outside", "nan-reward"],
)
def test_bad_models_are_one_line_errors_naming_state_and_action(change, message) -> None:
    base = _chain_model()
    ((name, edit),) = change.items()
    with pytest.raises(ConfigError, match=message) as info:
        _chain_model(**{name: edit(getattr(base, name))})
    text = str(info.value)
    assert "\n" not in text and "state " in text and "action " in text and "(chain)" in text


def test_bad_initial_distribution_and_shapes_are_refused() -> None:
    with pytest.raises(ConfigError, match="initial probabilities sum to 0.5"):
        _chain_model(initial=np.array([0.5, 0.0, 0.0]))
    with pytest.raises(ConfigError, match="rewards has shape"):
        _chain_model(rewards=np.zeros((3, 2)))


class _Table(gym.Env):
    """A toy-text-like environment whose ``P`` the tests can break."""

    def __init__(self, P, n=2, actions=1) -> None:
        self.observation_space = spaces.Discrete(n)
        self.action_space = spaces.Discrete(actions)
        self.P = P
        self.initial_state_distrib = np.eye(n)[0]


def test_a_bad_p_table_names_the_state_and_action() -> None:
    good = {0: {0: [(1.0, 1, 0.0, True)]}, 1: {0: [(1.0, 1, 0.0, True)]}}
    table_model(_Table(good), Labeller())  # builds
    cases = [
        ({0: {0: [(0.7, 1, 0.0, True)]}, 1: good[1]}, "state 0, action 0: probabilities sum"),
        ({0: {0: [(-0.5, 1, 0.0, True), (1.5, 0, 0, False)]}, 1: good[1]}, "negative"),
        ({0: {0: [(float("nan"), 1, 0.0, True)]}, 1: good[1]}, "NaN"),
        ({0: good[0], 1: {0: [(1.0, 5, 0.0, True)]}}, "state 1, action 0: successor 5"),
        ({0: {0: [(1.0, "x", 0.0, True)]}, 1: good[1]}, "is not \\(probability"),
        ({0: good[0]}, "state 1 lacks an entry"),
    ]
    for table, message in cases:
        with pytest.raises(ConfigError, match=message):
            table_model(_Table(table), Labeller())


# ------------------------------------------------------------------------ the adapter
def test_the_step_counter_cuts_episodes_at_the_limit() -> None:
    model = ExplicitTransitionModel(_chain_model(step_limit=3))
    assert model.horizon == 3 and model.labels_follow_state
    stay = lambda obs: np.zeros((len(obs), 1), dtype=np.int64)  # noqa: E731
    chain = build_induced_dtmc(model, stay).dtmc
    states = chain.state_keys
    assert chain.n_states == 4  # t = 0, 1, 2 running, t = 3 cut
    assert chain.labels["cut"].sum() == 1 and not chain.labels["done"].any()
    assert states[chain.labels["cut"]][0].tolist() == [0, 3, CUT]
    untimed = build_induced_dtmc(model.untimed(), stay).dtmc
    assert untimed.n_states == 1 and not untimed.labels["cut"].any()

    move = lambda obs: np.ones((len(obs), 1), dtype=np.int64)  # noqa: E731
    chain = build_induced_dtmc(model, move).dtmc
    ended = chain.state_keys[chain.labels["done"]]
    assert (ended[:, 2] == TERMINATED).all() and (ended[:, 0] == 2).all()
    assert chain.labels["end"][chain.labels["done"]].all()
    keys = model.encode(chain.state_keys)
    assert len(np.unique(keys)) == chain.n_states  # injective


def test_labels_that_depend_on_the_action_are_detected() -> None:
    nxt = _chain_model().next_states
    by_action = np.zeros(nxt.shape, dtype=bool)
    by_action[:, 1] = True  # "moved" is set by action 1, also when it stays put
    model = ExplicitTransitionModel(_chain_model(labels={"moved": by_action}))
    assert not model.labels_follow_state


def chain_model_function(step_limit: int = 5) -> ExplicitModel:
    """A profile's ``model``: a function of the environment options."""
    return _chain_model(step_limit=step_limit)


def test_a_profile_model_function_is_wrapped() -> None:
    from ltlsafe.envs.profile import EnvProfile

    profile = EnvProfile("chain", "x/Chain-v0", "m:C", "", model=f"{HERE}:chain_model_function")
    assert profile.model_available({})
    model = profile.make_model({"step_limit": 4})
    assert isinstance(model, ExplicitTransitionModel) and model.horizon == 4
    assert get_profile("nuclear").model_available({})  # a model class stays as it is


# ----------------------------------------------------------------------- toy text
def test_cliffwalking_and_taxi_models_have_their_sizes() -> None:
    cliff = gym_model("CliffWalking-v1", {})
    assert (cliff.n_states, cliff.n_actions) == (48, 4)
    assert cliff.step_limit is None and cliff.initial[36] == 1.0
    assert cliff.rewards.min() == -100  # the cliff sends the agent back to the start
    taxi = gym_model("Taxi-v4", {})
    assert (taxi.n_states, taxi.n_actions) == (500, 6)
    assert taxi.step_limit == 200
    assert np.isclose(taxi.initial.sum(), 1.0) and (taxi.initial > 0).sum() == 300
    assert taxi.observations.shape == (500, 500)
    assert (taxi.observations.argmax(axis=1) == np.arange(500)).all()  # one-hot, as flattened
    model = get_profile("gym:Taxi-v4").make_model({})
    assert model.horizon == 200 and len(model.actions) == 6
    with pytest.raises(ConfigError, match="fickle_passenger"):
        gym_model("Taxi-v4", {"env_kwargs": {"fickle_passenger": True}})


def test_frozen_lake_observations_are_what_the_generic_core_sees() -> None:
    config = TrainConfig.from_dict(
        {"env": "gym:FrozenLake-v1", "spec": "G !hole", "labelling": f"{HERE}:cell_labels"}
    )
    model = get_profile(config.env).make_model(config.core_options)
    core = config.profile.make_core(1, config.core_options)
    try:
        obs = core.reset(seed=0)
        assert np.array_equal(obs[0], model.observation_batch(np.array([[0, 0, 0]]))[0])
        nxt = core.step(np.array([[1]]))[0]
        s = int(nxt[0].argmax())
        assert np.array_equal(nxt[0], model.observation_batch(np.array([[s, 1, 0]]))[0])
    finally:
        core.close()


def cell_labels(obs, action, info, env):
    """A hook reading only the observation (the model's labels are then exact)."""
    return {"hole": bool(env.desc.reshape(-1)[int(obs)] == b"H")}


def broken_labels(obs, action, info):
    """Fails on the goal cell, a state a short test episode may never reach."""
    if int(obs) == 15:
        raise KeyError("no such cell")
    return {"hole": False}


def test_a_failing_labelling_hook_is_refused_with_the_state() -> None:
    with pytest.raises(ConfigError, match="failed on model state 15") as info:
        gym_model("FrozenLake-v1", {"labelling": f"{HERE}:broken_labels"})
    assert "KeyError" in str(info.value) and "\n" not in str(info.value)


def test_wrappers_and_environments_without_a_table_are_refused() -> None:
    with pytest.raises(ConfigError, match="wrappers"):
        gym_model("FrozenLake-v1", {"wrappers": ["gymnasium.wrappers:RecordEpisodeStatistics"]})
    with pytest.raises(ConfigError, match="no exact transition model"):
        gym_model("CartPole-v1", {})
    assert not get_profile("gym:CartPole-v1").has_model
    assert get_profile("gym:CartPole-v1").model_available({"model": f"{HERE}:two_state_hook"})


# ------------------------------------------------------------------------ model hooks
def two_state_hook(env) -> ExplicitModel:
    """A config's model hook: any environment, here a two-state coin."""
    return ExplicitModel(
        next_states=np.array([[[0, 1]], [[1, 1]]]),
        probs=np.array([[[0.5, 0.5]], [[1.0, 0.0]]]),
        rewards=np.zeros((2, 1, 2)),
        terminated=np.array([[[False, True]], [[False, False]]]),
        initial=np.array([1.0, 0.0]),
        observations=np.zeros((2, 4), dtype=np.float32),
        labels={"heads": np.array([[[False, True]], [[False, False]]])},
        source="coin",
    )


def not_a_model(env):
    return {"P": 1}


def test_a_model_hook_gives_the_model_and_keeps_the_step_limit() -> None:
    made = gym_model("CartPole-v1", {"model": f"{HERE}:two_state_hook"})
    assert made.n_states == 2 and made.step_limit == 500  # CartPole-v1's TimeLimit
    with pytest.raises(ConfigError, match="returned dict; expected"):
        gym_model("CartPole-v1", {"model": f"{HERE}:not_a_model"})
    with pytest.raises(ConfigError, match="model: .*does not exist"):
        gym_model("CartPole-v1", {"model": f"{HERE}:nothing_here"})
    with pytest.raises(ConfigError, match="only a Gymnasium environment"):
        TrainConfig.from_dict({"env": "nuclear", "model": f"{HERE}:two_state_hook"})


# --------------------------------------------------------------- MASA-style matrices
class MasaLike(gym.Env):
    """Mimics MASA-Safe-RL's tabular environments: ``T[s', s, a]``, ``label_fn`` sets.

    Four cells in a row, actions 0 left / 1 right, slipping to the other way w.p. 0.2;
    cell 3 is the goal (absorbing, the episode ends), cell 0 is "cold".
    """

    def __init__(self, layout: str = "masa") -> None:
        self.observation_space = spaces.Discrete(4)
        self.action_space = spaces.Discrete(2)
        t = np.zeros((4, 4, 2))  # [s', s, a]
        for s in range(4):
            for a in range(2):
                if s == 3:
                    t[3, 3, a] = 1.0
                    continue
                step = 1 if a == 1 else -1
                t[min(max(s + step, 0), 3), s, a] += 0.8
                t[min(max(s - step, 0), 3), s, a] += 0.2
        self._transition_matrix = t
        self.layout = layout
        self.has_transition_matrix = True

    def get_transition_matrix(self):
        t = self._transition_matrix
        if self.layout == "sas":
            return np.transpose(t, (1, 2, 0))
        if self.layout == "dict":
            return {
                (s, a): {s2: t[s2, s, a] for s2 in range(4) if t[s2, s, a]}
                for s in range(4)
                for a in range(2)
            }
        return t

    @staticmethod
    def label_fn(obs):
        return {"goal"} if obs == 3 else ({"cold"} if obs == 0 else set())

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return 1, {}


@pytest.mark.parametrize("layout", ["masa", "sas", "dict"])
def test_a_masa_like_matrix_builds_the_same_model(layout) -> None:
    made = matrix_model(MasaLike(layout), Labeller(), source="masa")
    assert (made.n_states, made.n_actions) == (4, 2)
    assert made.initial.tolist() == [0, 1, 0, 0]  # reset's observation
    dense = np.zeros((4, 2, 4))
    np.add.at(dense, (*np.indices(made.probs.shape)[:2], made.next_states), made.probs)
    assert np.allclose(dense, np.transpose(MasaLike()._transition_matrix, (1, 2, 0)))
    assert set(made.labels) == {"cold", "goal"}
    into_goal = (made.next_states == 3) & (made.probs > 0)
    assert (made.labels["goal"] == into_goal).all()
    assert (made.terminated == (into_goal & (np.arange(4) != 3)[:, None, None])).all()
    model = ExplicitTransitionModel(made)
    right = lambda obs: np.ones((len(obs), 1), dtype=np.int64)  # noqa: E731
    chain = build_induced_dtmc(model, right).dtmc
    from ltlsafe.verify import check

    (p_goal,) = check(chain, ['P=? [F "goal"]'], backend="builtin")
    assert p_goal == pytest.approx(1.0)


def test_a_masa_like_matrix_that_is_not_stochastic_is_refused() -> None:
    env = MasaLike()
    env._transition_matrix = env._transition_matrix.copy()
    env._transition_matrix[2, 1, 0] += 0.3  # state 1, action 0 sums to 1.3
    with pytest.raises(ConfigError, match="state 1, action 0: probabilities sum to 1.3"):
        matrix_model(env, Labeller(), source="masa")
