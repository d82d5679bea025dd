"""Optimal and optimal-safe policies on a product MDP: value and policy iteration.

:func:`solve` maximises the expected discounted reward (a few value-iteration sweeps, then
policy iteration with exact sparse policy evaluation; ties go to the action listed first);
:func:`safe_actions` is the largest set of actions that keep the product, with probability
1, out of the violated states (a greatest fixpoint); :func:`reach_probability` is the least
or largest probability of reaching a set of states under a set of allowed actions (the
least through the states that can avoid the set for ever: see :func:`reach_values`).
:mod:`ltlsafe.verify.optimal` checks the resulting policies exactly and reports them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ltlsafe.errors import ConfigError
from ltlsafe.mdp.product import ExplicitMDP, ProductMDP

__all__ = [
    "TIE_TOL",
    "Solution",
    "reach_probability",
    "reach_values",
    "safe_actions",
    "solve",
]

#: Two actions whose values differ by at most this are tied (values are returns, ~1..100).
TIE_TOL = 1e-9
_WARM_SWEEPS = 60  # value-iteration sweeps before policy iteration (a good first policy)
_MAX_IMPROVEMENTS = 200
_MAX_REACH_SWEEPS = 100_000


@dataclass
class Solution:
    """An optimal policy of an :class:`~ltlsafe.mdp.product.ExplicitMDP`.

    Attributes:
        values: ``(n,)`` optimal discounted values (``-inf`` where no allowed action exists).
        q: ``(n, A)`` action values under ``values`` (``-inf`` for disallowed actions).
        policy: ``(n,)`` the chosen action of each state (0 where none is allowed).
        improvements: policy-iteration rounds; ``residual`` the final Bellman residual.
    """

    values: np.ndarray
    q: np.ndarray
    policy: np.ndarray
    improvements: int
    residual: float


def _q_values(
    reward: np.ndarray,
    matrix: sp.csr_array,
    values: np.ndarray,
    gamma: float,
    allowed: np.ndarray,
) -> np.ndarray:
    # States without an allowed action hold -inf; only disallowed rows reach them.
    q = reward.reshape(-1) + gamma * (matrix @ np.where(np.isfinite(values), values, 0.0))
    q = q.reshape(allowed.shape)
    q[~allowed] = -np.inf
    return q


def _greedy(q: np.ndarray, keep: np.ndarray | None) -> np.ndarray:
    """The first action within :data:`TIE_TOL` of the best; ``keep`` stays if still tied."""
    best = q.max(axis=1, keepdims=True)
    tied = q >= best - TIE_TOL
    choice = np.argmax(tied, axis=1)
    if keep is not None:
        still = tied[np.arange(len(keep)), keep]
        choice = np.where(still, keep, choice)
    return choice.astype(np.int64)


def _evaluate(
    reward: np.ndarray,
    matrix: sp.csr_array,
    policy: np.ndarray,
    gamma: float,
    domain: np.ndarray,
) -> np.ndarray:
    """Exact discounted values of ``policy`` on ``domain`` (closed under the policy)."""
    n_actions = reward.shape[1]
    states = np.flatnonzero(domain)
    rows = states * n_actions + policy[states]
    p = matrix[rows][:, states]
    system = (sp.identity(len(states), format="csc") - gamma * p).tocsc()
    values = np.full(len(domain), -np.inf)
    values[states] = spla.spsolve(system, reward.reshape(-1)[rows])
    return values


def solve(
    mdp: ExplicitMDP,
    gamma: float,
    *,
    allowed: np.ndarray | None = None,
    reward: np.ndarray | None = None,
) -> Solution:
    """Optimal discounted values and a deterministic optimal policy (policy iteration).

    Args:
        mdp: the MDP.
        gamma: discount in ``[0, 1)``.
        allowed: ``(n, A)`` bool, the actions a policy may take (default all); a state with
            none gets value ``-inf``. Allowed actions must lead to states with one.
        reward: ``(n, A)`` reward to maximise instead of ``mdp.reward``.

    Raises:
        ConfigError: ``gamma`` is not in ``[0, 1)``.
    """
    if not 0.0 <= gamma < 1.0:
        raise ConfigError(f"gamma: optimal references need a discount in [0, 1), got {gamma!r}")
    allowed = np.ones((mdp.n_states, mdp.n_actions), bool) if allowed is None else allowed
    reward = mdp.reward if reward is None else reward
    domain: np.ndarray = np.asarray(allowed.any(axis=1))
    matrix = mdp.matrix()
    values = np.where(domain, 0.0, -np.inf)
    for _ in range(_WARM_SWEEPS):  # value iteration: a first policy near the optimum
        new = _q_values(reward, matrix, values, gamma, allowed).max(axis=1)
        change = np.max(np.abs(new[domain] - values[domain]), initial=0.0)
        values = new
        if change < 1e-6:
            break
    policy = _greedy(_q_values(reward, matrix, values, gamma, allowed), None)
    rounds = 0
    while True:  # policy iteration: exact evaluation, then improve where strictly better
        rounds += 1
        values = _evaluate(reward, matrix, policy, gamma, domain)
        q = _q_values(reward, matrix, values, gamma, allowed)
        better = _greedy(q, policy)
        if np.array_equal(better, policy) or rounds >= _MAX_IMPROVEMENTS:
            break
        policy = better
    # Ties go to the first action listed, whatever the iteration visited on the way; the
    # values are those of the policy returned.
    first = _greedy(q, None)
    if not np.array_equal(first[domain], policy[domain]):
        policy = first
        values = _evaluate(reward, matrix, policy, gamma, domain)
        q = _q_values(reward, matrix, values, gamma, allowed)
    residual = float(np.max(q.max(axis=1)[domain] - values[domain], initial=0.0))
    return Solution(values, q, np.where(domain, policy, 0), rounds, residual)


def safe_actions(product: ProductMDP) -> np.ndarray:
    """``(n, A)`` the actions that keep the product out of violated states for ever.

    The greatest set of non-violated states in which some action has all its outcomes in
    the set (terminal states loop on themselves); an action is allowed when all its
    outcomes stay in it. A state without allowed actions cannot avoid a violation with
    certainty, whatever the policy does from there.
    """
    mdp = product.mdp
    ok = ~product.violated
    possible = mdp.prob > 0
    while True:
        allowed = (~possible | ok[mdp.nxt]).all(axis=2) & ok[:, None]
        keep = ok & allowed.any(axis=1)
        if np.array_equal(keep, ok):
            return allowed
        ok = keep


def reach_probability(
    mdp: ExplicitMDP, target: np.ndarray, allowed: np.ndarray, *, maximise: bool
) -> float:
    """Least or largest probability of reaching ``target`` over policies using ``allowed``."""
    return float(mdp.initial @ reach_values(mdp, target, allowed, maximise=maximise))


def reach_values(
    mdp: ExplicitMDP, target: np.ndarray, allowed: np.ndarray, *, maximise: bool
) -> np.ndarray:
    """``(n,)`` least or largest probability of reaching ``target`` from each state.

    The largest: value iteration from below (``target`` 1, every other state 0), which
    converges to the least fixpoint, the reachability value. The least is computed as
    ``1 −`` the largest probability of reaching, before ``target``, the states from which
    ``target`` can be avoided for ever (:func:`_avoidable`): iterating the minimum from
    below instead stops far short of the value when the only way to avoid ``target`` for a
    while is to wait where it is reached very slowly (on BridgeCrossing, waiting far from
    the lava accrues ~1e-16 per step, so the iteration stopped at 1e-15 where the least
    probability of ever entering the lava is 8.7e-4). Every run that never reaches those
    states stays in a region with no end component that avoids ``target``, so it reaches
    ``target`` with probability 1: the two values agree. A state with no allowed action
    counts 0.
    """
    if maximise:
        return _reach_from_below(mdp, target, ~target, allowed)
    avoid = _avoidable(mdp, target, allowed)
    escape = _reach_from_below(mdp, avoid, ~target & ~avoid, allowed)
    least: np.ndarray = np.where(target, 1.0, np.clip(1.0 - escape, 0.0, 1.0))
    return least


def _avoidable(mdp: ExplicitMDP, target: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    """``(n,)`` the states from which some policy (using ``allowed``) never reaches ``target``.

    A greatest fixpoint: keep the states with an allowed action whose every outcome stays in
    the set (a state with no allowed action counts as one that stops there: it stays).
    """
    ok = ~np.asarray(target, dtype=bool)
    possible = mdp.prob > 0
    stuck = ~allowed.any(axis=1)
    while True:
        stays = (~possible | ok[mdp.nxt]).all(axis=2) & allowed
        keep = ok & (stays.any(axis=1) | stuck)
        if np.array_equal(keep, ok):
            return ok
        ok = keep


def _reach_from_below(
    mdp: ExplicitMDP, goal: np.ndarray, free: np.ndarray, allowed: np.ndarray
) -> np.ndarray:
    """Largest probability of reaching ``goal`` through ``free`` states (others count 0)."""
    matrix = mdp.matrix()
    x = goal.astype(np.float64)
    for _ in range(_MAX_REACH_SWEEPS):
        q = (matrix @ x).reshape(mdp.n_states, mdp.n_actions)
        best = np.where(allowed, q, -np.inf).max(axis=1)
        new = np.where(goal, 1.0, np.where(free & np.isfinite(best), best, 0.0))
        if np.max(np.abs(new - x), initial=0.0) < 1e-13:
            x = new
            break
        x = new
    return x


# ------------------------------------------------------------------ exact evaluation
