"""The lookahead shield (``shield_kind: lookahead``): k-step search on simulated copies.

A tiny deterministic environment with a dead end: from the start, action 0 enters a *trap*
(safe itself) from which every action falls into the pit one step later; action 1 enters a
safe loop. The one-step shield lets action 0 through and then cannot avoid the pit; the
lookahead shield with k >= 2 replaces it. From the *ledge*, action 0 falls in at once and
action 1 enters the trap: nothing is safe for 3 steps, and the least bad action (the trap:
the violation comes a step later) is allowed, with a shield failure.

The search itself is checked against brute force (every continuation enumerated) on random
graphs, with and without state keys, and with a step limit the keys do not see.
"""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Hashable, Mapping
from typing import Any

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces

from ltlsafe.config import TrainConfig
from ltlsafe.errors import ConfigError
from ltlsafe.logic import compile as compile_ltl
from ltlsafe.rollout.venv import build_venv
from ltlsafe.safety.lookahead import LookaheadSearch
from ltlsafe.verify.build.induced import InducedError
from ltlsafe.verify.build.run_chain import _shield_of

START, SAFE, TRAP, PIT, LEDGE = 0, 1, 2, 3, 4
#: state -> (next state after action 0, after action 1)
MOVES = {START: (TRAP, SAFE), SAFE: (SAFE, SAFE), TRAP: (PIT, PIT), LEDGE: (PIT, TRAP)}


class DeadEnd(gymnasium.Env):  # type: ignore[type-arg]
    """The dead end of the module docstring; ``info["pit"]`` is the label (no state key)."""

    observation_space = spaces.Discrete(5)
    action_space = spaces.Discrete(2)

    def __init__(self, start: int = START) -> None:
        self.start = start
        self.pos = start

    def reset(self, *, seed: int | None = None, options: Any = None) -> tuple[int, dict[str, Any]]:
        super().reset(seed=seed)
        self.pos = self.start
        return self.pos, {}

    def step(self, action: Any) -> tuple[int, float, bool, bool, dict[str, Any]]:
        self.pos = MOVES[self.pos][int(action)]
        return self.pos, 0.0, self.pos == PIT, False, {"pit": self.pos == PIT}


class KeyedDeadEnd(DeadEnd):
    """The same, with a ``state_key()`` hook: the search memoises."""

    def state_key(self) -> int:
        return self.pos


gymnasium.register("LtlsafeDeadEnd-v0", entry_point=DeadEnd, max_episode_steps=8)
gymnasium.register("LtlsafeKeyedDeadEnd-v0", entry_point=KeyedDeadEnd, max_episode_steps=8)


def _config(kind: str = "one_step", start: int = START, keyed: bool = False, **more: Any) -> Any:
    env = "LtlsafeKeyedDeadEnd-v0" if keyed else "LtlsafeDeadEnd-v0"
    return TrainConfig.from_dict(
        {
            "env": f"gym:{env}",
            "env_kwargs": {"start": start},
            "spec": "G !pit",
            "mode": "shield",
            "shield_simulate": True,
            "shield_kind": kind,
            "n_envs": 1,
            "batch_size": 32,
            **more,
        }
    )


def _walk(config: Any, proposals: list[int]) -> list[Any]:
    """The step records of proposing ``proposals`` in turn on one copy."""
    venv = build_venv(config, num_envs=1)
    venv.reset()
    records = []
    for a in proposals:
        venv.step(np.array([a]))
        records.append(venv.record)
    venv.close()
    return records


def test_the_one_step_shield_walks_into_the_dead_end() -> None:
    first, second = _walk(_config("one_step"), [0, 0])
    assert not first.intervened[0] and first.actions[0, 0] == 0  # the trap looks safe
    assert second.failed[0] and second.cost[0] == 1  # then every action falls in


@pytest.mark.parametrize("keyed", [False, True])
@pytest.mark.parametrize("horizon", [2, 3, 5])
def test_the_lookahead_shield_avoids_the_dead_end(horizon: int, keyed: bool) -> None:
    records = _walk(_config("lookahead", keyed=keyed, shield_horizon=horizon), [0, 0, 0])
    assert records[0].intervened[0] and records[0].actions[0, 0] == 1  # the safe loop
    assert all(r.cost[0] == 0 and not r.failed[0] for r in records)


def test_horizon_one_is_the_one_step_check() -> None:
    first, second = _walk(_config("lookahead", shield_horizon=1), [0, 0])
    assert not first.intervened[0] and second.failed[0] and second.cost[0] == 1


def test_with_nothing_safe_the_least_bad_action_is_allowed_and_a_failure_counted() -> None:
    ledge, trap = _walk(_config("lookahead", start=LEDGE, shield_horizon=3), [0, 0])
    # Action 0 falls in now, action 1 a step later: only action 1 is allowed.
    assert ledge.actions[0, 0] == 1 and ledge.intervened[0] and ledge.failed[0]
    assert ledge.cost[0] == 0
    assert trap.failed[0] and trap.cost[0] == 1  # from the trap both fall in at once


def test_the_lookahead_safe_set_is_the_maskable_ppo_mask() -> None:
    masks = {}
    for kind in ("one_step", "lookahead"):
        venv = build_venv(_config(kind, algo="maskable_ppo"), num_envs=1)
        venv.reset()
        masks[kind] = venv.action_masks()[0].tolist()
        venv.close()
    assert masks == {"one_step": [True, True], "lookahead": [False, True]}


def test_memoised_states_are_not_simulated_again() -> None:
    venv = build_venv(_config("lookahead", keyed=True, shield_horizon=4), num_envs=1)
    search = venv.core.lookahead
    venv.reset()
    venv.action_masks()
    first = search.simulated
    venv.reset()
    venv.action_masks()  # the same start state: answered from the memo
    assert first > 0 and search.simulated == first and search.searches == 2
    venv.close()


def test_horizon_is_validated() -> None:
    with pytest.raises(
        ConfigError,
        match="shield_horizon: shield_kind 'lookahead' needs a whole number >= 1, got 0",
    ):
        _config("lookahead", shield_horizon=0)
    with pytest.raises(ConfigError, match="shield_horizon: expected int"):
        _config("lookahead", shield_horizon=2.5)
    with pytest.raises(
        ConfigError, match="shield_horizon: shield_kind 'one_step' takes no horizon"
    ):
        _config("one_step", shield_horizon=2)
    with pytest.raises(ConfigError, match="shield_kind: 'lookahead' .* shield_simulate: true"):
        _config("lookahead", shield_simulate=False)
    with pytest.raises(ConfigError, match="shield_kind: 'lookahead' .* shield_simulate: true"):
        TrainConfig.from_dict({"env": "serving", "mode": "shield", "shield_kind": "lookahead"})
    assert _config("lookahead", shield_horizon="4").shield_horizon == 4
    with pytest.raises(ConfigError, match="needs a whole number >= 1, got 'unbounded'"):
        _config("lookahead", shield_horizon="unbounded")


def test_a_stochastic_environment_warns() -> None:
    config = TrainConfig.from_dict(
        {
            "env": "gym:FrozenLake-v1",
            "labelling": "ltlsafe.envs.examples.toy_text:frozen_lake",
            "spec": "G !hole",
            "mode": "shield",
            "shield_simulate": True,
            "shield_kind": "lookahead",
        }
    )
    with pytest.warns(UserWarning, match="is stochastic"):
        build_venv(config, num_envs=1).close()


def test_induced_verification_refuses_a_lookahead_run_without_a_deterministic_model() -> None:
    # No model to tell (None): the run's search may have stepped samples.
    with pytest.raises(InducedError, match="lookahead shield searched simulated copies"):
        _shield_of({"shield_kind": "lookahead"}, None, compile_ltl("G !pit"))


# --- the search against brute force ---------------------------------------------------------


class GraphSim:
    """A random deterministic graph: state ``(node, t)``; a step limit the key omits."""

    def __init__(self, rng: np.random.Generator, nodes: int, actions: int, limit: int, keyed: bool):
        self.next = rng.integers(0, nodes, size=(nodes, actions))
        self.bad = rng.random(nodes) < 0.3
        self.end = rng.random(nodes) < 0.1
        self.limit, self.keyed = limit, keyed
        self.start: tuple[int, int] = (0, 0)

    def root(self) -> tuple[int, int]:
        return self.start

    def step(self, state: Any, candidate: np.ndarray) -> tuple[Any, Mapping[str, Any], bool, bool]:
        node, t = state
        nxt = int(self.next[node, int(candidate[0])])
        terminated = bool(self.end[nxt] or self.bad[nxt])
        return (nxt, t + 1), {"bad": bool(self.bad[nxt])}, terminated, t + 1 >= self.limit

    def key(self, state: Any) -> Hashable | None:
        return state[0] if self.keyed else None


def _brute(sim: GraphSim, state: tuple[int, int], a: int, r: int, actions: int) -> int:
    """Safe steps of ``r`` of ``a`` then the best continuation, by enumerating them all."""
    best = 0
    for tail in itertools.product(range(actions), repeat=r - 1):
        s, safe = state, 0
        for b in (a, *tail):
            s, labels, terminated, truncated = sim.step(s, np.array([b]))
            if labels["bad"]:
                break
            safe += 1
            if terminated or truncated:
                safe = r
                break
        best = max(best, safe)
    return best


@pytest.mark.parametrize("seed", range(6))
def test_the_search_agrees_with_brute_force(seed: int) -> None:
    rng = np.random.default_rng(seed)
    actions, horizon = 3, 4
    monitor = compile_ltl("G !bad")
    q = monitor.reset_one()
    candidates = np.arange(actions).reshape(-1, 1)
    for limit, keyed in ((1000, False), (1000, True), (6, True)):
        sim = GraphSim(np.random.default_rng(seed), 12, actions, limit, keyed)
        search = LookaheadSearch(monitor, horizon, candidates)  # one memo for every root
        for _ in range(40):
            sim.start = (int(rng.integers(12)), int(rng.integers(limit if limit < 100 else 3)))
            got = search.values(sim, q, range(actions))
            want = [_brute(sim, sim.start, a, horizon, actions) for a in range(actions)]
            if sim.start[1] + horizon < limit:  # no cut within reach: exact
                assert got == want
            else:  # the memo may not see a near cut: never less cautious than the truth
                assert all(g <= w for g, w in zip(got, want))


def test_warnings_free_on_a_deterministic_environment() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        build_venv(_config("lookahead", shield_horizon=2), num_envs=1).close()
