"""The exact DTMC a policy induces together with the spec's monitor, a shield included.

:mod:`ltlsafe.verify.build.induced` explores the model alone, which is exact only for a
policy that reads the model's observation and nothing else. A policy behind a shield, or
one that reads the monitor state (``product_obs``), depends on the monitor too; its chain
lives on the product ``(model state, monitor state, violated)``, where ``violated`` records
that a violation happened earlier in the episode (as in :mod:`ltlsafe.mdp.product`). From
each product state:

1. the policy sees the model's observation, with the monitor state one-hot appended when
   the run used ``product_obs`` (:class:`~ltlsafe.safety.product.ProductObservation`), and
   gives its action distribution (or its argmax action);
2. in a shield run, every proposed joint action goes through the very
   :class:`~ltlsafe.safety.shield.Shield` the constraint layer runs (same candidate order,
   same tie-break by the policy's per-sub-action probabilities when the run breaks ties
   that way), with the copy's monitor state; the one-step shield predicts a candidate's
   labels as the worst case over the model's outcomes (a label is on if some outcome of
   positive probability has it, a numeric signal its least value — what the built-in
   cores' ``predict_labels`` return, and what simulation gives on a deterministic
   environment); the model shield reads its table; the lookahead shield runs its very
   search (:class:`~ltlsafe.safety.lookahead.LookaheadSearch`) on the model instead of on
   simulated copies (:class:`ModelSimulator`: a deterministic model's one successor, with
   ``cut`` for the time limit's truncation), which is what simulation gives on the
   deterministic environment such a run needs;
   a ``maskable_ppo`` run's policy proposes from its distribution under the shield's
   action mask (:class:`MaskedPolicy`: each sub-action's probabilities restricted to the
   values the mask allows and renormalised, or their argmax), as it acts at run time;
3. each outcome of the executed action steps the monitor on the outcome's labels; the
   episode's end (a model-terminal state) takes the monitor's final verdict (``truncated``
   when the model reports ``cut``), as the layer does at run time.

The chain's labels: the model's labels (on the state a transition enters), ``violated``
(a violation has been counted or the verdict is VIOLATED: ``P=? [F "violated"]`` is the
probability that an episode violates the spec), ``done`` and ``cut``. Its rewards: ``steps``,
``cost`` (violations counted per step, the layer's cost), ``interventions`` and
``shield_failures`` (expected per step), and the profile's reward structures.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ltlsafe.logic import Verdict
from ltlsafe.mdp.model import joint_action_index
from ltlsafe.mdp.product import ProductKeys
from ltlsafe.safety.action_mask import SafeActionMask, joint_actions
from ltlsafe.safety.constraint import CostMonitor, MonitorLike
from ltlsafe.safety.lookahead import LookaheadSearch, LookaheadShield
from ltlsafe.safety.model_shield import ModelShield, ShieldTable
from ltlsafe.safety.product import ProductObservation
from ltlsafe.safety.shield import Shield
from ltlsafe.verify.build.induced import (
    InducedDTMC,
    InducedError,
    Policy,
    _policy_probs,
    _StateTable,
    assemble_dtmc,
)
from ltlsafe.verify.model.dtmc import DTMC

#: ``(B, d)`` observations → per-sub-action probabilities (``m`` arrays ``(B, nvec[j])``).
TieBreak = Callable[[np.ndarray], Sequence[np.ndarray] | None]


@dataclass(frozen=True)
class LookaheadReplay:
    """The ``shield`` of a ``shield_kind: lookahead`` run: its horizon ``k``."""

    horizon: int


@dataclass(frozen=True)
class MaskedPolicy:
    """A masking learner's proposals: its per-sub-action probabilities under the shield's mask.

    Attributes:
        probs: ``(B, d)`` observations → per-sub-action probabilities (unmasked).
        deterministic: The argmax of the masked probabilities (else the masked distribution).
    """

    probs: Callable[[np.ndarray], Sequence[np.ndarray] | None]
    deterministic: bool


class ModelSimulator:
    """The lookahead search's simulator on a deterministic explicit model, from one state.

    A state is a model state row ``(D,)``; its key is the model's encoding (which carries the
    step counter of a time-limited model, so every memoised result is exact).

    Raises:
        InducedError: from :meth:`step`, an action with more than one outcome.
    """

    def __init__(self, model: Any, state: np.ndarray) -> None:
        self.model = model
        self.state = np.asarray(state, dtype=np.int64)

    def root(self) -> np.ndarray:
        return self.state

    def step(
        self, state: np.ndarray, candidate: np.ndarray
    ) -> tuple[np.ndarray, Mapping[str, Any], bool, bool]:
        out = self.model.successors_batch(state[None, :], np.asarray(candidate)[None, :])
        (outcomes,) = np.nonzero(np.asarray(out.probs)[0] > 0)
        if len(outcomes) != 1:
            raise InducedError(
                "--induced: the lookahead shield simulated a deterministic environment, but "
                f"the model gives action {candidate.tolist()} {len(outcomes)} outcomes"
            )
        j = int(outcomes[0])
        nxt = np.asarray(out.next_states)[0, j]
        labels = {k: np.asarray(v)[0, j].item() for k, v in out.labels.items()}
        cut = bool(labels.get("cut", False))
        ends = bool(np.asarray(self.model.is_terminal_batch(nxt[None, :]))[0])
        return nxt, labels, ends and not cut, cut

    def key(self, state: np.ndarray) -> Hashable:
        return int(np.asarray(self.model.encode(state[None, :]))[0])


class _Parts:
    """Transitions, per-state rewards and label hits found so far."""

    def __init__(self) -> None:
        self.src: list[np.ndarray] = []
        self.dst: list[np.ndarray] = []
        self.weight: list[np.ndarray] = []
        self.rewards: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
        self.hits: dict[str, list[np.ndarray]] = {}
        self.terminal: list[np.ndarray] = []

    def reward(self, name: str, src: np.ndarray, values: np.ndarray) -> None:
        self.rewards.setdefault(name, []).append((src, np.asarray(values, dtype=np.float64)))


class _ProductExplorer:
    """Expands chunks of product states under the (shielded) policy."""

    def __init__(
        self,
        model: Any,
        monitor: MonitorLike,
        policy: Policy,
        *,
        product_obs: bool,
        shield: str | ShieldTable | LookaheadReplay | None,
        tiebreak: TieBreak | None,
        reward_of: Mapping[str, str],
        shield_keys: Callable[[np.ndarray], np.ndarray] | None = None,
        masked: MaskedPolicy | None = None,
    ) -> None:
        self.model, self.monitor, self.policy = model, monitor, policy
        self.masked = masked
        self.shield_keys = shield_keys or model.encode
        self.joint = np.asarray(model.actions, dtype=np.int64)
        self.mult, self.lookup = joint_action_index(model.actions)
        self.nvec = self.joint.max(axis=0) + 1
        if int(np.prod(self.nvec)) != len(self.joint):
            raise InducedError(
                "product chain: the model's joint actions are not every combination of "
                "sub-actions, which the shield's candidates assume"
            )
        self.product = ProductObservation(monitor.n_states) if product_obs else None
        self.shield, self.tiebreak = shield, tiebreak
        # One search for the whole chain: its memo (keyed by model state and monitor
        # state) serves every product state, as the run's serves every decision.
        self.search = (
            LookaheadSearch(monitor, shield.horizon, joint_actions(self.nvec))
            if isinstance(shield, LookaheadReplay)
            else None
        )
        self.reward_of = dict(reward_of)  # column -> reward structure name
        self.keys = ProductKeys(monitor)
        self.policy_seconds = 0.0

    def _observe(self, states: np.ndarray, q: np.ndarray) -> np.ndarray:
        obs = np.asarray(self.model.observation_batch(states), dtype=np.float32)
        return obs if self.product is None else self.product.augment(obs, q)

    def _predict(self, states: np.ndarray) -> Callable[[np.ndarray], dict[str, np.ndarray]]:
        """Worst-case labels of candidates ``(R, K, m)`` at ``states`` ``(R, D)``."""

        def predict(candidates: np.ndarray) -> dict[str, np.ndarray]:
            r, k, _ = candidates.shape
            out = self.model.successors_batch(
                np.repeat(states, k, axis=0), candidates.reshape(r * k, -1)
            )
            possible = np.asarray(out.probs) > 0
            labels: dict[str, np.ndarray] = {}
            for name, v in out.labels.items():
                values = np.asarray(v)
                if values.dtype.kind == "b":  # on if on in some possible outcome
                    labels[name] = np.any(values & possible, axis=1).reshape(r, k)
                else:  # a signal: its least value over the possible outcomes
                    least = np.where(possible, values.astype(np.float64), np.inf).min(axis=1)
                    labels[name] = least.reshape(r, k)
            return labels

        return predict

    def _shielded(
        self, pi: np.ndarray, obs: np.ndarray, states: np.ndarray, q: np.ndarray, flag: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Executed-action distribution ``(B, A)``, P(intervention) and P(failure) per state."""
        s_idx, a_idx = np.nonzero(pi > 0)
        p = pi[s_idx, a_idx]
        tq = time.perf_counter()
        probs = self.tiebreak(obs) if self.tiebreak is not None else None
        self.policy_seconds += time.perf_counter() - tq
        rows_probs = None if probs is None else [np.asarray(x)[s_idx] for x in probs]
        shield = self._shield_at(states[s_idx], q[s_idx], flag[s_idx])
        result = shield.filter(self.joint[a_idx], rows_probs)
        executed = self.lookup[result.actions @ self.mult]
        b = len(pi)
        out = np.zeros_like(pi)
        np.add.at(out, (s_idx, executed), p)
        interventions = np.bincount(s_idx, weights=p * result.intervened, minlength=b)
        failures = np.bincount(s_idx, weights=p * result.failed, minlength=b)
        return out, interventions, failures

    def _shield_at(self, states: np.ndarray, q: np.ndarray, flag: np.ndarray) -> Shield:
        """The run's shield over copies in product states ``(states, q, flag)``."""
        cost_monitor = CostMonitor(self.monitor, len(states))
        cost_monitor.state = np.asarray(q, dtype=np.int32)
        if isinstance(self.shield, ShieldTable):
            keys = np.asarray(self.shield_keys(states), dtype=np.int64)
            source = ModelShield(self.shield, cost_monitor, lambda: keys)
            source.violated = flag.copy()
            return Shield(self.nvec, None, cost_monitor, source=source)
        if isinstance(self.shield, LookaheadReplay):
            return Shield(
                self.nvec, None, cost_monitor, source=self._lookahead(cost_monitor, states)
            )
        return Shield(self.nvec, self._predict(states), cost_monitor)

    def _masked_probs(
        self, obs: np.ndarray, states: np.ndarray, q: np.ndarray, flag: np.ndarray
    ) -> np.ndarray:
        """``(B, A)`` the masking learner's proposal distribution (:class:`MaskedPolicy`)."""
        assert self.masked is not None
        mask = SafeActionMask(self._shield_at(states, q, flag))(len(states))
        tq = time.perf_counter()
        per = self.masked.probs(obs)
        self.policy_seconds += time.perf_counter() - tq
        if per is None or len(per) != len(self.nvec):
            raise InducedError(
                "--induced: the masking learner's policy gives no per-sub-action "
                "probabilities to mask"
            )
        out = np.ones((len(states), len(self.joint)))
        start = 0
        for j, k in enumerate(self.nvec.tolist()):
            allowed = mask[:, start : start + k]
            start += k
            p = np.asarray(per[j], dtype=np.float64) * allowed
            sums = p.sum(axis=1, keepdims=True)
            # Probabilities that underflowed to 0 on every allowed value: uniform over them.
            p = np.where(
                sums > 0, p / np.where(sums > 0, sums, 1.0), allowed / allowed.sum(1, keepdims=True)
            )
            if self.masked.deterministic:  # the masked argmax (the first of equals)
                p = np.eye(k)[p.argmax(axis=1)]
            out *= p[:, self.joint[:, j]]
        return out

    def _lookahead(self, cost_monitor: CostMonitor, rows: np.ndarray) -> LookaheadShield:
        """The run's lookahead source, its copy ``i`` searched from model state ``rows[i]``."""
        search, model = self.search, self.model
        assert search is not None and isinstance(self.shield, LookaheadReplay)

        def values(i: int, q: tuple[int, ...], ids: np.ndarray) -> np.ndarray:
            found = search.values(ModelSimulator(model, rows[i]), q, np.asarray(ids).tolist())
            return np.asarray(found, dtype=np.int64)

        return LookaheadShield(cost_monitor, self.nvec, self.shield.horizon, values)

    def expand(self, piece: tuple[np.ndarray, ...], parts: _Parts) -> tuple[Any, ...]:
        """Record a chunk's transitions; return what :func:`_register` needs of the successors.

        ``piece`` is ``(ids, states, q, violated)`` of the chunk's product states.
        """
        ids, states, q, flag = piece
        term = np.asarray(self.model.is_terminal_batch(states), dtype=bool)
        parts.terminal.append(ids[term])
        ids, states, q, flag = ids[~term], states[~term], q[~term], flag[~term]
        if not ids.size:
            return ()
        obs = self._observe(states, q)
        if self.masked is not None and self.shield is not None:
            pi = self._masked_probs(obs, states, q, flag)
        else:
            tq = time.perf_counter()
            pi = _policy_probs(self.policy, obs, len(self.joint), self.mult, self.lookup)
            self.policy_seconds += time.perf_counter() - tq
        if self.shield is not None:
            pi, interventions, failures = self._shielded(pi, obs, states, q, flag)
            parts.reward("interventions", ids, interventions)
            parts.reward("shield_failures", ids, failures)
        s_idx, a_idx = np.nonzero(pi > 0)
        out = self.model.successors_batch(states[s_idx], self.joint[a_idx])
        weight = pi[s_idx, a_idx][:, None] * np.asarray(out.probs, dtype=np.float64)
        keep = weight > 0
        rows, cols = np.nonzero(keep)
        w = weight[keep]
        src = ids[s_idx][rows]
        nxt = np.asarray(out.next_states)[rows, cols]
        labels = {k: np.asarray(v)[rows, cols] for k, v in out.labels.items()}
        new_q, verdict, violations = self.monitor.step(q[s_idx][rows], labels)
        new_flag = flag[s_idx][rows] | (violations > 0) | (verdict == Verdict.VIOLATED)
        ends = np.asarray(self.model.is_terminal_batch(nxt), dtype=bool)
        if ends.any():
            cut = np.asarray(labels.get("cut", np.zeros(len(nxt), dtype=bool)), dtype=bool)
            final = self.monitor.final(new_q[ends], truncated=cut[ends])
            new_flag[ends] |= final == Verdict.VIOLATED
        parts.reward("cost", src, w * violations)
        for name, values in out.extras.items():
            if name in self.reward_of:
                parts.reward(self.reward_of[name], src, w * np.asarray(values)[rows, cols])
        keys = self.keys.pack(np.asarray(self.model.encode(nxt)), new_q, new_flag)
        parts.src.append(src)
        parts.weight.append(w)
        return keys, nxt, new_q, new_flag.astype(bool), labels, w, src


def build_product_chain(
    model: Any,
    monitor: MonitorLike,
    policy: Policy,
    *,
    product_obs: bool = False,
    shield: str | ShieldTable | LookaheadReplay | None = None,
    tiebreak: TieBreak | None = None,
    rewards: Mapping[str, str] | None = None,
    safety_labels: Sequence[str] = (),
    shield_keys: Callable[[np.ndarray], np.ndarray] | None = None,
    masked: MaskedPolicy | None = None,
    max_states: int = 5_000_000,
    chunk: int = 4096,
) -> InducedDTMC:
    """Explore the product states reachable under the (shielded) policy; build the DTMC.

    Args:
        model: the environment's transition model (``TransitionModel``).
        monitor: the compiled spec the run was constrained by.
        policy: batched policy (:class:`~ltlsafe.verify.build.induced.Policy`).
        product_obs: the policy reads the monitor state one-hot after the observation.
        shield: ``None`` (no shield), ``"one_step"``, the model shield's table, or a
            :class:`LookaheadReplay` (its search runs on ``model``, which must be
            deterministic).
        tiebreak: the policy's per-sub-action probabilities (the shield's tie-break by the
            policy); ``None`` = the fixed order.
        rewards: reward structure name → an extra of the model's outcomes, or
            ``label:<name>`` (the profile's ``rewards``).
        safety_labels: labels that exist in the chain even when no state carries them.
        shield_keys: running model states ``(B, D)`` → the model shield table's model keys;
            default ``model.encode`` (a table of another model, the time-unbounded one of
            ``shield_horizon: unbounded``, passes its own encoding).
        masked: a masking learner's probabilities (``maskable_ppo`` in a shield run): its
            proposals come from them under the shield's mask, not from ``policy``.
        max_states: stop with an error beyond this many product states.
        chunk: product states per policy call.

    Raises:
        InducedError: the policy does not fit the model, or ``max_states`` is exceeded.
    """
    t0 = time.perf_counter()
    reward_of = {column: name for name, column in (rewards or {}).items()}
    explorer = _ProductExplorer(
        model,
        monitor,
        policy,
        product_obs=product_obs,
        shield=shield,
        tiebreak=tiebreak,
        reward_of=reward_of,
        shield_keys=shield_keys,
        masked=masked,
    )
    init_probs, init_states = model.initial_batch()
    init_states = np.asarray(init_states, dtype=np.int64)
    q0 = np.asarray(monitor.reset(len(init_states)))
    f0 = np.zeros(len(init_states), dtype=bool)
    init_keys = explorer.keys.pack(np.asarray(model.encode(init_states)), q0, f0)
    table = _StateTable(None)
    uniq, first = np.unique(init_keys, return_index=True)
    order = np.argsort(first)
    table.add(uniq[order])
    frontier = (table.lookup(uniq[order]), *(x[first[order]] for x in (init_states, q0, f0)))
    parts = _Parts()
    meta: list[tuple[np.ndarray, ...]] = []
    while len(frontier[0]):
        meta.append(frontier)
        found: list[tuple[np.ndarray, ...]] = []
        for start in range(0, len(frontier[0]), chunk):
            piece = tuple(x[start : start + chunk] for x in frontier)
            got = explorer.expand(piece, parts)
            if got:
                found.append(got)
        frontier = _register(found, table, parts, reward_of, max_states)
    dtmc = _assemble(parts, meta, table.count, table.lookup(init_keys), init_probs, safety_labels)
    seconds = time.perf_counter() - t0
    info = {
        "states": table.count,
        "transitions": dtmc.n_transitions,
        "terminal_states": int(sum(len(t) for t in parts.terminal)),
        "build_seconds": seconds,
        "policy_seconds": explorer.policy_seconds,
        "states_per_second": table.count / seconds if seconds > 0 else float("inf"),
        "product": True,
        "product_obs": bool(product_obs),
        "shield": _shield_name(shield),
        "masked": masked is not None and shield is not None,
    }
    states = np.concatenate([m[1] for m in meta])
    return InducedDTMC(dtmc, states, seconds, explorer.policy_seconds, info)


def _shield_name(shield: str | ShieldTable | LookaheadReplay | None) -> str | None:
    if isinstance(shield, ShieldTable):
        return "model"
    if isinstance(shield, LookaheadReplay):
        return f"lookahead k={shield.horizon}"
    return shield


def _register(
    found: list[tuple[Any, ...]],
    table: _StateTable,
    parts: _Parts,
    reward_of: Mapping[str, str],
    max_states: int,
) -> tuple[np.ndarray, ...]:
    """Give the successors ids, record their label hits; return the new frontier."""
    empty = (np.zeros(0, np.int64),) * 4
    if not found:
        return empty
    new: list[tuple[np.ndarray, ...]] = []
    for keys, nxt, q, flag, labels, w, src in found:
        dst = table.lookup(keys)
        unknown = dst < 0
        if unknown.any():
            fresh, pos = np.unique(keys[unknown], return_index=True)
            order = np.argsort(pos)
            ids = table.add(fresh[order])
            if table.count > max_states:
                raise InducedError(
                    f"product chain exceeds max_states={max_states} states; raise the limit"
                )
            rows = np.flatnonzero(unknown)[pos[order]]
            new.append((ids, nxt[rows], q[rows], flag[rows]))
            dst = table.lookup(keys)
        parts.dst.append(dst)
        parts.hits.setdefault("violated", []).append(dst[flag])
        for name, values in labels.items():
            if values.dtype.kind != "b" or name == "done":
                continue
            parts.hits.setdefault(name, []).append(dst[values])
            if f"label:{name}" in reward_of:
                parts.reward(reward_of[f"label:{name}"], src, w * values)
    if not new:
        return empty
    return tuple(np.concatenate([n[i] for n in new]) for i in range(4))


def _assemble(
    parts: _Parts,
    meta: list[tuple[np.ndarray, ...]],
    n: int,
    init_ids: np.ndarray,
    init_probs: np.ndarray,
    safety_labels: Sequence[str],
) -> DTMC:
    ids = np.concatenate([m[0] for m in meta])
    keys = np.concatenate(
        [np.concatenate([m[1], m[2], m[3][:, None]], axis=1) for m in meta]
    ).astype(np.int64)
    ordered = np.zeros_like(keys)
    ordered[ids] = keys
    dtmc, _ = assemble_dtmc(
        parts,
        parts.hits,
        n,
        init_ids,
        init_probs,
        ordered,
        safety_labels,
        default_labels=("violated",),
    )
    return dtmc
