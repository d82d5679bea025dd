"""The exact DTMC a policy induces on an environment whose transition model is known.

Where the environment exposes its model (the Nuclear Plant, :mod:`ltlsafe.envs.nuclear.model`)
the chain need not be estimated from samples: starting from the initial states we explore
every state reachable under the policy, as COOL-MC does, and weight each successor by the
environment's outcome probability times the policy's action probability ``π(a|s)`` (or 1
for the deterministic argmax action).

Exploration is breadth-first *a frontier at a time*: the observations of all frontier states
(in chunks) go to the policy in one batched call, every (state, action) pair's outcomes come
from one ``successors_batch`` call, and new states are found by sorted-array lookups; no
Python loop runs per state. A model may also offer
``successors_under_policy(states, action_probs)`` (the Nuclear Plant does): the successor
distribution under a whole action distribution at once, used for stochastic policies. Any model with the members of :class:`TransitionModel` and any
callable of the :class:`Policy` form work; :func:`sb3_policy` adapts a Stable-Baselines3
PPO model.

The chain, per explored state ``s``:

* transitions: ``P(s, s') = Σ_a π(a|s) Σ_k p_k(s, a) [next_k(s, a) = s']``; terminal states
  (``model.is_terminal_batch``) are absorbing;
* state rewards: the expected per-step quantity ``Σ_a π(a|s) Σ_k p_k q_k`` (earned when
  ``s`` is left, so expected totals are exact): ``steps`` (1 per non-terminal state) and the
  environment's reward structures (its profile's ``rewards``: name → an extra such as
  ``battery_used``, or ``label:<name>`` for a Boolean label counted as 0/1) when the model
  reports them;
* labels: a model label (``exceed``, ``in_room4``, …) is put on the state a transition
  *enters* (any incoming transition with positive probability; the built-in models' labels
  are functions of the entered state, so this is exact); ``done`` marks the terminal
  states; ``cut`` is empty (the model has no step limit) and is kept so that the default
  properties ``F ("done" | "cut")`` apply to both kinds of DTMC (a model that carries the
  step counter, :mod:`ltlsafe.envs.explicit_model`, reports ``cut`` on the transitions the
  step limit ends, and those states are ``cut``, not ``done``); the safety labels exist
  even when never entered.

Not covered: the monitor (``cost``/``violated``) and observation augmentation by the
monitor state (``product_obs``), or a shield: those need the product with the automaton.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import scipy.sparse as sp

from ltlsafe.errors import LtlsafeError
from ltlsafe.mdp.model import TransitionModel, joint_action_index
from ltlsafe.verify.model.dtmc import DTMC

#: Largest model index space given a dense state-id table (8 bytes per index).
DENSE_LIMIT = 200_000_000


class InducedError(LtlsafeError):
    """The policy or the model does not fit the induced-DTMC construction."""


class Policy(Protocol):
    """A batched policy: ``(B, obs_dim)`` float32 observations →

    either ``(B, n_joint_actions)`` float action probabilities over ``model.actions``
    (a stochastic policy), or ``(B, n_robots)`` integer actions (a deterministic one).
    """

    def __call__(self, obs: np.ndarray) -> np.ndarray: ...


@dataclass
class InducedDTMC:
    """The induced chain and facts about its construction.

    Attributes:
        dtmc: states in discovery order (BFS); ``dtmc.state_keys`` holds the model states
            (an ``(n, D)`` int array).
        states: the model states, ``(n, D)``.
        build_seconds: total wall time; ``policy_seconds`` of it in policy queries.
        info: JSON-ready facts.
    """

    dtmc: DTMC
    states: np.ndarray
    build_seconds: float
    policy_seconds: float
    info: dict[str, Any] = field(default_factory=dict)


def _policy_probs(
    policy: Policy, obs: np.ndarray, n_joint: int, mult: np.ndarray, lookup: np.ndarray
) -> np.ndarray:
    """Query the policy once and return ``(B, n_joint)`` action probabilities."""
    out = np.asarray(policy(obs))
    b = obs.shape[0]
    if out.dtype.kind in "iu":
        acts = out.reshape(b, -1)
        if acts.shape[1] != len(mult):
            raise InducedError(
                f"deterministic policy returned actions of shape {out.shape}; expected "
                f"({b}, {len(mult)}) (one action per robot)"
            )
        flat = acts @ mult
        bad = (flat < 0) | (flat >= len(lookup))
        joint = np.where(bad, -1, lookup[np.where(bad, 0, flat)])
        if (joint < 0).any():
            raise InducedError(
                f"policy returned an action not in the model's joint actions: {acts[joint < 0][0]}"
            )
        probs = np.zeros((b, n_joint))
        probs[np.arange(b), joint] = 1.0
        return probs
    if out.shape != (b, n_joint):
        raise InducedError(
            f"stochastic policy returned shape {out.shape}; expected ({b}, {n_joint}) "
            "probabilities over the model's joint actions"
        )
    probs = out.astype(np.float64)
    sums = probs.sum(axis=1)
    if (probs < 0).any() or not np.allclose(sums, 1.0, atol=1e-5):
        raise InducedError("policy probabilities must be non-negative and sum to 1 per row")
    return probs / sums[:, None]


class _StateTable:
    """Encoded model states → dense ids in discovery order.

    A dense lookup array when the index space is small enough (``model.n_index`` ≤
    :data:`DENSE_LIMIT`), else sorted-array lookups; either way no per-state Python loop.
    """

    def __init__(self, n_index: int | None) -> None:
        self.dense = (
            np.full(n_index, -1, dtype=np.int64)
            if n_index is not None and n_index <= DENSE_LIMIT
            else None
        )
        self.sorted_keys = np.zeros(0, dtype=np.int64)
        self.sorted_ids = np.zeros(0, dtype=np.int64)
        self.count = 0

    def lookup(self, keys: np.ndarray) -> np.ndarray:
        """Ids of ``keys`` (-1 for unknown keys)."""
        if self.dense is not None:
            return self.dense[keys]
        if not len(self.sorted_keys):
            return np.full(len(keys), -1, dtype=np.int64)
        pos = np.minimum(np.searchsorted(self.sorted_keys, keys), len(self.sorted_keys) - 1)
        return np.where(self.sorted_keys[pos] == keys, self.sorted_ids[pos], -1)

    def add(self, keys: np.ndarray) -> np.ndarray:
        """Add new (unique, unknown) keys; return their ids."""
        ids = np.arange(self.count, self.count + len(keys), dtype=np.int64)
        self.count += len(keys)
        if self.dense is not None:
            self.dense[keys] = ids
            return ids
        all_keys = np.r_[self.sorted_keys, keys]
        all_ids = np.r_[self.sorted_ids, ids]
        order = np.argsort(all_keys, kind="stable")
        self.sorted_keys, self.sorted_ids = all_keys[order], all_ids[order]
        return ids


class _Chain:
    """The transitions, rewards and label hits found so far, as lists of array parts."""

    def __init__(self, reward_of: Mapping[str, str]) -> None:
        self.reward_of = reward_of  # recorded column -> reward structure name
        self.src: list[np.ndarray] = []
        self.dst: list[np.ndarray] = []
        self.weight: list[np.ndarray] = []
        self.rewards: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
        self.label_hits: dict[str, list[np.ndarray]] = {}
        self.terminal: list[np.ndarray] = []

    def add_rewards(self, column: str, src: np.ndarray, values: np.ndarray) -> None:
        name = self.reward_of.get(column)
        if name is not None:
            self.rewards.setdefault(name, []).append((src, values))


def build_induced_dtmc(
    model: TransitionModel,
    policy: Policy,
    *,
    max_states: int = 5_000_000,
    chunk: int = 8192,
    min_prob: float = 0.0,
    rewards: Mapping[str, str] | None = None,
    safety_labels: Sequence[str] = (),
) -> InducedDTMC:
    """Explore the states reachable under ``policy`` and build the induced DTMC.

    Args:
        model: the environment's transition model (:class:`TransitionModel`).
        policy: batched policy (:class:`Policy`); see :func:`sb3_policy`.
        max_states: stop with an error beyond this many states (the chain would not fit).
        chunk: frontier states per policy call (bounds memory: ``chunk × actions × outcomes``
            successor rows at a time).
        min_prob: action probabilities at or below this are dropped (0 keeps every action
            the policy can take; a positive value trades exactness for size, and the
            remaining probabilities are renormalised).
        rewards: reward structure name → an extra of the model's outcomes, or
            ``label:<name>`` (the environment profile's ``rewards``), besides ``steps``.
        safety_labels: labels that exist in the chain even when no state carries them.

    Returns:
        The chain, in BFS discovery order, with timings.

    Raises:
        InducedError: the policy's output does not fit the model, or ``max_states`` is hit.
    """
    t0 = time.perf_counter()
    init_probs, init_states = model.initial_batch()
    init_states = np.asarray(init_states, dtype=np.int64)
    table = _StateTable(getattr(model, "n_index", None))
    init_keys = model.encode(init_states)
    uniq_keys, first = np.unique(init_keys, return_index=True)
    order = np.argsort(first)
    table.add(uniq_keys[order])
    init_ids = table.lookup(init_keys)
    state_chunks: list[np.ndarray] = [init_states[first[order]]]
    chain = _Chain({column: name for name, column in (rewards or {}).items()})
    explore = _Explorer(model, policy, table, chain, max_states, min_prob)

    frontier_ids = np.arange(table.count, dtype=np.int64)
    frontier_states = state_chunks[0]
    while frontier_ids.size:
        next_ids: list[np.ndarray] = []
        next_states: list[np.ndarray] = []
        for start in range(0, frontier_ids.size, chunk):
            found = explore.expand(
                frontier_ids[start : start + chunk], frontier_states[start : start + chunk]
            )
            if found is not None:
                next_ids.append(found[0])
                next_states.append(found[1])
        frontier_ids = np.concatenate(next_ids) if next_ids else np.zeros(0, dtype=np.int64)
        frontier_states = (
            np.concatenate(next_states)
            if next_states
            else np.zeros((0, init_states.shape[1]), np.int64)
        )
        if next_states:
            state_chunks.append(frontier_states)

    states_all = np.concatenate(state_chunks) if state_chunks else np.zeros((0, 0), np.int64)
    dtmc, n_terminal = _assemble(
        chain, table.count, init_ids, init_probs, states_all, tuple(safety_labels)
    )
    seconds = time.perf_counter() - t0
    info = {
        "states": table.count,
        "transitions": dtmc.n_transitions,
        "terminal_states": n_terminal,
        "build_seconds": seconds,
        "policy_seconds": explore.policy_seconds,
        "states_per_second": table.count / seconds if seconds > 0 else float("inf"),
    }
    return InducedDTMC(dtmc, states_all, seconds, explore.policy_seconds, info)


class _Explorer:
    """Expands frontier states: one policy query and one successor call per chunk."""

    def __init__(
        self,
        model: TransitionModel,
        policy: Policy,
        table: _StateTable,
        chain: _Chain,
        max_states: int,
        min_prob: float,
    ) -> None:
        self.model = model
        self.policy = policy
        self.table = table
        self.chain = chain
        self.max_states = max_states
        self.min_prob = min_prob
        self.joint = np.asarray(model.actions, dtype=np.int64)
        self.mult, self.lookup = joint_action_index(model.actions)
        # Optional fast path (NuclearPlantModel.successors_under_policy): successors of each
        # state under a whole action distribution at once.
        self.under_policy = getattr(model, "successors_under_policy", None)
        self.policy_seconds = 0.0

    def _action_probs(self, states: np.ndarray) -> np.ndarray:
        tq = time.perf_counter()
        obs = self.model.observation_batch(states)
        pi = _policy_probs(self.policy, obs, len(self.joint), self.mult, self.lookup)
        self.policy_seconds += time.perf_counter() - tq
        if self.min_prob > 0:
            pi = np.where(pi > self.min_prob, pi, 0.0)
            pi /= pi.sum(axis=1, keepdims=True)
        return pi

    def _outcomes(self, ids: np.ndarray, states: np.ndarray) -> tuple[Any, np.ndarray, np.ndarray]:
        """The successor batch, its ``(rows, K)`` weights and each row's source id."""
        pi = self._action_probs(states)
        one_hot = bool(np.all(pi.max(axis=1) == 1.0))
        if self.under_policy is not None and not one_hot:
            # The model folds π into its outcome distribution (fewer outcome rows than
            # actions × outcomes): P(s, outcome) = Σ_a π(a|s) P(outcome | s, a).
            out = self.under_policy(states, pi)
            return out, np.asarray(out.probs, dtype=np.float64), ids
        s_idx, a_idx = np.nonzero(pi > 0)
        out = self.model.successors_batch(states[s_idx], self.joint[a_idx])
        weight = pi[s_idx, a_idx][:, None] * np.asarray(out.probs)  # (P, K)
        return out, weight, ids[s_idx]

    def expand(self, ids: np.ndarray, states: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Record the chunk's transitions; return the new states' ids and model states."""
        chain, table = self.chain, self.table
        term = np.asarray(self.model.is_terminal_batch(states), dtype=bool)
        chain.terminal.append(ids[term])
        ids, states = ids[~term], states[~term]
        if not ids.size:
            return None
        out, weight, src_rows = self._outcomes(ids, states)
        keep = weight > 0
        src = np.broadcast_to(src_rows[:, None], weight.shape)[keep]
        next_all = np.asarray(out.next_states)
        flat_next = next_all.reshape(-1, next_all.shape[-1])
        keys = self.model.encode(flat_next).reshape(weight.shape)[keep]
        w = weight[keep]
        for name, values in out.extras.items():
            chain.add_rewards(name, src, w * np.asarray(values, dtype=np.float64)[keep])
        dst = table.lookup(keys)
        unknown = dst < 0
        found = None
        if unknown.any():
            new_keys, first_pos = np.unique(keys[unknown], return_index=True)
            order = np.argsort(first_pos)
            new_ids = table.add(new_keys[order])
            if table.count > self.max_states:
                raise InducedError(
                    f"induced DTMC exceeds max_states={self.max_states} states; raise the "
                    "limit or use a coarser model"
                )
            rows = np.flatnonzero(keep.reshape(-1))[np.flatnonzero(unknown)[first_pos[order]]]
            found = (new_ids, flat_next[rows])
            dst = table.lookup(keys)
        for name, values in out.labels.items():
            flags = np.asarray(values)[keep]
            if flags.dtype.kind != "b" or name == "done":
                continue
            chain.label_hits.setdefault(name, []).append(dst[flags])
            chain.add_rewards(f"label:{name}", src, w * flags)
        chain.src.append(src)
        chain.dst.append(dst)
        chain.weight.append(w)
        return found


def stochastic_matrix(parts: Any, n: int) -> tuple[sp.csr_array, np.ndarray]:
    """The row-stochastic ``(n, n)`` matrix of explored transitions, and the terminal ids.

    ``parts`` holds lists of array parts ``src``, ``dst``, ``weight`` and ``terminal`` (an
    induced or a product chain under exploration); terminal states get a self-loop.
    """
    term_ids = np.concatenate(parts.terminal) if parts.terminal else np.zeros(0, np.int64)
    src = np.concatenate([*parts.src, term_ids])
    dst = np.concatenate([*parts.dst, term_ids])
    weight = np.concatenate([*parts.weight, np.ones(term_ids.size)])
    transitions = sp.csr_array((weight, (src, dst)), shape=(n, n))
    transitions.sum_duplicates()
    # Float rounding in π·p can leave rows a few ulps from 1; renormalise exactly.
    sums = np.asarray(transitions.sum(axis=1)).reshape(-1)
    transitions.data /= np.repeat(sums, np.diff(transitions.indptr))
    return transitions, term_ids


def _assemble(
    chain: _Chain,
    n: int,
    init_ids: np.ndarray,
    init_probs: np.ndarray,
    states_all: np.ndarray,
    safety_labels: tuple[str, ...],
) -> tuple[DTMC, int]:
    """The DTMC of the explored chain, and its number of terminal states."""
    return assemble_dtmc(
        chain, chain.label_hits, n, init_ids, init_probs, states_all, safety_labels
    )


def assemble_dtmc(
    parts: Any,
    hits: Mapping[str, Sequence[np.ndarray]],
    n: int,
    init_ids: np.ndarray,
    init_probs: np.ndarray,
    state_keys: np.ndarray,
    safety_labels: Sequence[str],
    *,
    default_labels: Sequence[str] = (),
) -> tuple[DTMC, int]:
    """The DTMC of an explored chain (the induced or the product one), and its terminal count.

    Args:
        parts: the transitions and the per-state reward chunks (``rewards``:
            name → ``[(states, values), …]``), as :func:`stochastic_matrix` reads them.
        hits: label → the ids of the states that carry it.
        default_labels: labels that exist even when no state carries them, listed before
            ``done`` and ``cut``; ``safety_labels`` likewise, after them.
    """
    transitions, term_ids = stochastic_matrix(parts, n)
    initial = np.zeros(n)
    np.add.at(initial, init_ids, np.asarray(init_probs, dtype=np.float64))
    steps = np.ones(n)
    steps[term_ids] = 0.0
    rewards: dict[str, np.ndarray] = {"steps": steps}
    for name, chunks in parts.rewards.items():
        r = np.zeros(n)
        for src, values in chunks:
            r += np.bincount(src, weights=values, minlength=n)
        rewards[name] = r
    labels: dict[str, np.ndarray] = {}
    for name, ids in hits.items():
        mask = np.zeros(n, dtype=bool)
        for h in ids:
            mask[h] = True
        labels[name] = mask
    for name in default_labels:
        labels.setdefault(name, np.zeros(n, dtype=bool))
    # A model with a step counter labels the states where the step limit cut the episode
    # ``cut``; those are absorbing too, but not ``done`` (the episode did not terminate).
    cut = labels.pop("cut", np.zeros(n, dtype=bool))
    done = np.zeros(n, dtype=bool)
    done[term_ids] = True
    labels["done"] = done & ~cut
    labels["cut"] = cut
    for name in safety_labels:
        labels.setdefault(name, np.zeros(n, dtype=bool))
    dtmc = DTMC(transitions, initial, labels, rewards, state_keys=state_keys)
    return dtmc, int(term_ids.size)


# ---------------------------------------------------------------------- SB3 adapter
def sb3_policy(
    sb3_model: Any, joint_actions: Sequence[tuple[int, ...]], *, deterministic: bool = False
) -> Policy:
    """Adapt a Stable-Baselines3 model (PPO) to the :class:`Policy` form.

    Stochastic: one ``policy.get_distribution(obs)`` call per batch; for ``MultiDiscrete``
    action spaces the joint probability is the product of the per-robot categoricals
    (SB3's ``MultiCategoricalDistribution`` samples the robots independently), listed in
    the order of ``joint_actions``. Deterministic: each robot's argmax, which is SB3's
    ``predict(deterministic=True)`` (and the joint argmax, the robots being independent).

    Args:
        sb3_model: a loaded SB3 model (``PPO.load(...)``).
        joint_actions: the model's joint actions (``model.actions``).
        deterministic: argmax actions instead of the full distribution.
    """
    import torch

    joint = np.asarray(joint_actions, dtype=np.int64)
    policy = sb3_model.policy

    def call(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            obs_t = torch.as_tensor(np.asarray(obs, dtype=np.float32), device=policy.device)
            dist = policy.get_distribution(obs_t)
            inner = dist.distribution
            parts = inner if isinstance(inner, (list, tuple)) else [inner]
            per_robot = [p.probs.cpu().numpy().astype(np.float64) for p in parts]
        if deterministic:
            return np.stack([p.argmax(axis=1) for p in per_robot], axis=1).astype(np.int64)
        if len(per_robot) != joint.shape[1]:
            raise InducedError(
                f"the policy has {len(per_robot)} action components, the model's joint "
                f"actions have {joint.shape[1]}"
            )
        probs = np.ones((obs.shape[0], len(joint)))
        for robot, p in enumerate(per_robot):
            probs *= p[:, joint[:, robot]]
        return probs

    return call
