"""Exact optimal reference policies: brute force on a toy model, independent cross-checks.

The toy is small enough to enumerate every deterministic stationary policy, of the model
for the unconstrained optimum and of a hand-built product (position, "the last step was a
hazard", "violated") for the safe one — neither enumeration uses the library's product,
solver or safe set. On a small Nuclear Plant instance the product explorer is checked
against the scalar ``successors`` API and the policies' rows against the induced-DTMC
builder the verifier already uses.
"""

from __future__ import annotations

import itertools
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from ltlsafe.logic import compile as compile_ltl
from ltlsafe.mdp.product import build_product
from ltlsafe.mdp.solve import TIE_TOL, reach_probability, safe_actions, solve
from ltlsafe.verify.check import check
from ltlsafe.verify.optimal import compute_optimal, policy_chain

GOAL, HAZARD_POS = 4, 2
STEP_COST, GOAL_REWARD, GAMMA = 0.5, 10.0, 0.9
# (move, probability) per action: 0 dash (+2 or nothing), 1 step (+1, or back by one)
MOVES = {0: ((2, 0.7), (0, 0.3)), 1: ((1, 0.85), (-1, 0.15))}
SPEC = "G (hazard -> X !hazard)"  # never two hazard steps in a row: the monitor has memory


def _moves(pos: int, action: int) -> list[tuple[int, float]]:
    return [(min(max(pos + d, 0), GOAL), p) for d, p in MOVES[action]]


class ToyModel:
    """Positions 0..4 on a line, goal 4 (terminal); entering position 2 is a hazard."""

    actions = [(0,), (1,)]

    def initial_batch(self) -> tuple[np.ndarray, np.ndarray]:
        return np.ones(1), np.zeros((1, 1), dtype=np.int64)

    def is_terminal_batch(self, states: np.ndarray) -> np.ndarray:
        return np.asarray(states)[:, 0] == GOAL

    def encode(self, states: np.ndarray) -> np.ndarray:
        return np.asarray(states, dtype=np.int64)[:, 0]

    def observation_batch(self, states: np.ndarray) -> np.ndarray:
        return np.asarray(states, dtype=np.float32)

    def successors_batch(self, states: np.ndarray, actions: np.ndarray) -> Any:
        pos, act = np.asarray(states)[:, 0], np.asarray(actions)[:, 0]
        rows = [_moves(int(p), int(a)) for p, a in zip(pos, act)]
        nxt = np.array([[q for q, _ in r] for r in rows])
        probs = np.array([[p for _, p in r] for r in rows])
        moved = nxt != pos[:, None]
        return SimpleNamespace(
            probs=probs,
            next_states=nxt[:, :, None],
            rewards=-STEP_COST + GOAL_REWARD * (nxt == GOAL),
            labels={"hazard": nxt == HAZARD_POS, "goal": nxt == GOAL},
            extras={"fuel": moved.astype(np.float64)},
        )


def _solve_chain(p: np.ndarray, r: np.ndarray, gamma: float) -> np.ndarray:
    return np.linalg.solve(np.eye(len(r)) - gamma * p, r)


def _model_brute_force() -> tuple[np.ndarray, tuple[int, ...]]:
    """Per state, the best discounted value over all 2**4 model policies; a best policy."""
    best, best_policy = np.full(GOAL + 1, -np.inf), ()
    for policy in itertools.product((0, 1), repeat=GOAL):
        p, r = np.zeros((GOAL + 1, GOAL + 1)), np.zeros(GOAL + 1)
        p[GOAL, GOAL] = 1.0
        for s in range(GOAL):
            for q, pr in _moves(s, policy[s]):
                p[s, q] += pr
                r[s] += pr * (-STEP_COST + GOAL_REWARD * (q == GOAL))
        value = _solve_chain(p, r, GAMMA)
        if value[0] > best[0]:
            best_policy = policy
        best = np.maximum(best, value)
    return best, best_policy


def _product_states() -> list[tuple[int, bool, bool]]:
    return [(s, h, v) for s in range(GOAL + 1) for h in (False, True) for v in (False, True)]


def _product_chain(choice: dict[tuple[int, bool, bool], int]) -> tuple[np.ndarray, ...]:
    """Hand-built product chain: transitions, discounted reward, violated and goal flags."""
    states = _product_states()
    index = {x: i for i, x in enumerate(states)}
    n = len(states)
    p, r = np.zeros((n, n)), np.zeros(n)
    for (s, h, v), i in index.items():
        if s == GOAL:
            p[i, i] = 1.0
            continue
        for q, pr in _moves(s, choice.get((s, h, v), 0)):
            hazard = q == HAZARD_POS
            p[i, index[(q, hazard, v or (h and hazard))]] += pr
            r[i] += pr * (-STEP_COST + GOAL_REWARD * (q == GOAL))
    violated = np.array([v for _, _, v in states])
    return p, r, violated, index[(0, False, False)]


def _p_reach(p: np.ndarray, target: np.ndarray, start: int) -> float:
    """P(reach target) in a chain: a linear system on the states that can reach it."""
    can = target.copy()
    while True:  # backwards closure: states with an edge into ``can``
        more = can | (p[:, can].sum(axis=1) > 0)
        if (more == can).all():
            break
        can = more
    x = target.astype(float)
    free = can & ~target
    if free.any():
        a = np.eye(int(free.sum())) - p[np.ix_(free, free)]
        x[free] = np.linalg.solve(a, p[np.ix_(free, target)].sum(axis=1))
    return float(x[start])


def _safe_brute_force() -> float:
    """Best discounted value among the product policies that never violate."""
    live = [x for x in _product_states() if x[0] != GOAL and not x[2]]
    best = -np.inf
    for actions in itertools.product((0, 1), repeat=len(live)):
        p, r, violated, start = _product_chain(dict(zip(live, actions)))
        if _p_reach(p, violated, start) > 1e-12:
            continue
        best = max(best, _solve_chain(p, r, GAMMA)[start])
    return best


@pytest.fixture(scope="module")
def toy_product() -> Any:
    return build_product(ToyModel(), compile_ltl(SPEC), {"fuel": "fuel", "hazards": "label:hazard"})


def test_unconstrained_optimum_equals_brute_force(toy_product: Any) -> None:
    model, _ = toy_product.model_mdp()
    assert model.n_states == GOAL + 1  # every position; states are sorted by key = position
    solution = solve(model, GAMMA)
    best, _ = _model_brute_force()
    np.testing.assert_allclose(solution.values, best, atol=1e-9)
    assert solution.residual <= 1e-9


def test_safe_optimum_equals_brute_force(toy_product: Any) -> None:
    mdp = toy_product.mdp
    allowed = safe_actions(toy_product)
    safe = solve(mdp, GAMMA, allowed=allowed)
    best = _safe_brute_force()
    assert np.isfinite(best)
    assert float(mdp.initial @ np.where(mdp.initial > 0, safe.values, 0.0)) == pytest.approx(
        best, abs=1e-9
    )
    # The constraint costs here: the unconstrained optimum is strictly better.
    assert _model_brute_force()[0][0] > best + 1e-6
    chain = policy_chain(toy_product, safe.policy)
    assert check(chain, ['P=? [F "violated"]'], backend="builtin")[0] == 0.0


def test_unconstrained_optimum_violates_as_the_hand_built_product_says(toy_product: Any) -> None:
    _, policy = _model_brute_force()
    p, _, violated, start = _product_chain(
        {x: policy[x[0]] for x in _product_states() if x[0] != GOAL}
    )
    expected = _p_reach(p, violated, start)
    assert expected > 0.1  # the toy is built so that the fast route risks two hazards
    model, ids = toy_product.model_mdp()
    free = solve(model, GAMMA)
    chain = policy_chain(toy_product, free.policy[ids])
    assert check(chain, ['P=? [F "violated"]'], backend="builtin")[0] == pytest.approx(expected)
    tied = (free.q >= free.values[:, None] - TIE_TOL)[ids]
    lo = reach_probability(toy_product.mdp, toy_product.violated, tied, maximise=False)
    hi = reach_probability(toy_product.mdp, toy_product.violated, tied, maximise=True)
    assert lo == pytest.approx(expected) and hi == pytest.approx(expected)  # no ties here


def test_no_safe_policy_when_every_start_violates() -> None:
    # Start at 1 with every position >= 2 a hazard: both actions risk entering one
    # (dash to 3, step to 2), so G !hazard cannot hold with probability 1.
    class Cornered(ToyModel):
        def initial_batch(self) -> tuple[np.ndarray, np.ndarray]:
            return np.ones(1), np.ones((1, 1), dtype=np.int64)

        def successors_batch(self, states: np.ndarray, actions: np.ndarray) -> Any:
            out = super().successors_batch(states, actions)
            out.labels["hazard"] = out.next_states[:, :, 0] >= HAZARD_POS
            return out

    product = build_product(Cornered(), compile_ltl("G !hazard"))
    allowed = safe_actions(product)
    starts = product.mdp.initial > 0
    assert not allowed[starts].any()
    # Position 0 is no refuge: stepping from it reaches 1 with probability 0.85.
    assert not allowed[(product.states[:, 0] == 0) & ~product.violated].any()


def test_a_model_without_rewards_is_refused() -> None:
    class NoRewards(ToyModel):
        def successors_batch(self, states: np.ndarray, actions: np.ndarray) -> Any:
            out = super().successors_batch(states, actions)
            del out.rewards
            return out

    from ltlsafe.errors import ConfigError

    with pytest.raises(ConfigError, match="rewards"):
        build_product(NoRewards(), compile_ltl(SPEC))
    with pytest.raises(ConfigError, match="'label:nothing'"):
        build_product(ToyModel(), compile_ltl(SPEC), {"x": "label:nothing"})


# ------------------------------------------------------------------ small Nuclear Plant
# 673 states; the constraint matters here (the unconstrained optimum risks exceed).
SMALL = {"layout": "hub", "visit_target": 1, "room4_limit": 1}


def _config(**options: Any) -> Any:
    from ltlsafe.config import TrainConfig

    return TrainConfig.from_dict({"env": "nuclear", "env_options": options})


def _scalar_tables(model: Any) -> tuple[int, np.ndarray, Any, np.ndarray]:
    """Through the scalar ``successors``: state count, (n, A) reward, (n·A, n) P, exceed."""
    import scipy.sparse as sp

    start = model.initial_states()[0][1]
    index, order = {start: 0}, [start]
    n_act = len(model.actions)
    rows, cols, probs, reward, exceed = [], [], [], [], {0: False}
    i = 0
    while i < len(order):
        state = order[i]
        for a in range(n_act):
            out = [(1.0, state, 0.0, {}, {})] if model.is_terminal(state) else None
            for p, nxt, rew, labels, _ in out or model.successors(state, a):
                if nxt not in index:
                    index[nxt] = len(order)
                    order.append(nxt)
                rows.append(i * n_act + a)
                cols.append(index[nxt])
                probs.append(p)
                reward.append((i * n_act + a, p * rew))
                exceed[index[nxt]] = exceed.get(index[nxt], False) or labels.get("exceed", False)
        i += 1
    n = len(order)
    trans = sp.csr_array((probs, (rows, cols)), shape=(n * n_act, n))
    r = np.zeros(n * n_act)
    for row, value in reward:
        r[row] += value
    return n, r.reshape(n, n_act), trans, np.array([exceed[k] for k in range(n)])


def _scalar_optimum(reward: np.ndarray, trans: Any, allowed: np.ndarray) -> float:
    """Plain value iteration at gamma 0.95 restricted to ``allowed``; the start's value."""
    domain = allowed.any(axis=1)
    v = np.zeros(len(reward))
    for _ in range(5000):
        q = np.where(allowed, reward + 0.95 * (trans @ v).reshape(reward.shape), -np.inf)
        new = np.where(domain, q.max(axis=1), 0.0)
        if np.max(np.abs(new - v)) < 1e-12:
            break
        v = new
    return float(v[0])


def test_small_nuclear_matches_scalar_value_iteration() -> None:
    from ltlsafe.envs.nuclear.model import NuclearPlantModel

    model = NuclearPlantModel(**SMALL)
    n, reward, trans, exceed = _scalar_tables(model)
    free = _scalar_optimum(reward, trans, np.ones(reward.shape, bool))
    # G !exceed by hand: the largest set of non-exceed states some action never leaves.
    ok = ~exceed
    while True:
        leaves = (trans @ (~ok).astype(float)).reshape(reward.shape) > 0
        allowed = ~leaves & ok[:, None]
        if (allowed.any(axis=1) == ok).all():
            break
        ok = allowed.any(axis=1)
    safe = _scalar_optimum(reward, trans, allowed)
    report = compute_optimal(_config(**SMALL))
    assert report.sizes["model_states"] == n
    assert report.unconstrained.discounted_return == pytest.approx(free, abs=1e-8)
    assert report.safe is not None
    assert report.safe.discounted_return == pytest.approx(safe, abs=1e-8)
    assert report.safe.p_violation == 0.0
    assert report.safe.discounted_return < report.unconstrained.discounted_return - 1e-3
    assert report.unconstrained.p_violation > 0.1


def test_unconstrained_row_matches_the_induced_dtmc_builder() -> None:
    from ltlsafe.envs.nuclear.model import NuclearPlantModel
    from ltlsafe.envs.nuclear.profile import NUCLEAR
    from ltlsafe.verify.build.induced import build_induced_dtmc

    config = _config(**SMALL)
    model = NuclearPlantModel(**SMALL)
    product = build_product(model, compile_ltl(config.resolved_spec), NUCLEAR.rewards)
    model_mdp, ids = product.model_mdp()
    free = solve(model_mdp, config.gamma)
    # The optimal policy as an observation -> joint action table (observations are a
    # bijection of model states).
    first = np.unique(ids, return_index=True)[1]
    obs = model.observation_batch(product.states[first])
    table = {o.tobytes(): model.actions[int(a)] for o, a in zip(obs, free.policy)}

    def policy(batch: np.ndarray) -> np.ndarray:
        return np.array([table[o.tobytes()] for o in batch], dtype=np.int64)

    built = build_induced_dtmc(model, policy, rewards=NUCLEAR.rewards, safety_labels=("exceed",))
    end = '("done" | "cut")'
    props = [
        f'R{{"steps"}}=? [F {end}]',
        f'R{{"battery"}}=? [F {end}]',
        f'R{{"radiation"}}=? [F {end}]',
        'P=? [F "exceed"]',
    ]
    expected = check(built.dtmc, props, backend="builtin")
    row = compute_optimal(config).unconstrained.row()
    got = [row["steps"], row["battery"], row["radiation"], row["p_violation"]]
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)
