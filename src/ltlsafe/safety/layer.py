"""The constraint layer: one implementation of every mode, for ``N`` environment copies.

:class:`ConstraintLayer` is what sits between a policy and an environment under an LTL
spec, whatever drives them: the Stable-Baselines3 ``VecEnv`` adapter
(:mod:`ltlsafe.rollout.vec_env`) uses it with the batched cores, and the single-environment
``gymnasium.Wrapper`` (:class:`~ltlsafe.safety.wrappers.LTLConstraint`) is the same layer
with ``N = 1``. Its three operations, in the order of one step:

1. :meth:`ConstraintLayer.filter_actions` — the shield replaces unsafe proposals (a no-op
   in the other modes);
2. the caller steps the environment with the returned actions;
3. :meth:`ConstraintLayer.after_step` — the monitor steps on the labels the step produced
   (cost = newly counted violations, verdict), the reward is shaped (``penalty``:
   r − coef·c; ``lagrangian``: r − λ·c), episode totals accumulate, and at episode ends the
   final verdict is taken. Everything the step produced comes back as one
   :class:`StepRecord`;
4. :meth:`ConstraintLayer.reset_where` — once the caller has reset the finished copies.

The monitor must see an episode's *last* step before it is reset (the Gymnasium autoreset
pitfall, docs/design.md), which this order guarantees.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces

from ltlsafe.errors import ConfigError
from ltlsafe.logic.monitor import Verdict
from ltlsafe.safety.constraint import CostMonitor, MonitorLike, check_atoms, check_mode
from ltlsafe.safety.lagrangian import LagrangeMultiplier
from ltlsafe.safety.penalty import Penalty
from ltlsafe.safety.product import ProductObservation
from ltlsafe.safety.shield import PredictLabels, Shield, ShieldResult

#: Per-episode totals a :class:`StepRecord` reports for the copies whose episode ended.
EPISODE_FIELDS = ("env_return", "return", "length", "cost", "interventions", "shield_failures")


@dataclass(frozen=True)
class StepRecord:
    """Everything one step of ``N`` copies produced, after the constraint.

    Attributes:
        actions: ``(N, m)`` int64 actions executed (the shield's where it intervened).
        env_reward: ``(N,)`` float64 reward of the environment.
        reward: ``(N,)`` float64 reward the learner gets (after penalty or λ).
        cost: ``(N,)`` float32 violations newly counted this step.
        verdict: ``(N,)`` int8 monitor verdict after the step.
        monitor_state: ``(N, n_automata)`` int32 automaton state after the step (a copy).
        terminated: ``(N,)`` bool, the episode ended (a complete trace).
        truncated: ``(N,)`` bool, the episode was cut (a prefix); never with ``terminated``.
        intervened: ``(N,)`` bool, the shield replaced the proposed action.
        failed: ``(N,)`` bool, no safe action existed (the proposal was kept).
        labels: The step's labels, name → ``(N,)``.
        extras: The step's extra quantities, name → ``(N,)``.
        final_verdict: ``(N,)`` end-of-episode verdicts, meaningful where ``done``; ``None``
            when no episode ended.
        episodes: For the copies whose episode ended (``done``, in index order): their
            index (``"index"``) and totals (:data:`EPISODE_FIELDS`), plus ``"violated"``
            (the final verdict is VIOLATED). Empty arrays when none ended.
    """

    actions: np.ndarray
    env_reward: np.ndarray
    reward: np.ndarray
    cost: np.ndarray
    verdict: np.ndarray
    monitor_state: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    intervened: np.ndarray
    failed: np.ndarray
    labels: Mapping[str, np.ndarray]
    extras: Mapping[str, np.ndarray]
    final_verdict: np.ndarray | None
    episodes: Mapping[str, np.ndarray]

    @property
    def done(self) -> np.ndarray:
        """``(N,)`` bool: the copies whose episode ended this step."""
        return self.terminated | self.truncated


class OneStep(NamedTuple):
    """One step of a single copy after the constraint (:meth:`ConstraintLayer.after_step_one`).

    Attributes:
        reward: The reward the learner gets (after penalty or λ).
        cost: Violations newly counted this step.
        verdict: Monitor verdict after the step (a :class:`~ltlsafe.logic.Verdict` int).
        final_verdict: The end-of-episode verdict when the episode ended, else ``None``.
        episode: The episode's totals (:data:`EPISODE_FIELDS`) when it ended, else ``None``.
    """

    reward: float
    cost: float
    verdict: int
    final_verdict: int | None
    episode: dict[str, float] | None


def _one_step(fields: tuple[Any, ...]) -> OneStep:
    """A :class:`OneStep` without NamedTuple's Python-level ``__new__`` (hot path)."""
    return tuple.__new__(OneStep, fields)  # type: ignore[type-var,no-any-return]


class ConstraintLayer:
    """An LTL constraint on ``N`` environment copies: monitor, cost, mode, episode totals.

    Args:
        monitor: The compiled spec.
        num_envs: Copies ``N``.
        mode: ``none``, ``penalty``, ``lagrangian`` or ``shield``.
        penalty_coef: Penalty per violation (mode ``penalty``).
        lagrangian: The multiplier (mode ``lagrangian``); OmniSafe's defaults if omitted.
        nvec: Sub-action counts of the ``MultiDiscrete`` (or ``[n]`` for ``Discrete``)
            action space; needed by the shield.
        predict_labels: The labels candidate actions ``(N, K, m)`` would produce, name →
            ``(N, K)``; needed by the shield (the batched cores' ``predict_labels``).
        product_obs: Append the automaton state (one-hot) to observations.
        label_names: The labels the environment produces; when given, an atom of the spec
            outside them is an error here rather than at the first step.
        spec: The spec text, for error messages.
        shield_source: Builds the shield's allowed-set source from the layer's cost monitor
            (the model-based shield, :mod:`ltlsafe.safety.model_shield`, or the lookahead
            shield, :mod:`ltlsafe.safety.lookahead`); ``None`` = the one-step shield on
            ``predict_labels``.
    """

    def __init__(
        self,
        monitor: MonitorLike,
        num_envs: int,
        *,
        mode: str = "none",
        penalty_coef: float = 1.0,
        lagrangian: LagrangeMultiplier | None = None,
        nvec: Sequence[int] | np.ndarray | None = None,
        predict_labels: PredictLabels | None = None,
        product_obs: bool = False,
        label_names: Sequence[str] | None = None,
        spec: str = "",
        shield_source: Callable[[CostMonitor], Any] | None = None,
    ) -> None:
        self.mode = check_mode(mode)
        if label_names is not None:
            check_atoms(monitor, tuple(label_names), spec)
        self.num_envs = n = int(num_envs)
        self.cost_monitor = CostMonitor(monitor, n)
        self.penalty = Penalty(penalty_coef) if mode == "penalty" else None
        self.lagrangian = (lagrangian or LagrangeMultiplier()) if mode == "lagrangian" else None
        self.shield: Shield | None = None
        if mode == "shield":
            if nvec is None:
                raise ConfigError("mode 'shield' needs the action space's sub-action counts (nvec)")
            source = None if shield_source is None else shield_source(self.cost_monitor)
            self.shield = Shield(nvec, predict_labels, self.cost_monitor, source=source)
        self.product = ProductObservation(self.cost_monitor.n_states) if product_obs else None
        # One (fields, N) array, so a reset is one assignment; the dict holds its rows.
        self._totals_array = np.zeros((len(EPISODE_FIELDS), n))
        self._totals = dict(zip(EPISODE_FIELDS, self._totals_array))
        self._one_totals = [0.0] * len(EPISODE_FIELDS)  # after_step_one's, in field order
        #: Shield interventions and failures since the layer was made.
        self.total_interventions = 0
        self.total_failures = 0
        #: The largest least-achievable risk at a model-shield failure (0 when none).
        self.max_failure_risk = 0.0

    # --- observations ---------------------------------------------------------------------

    def observation_space(self, base: spaces.Box) -> spaces.Box:
        """The observation space the learner sees (``base``, plus the product's one-hot)."""
        return base if self.product is None else self.product.space(base)

    def observe(self, obs: np.ndarray) -> np.ndarray:
        """``(N, d)`` float32 observations as the learner sees them (product-augmented)."""
        out = np.asarray(obs, dtype=np.float32)
        if self.product is not None:
            out = self.product.augment(out, self.cost_monitor.state)
        return out

    # --- one step -------------------------------------------------------------------------

    def episode_steps(self) -> np.ndarray:
        """``(N,)`` int64: the step of its episode each copy takes next (1 = the first), as
        the environment's messages count them."""
        return self._totals["length"].astype(np.int64) + 1

    def filter_actions(
        self,
        actions: np.ndarray,
        probs: Sequence[np.ndarray] | Callable[[], Sequence[np.ndarray] | None] | None = None,
    ) -> ShieldResult:
        """The actions to execute: the shield's replacements in mode ``shield``.

        Args:
            actions: ``(N, m)`` proposed actions.
            probs: Per-sub-action probabilities of the policy (or a function giving them,
                called only when some proposal is unsafe), to break the shield's ties.

        Returns:
            The actions with what the shield did (nothing, outside mode ``shield``).
        """
        a = np.asarray(actions)  # float rows of a continuous action stay float
        a = (a if a.dtype.kind == "f" else a.astype(np.int64)).reshape(self.num_envs, -1)
        if self.shield is None:
            none = np.zeros(self.num_envs, dtype=bool)
            return ShieldResult(a, none, none)
        result = self.shield.filter(a, probs)
        self.total_interventions += int(result.intervened.sum())
        self.total_failures += int(result.failed.sum())
        if result.risk is not None and result.failed.any():
            # The model shield's failures carry the least risk it could reach there.
            worst = float(result.risk[result.failed].max())
            self.max_failure_risk = max(self.max_failure_risk, worst)
        return result

    def after_step(
        self,
        executed: ShieldResult,
        reward: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        labels: Mapping[str, np.ndarray],
        extras: Mapping[str, np.ndarray] | None = None,
    ) -> StepRecord:
        """Step the monitor on the step's labels, shape the reward, and account the episodes.

        Args:
            executed: What :meth:`filter_actions` returned (the actions that were executed).
            reward: ``(N,)`` environment reward.
            terminated: ``(N,)`` the episode ended.
            truncated: ``(N,)`` the episode was cut (counted only where not terminated).
            labels: The labels the step produced, name → ``(N,)``.
            extras: The step's extra quantities, name → ``(N,)``.

        Returns:
            The :class:`StepRecord` of the step.
        """
        cost, verdict = self.cost_monitor.step(labels)
        if self.shield is not None:
            self.shield.observe(cost, verdict)
        env_reward = np.asarray(reward, dtype=np.float64)
        if self.penalty is not None:
            shaped = self.penalty.shape(env_reward, cost)
        elif self.lagrangian is not None:
            shaped = self.lagrangian.shape(env_reward, cost)
        else:
            shaped = env_reward
        term = np.asarray(terminated, dtype=bool)
        trunc = np.asarray(truncated, dtype=bool) & ~term
        t = self._totals
        t["env_return"] += env_reward
        t["return"] += shaped
        t["length"] += 1
        t["cost"] += cost
        t["interventions"] += executed.intervened
        t["shield_failures"] += executed.failed
        done = term | trunc
        final = None
        if done.any():
            final = self.cost_monitor.monitor.final(self.cost_monitor.state, truncated=trunc)
        return StepRecord(
            actions=executed.actions,
            env_reward=env_reward,
            reward=shaped,
            cost=cost,
            verdict=verdict,
            monitor_state=self.cost_monitor.state.copy(),
            terminated=term,
            truncated=trunc,
            intervened=executed.intervened,
            failed=executed.failed,
            labels=labels,
            extras=extras or {},
            final_verdict=final,
            episodes=self._finished(done, final),
        )

    def after_step_one(
        self,
        reward: float,
        terminated: bool,
        truncated: bool,
        labels: Mapping[str, Any],
        intervened: bool = False,
        failed: bool = False,
    ) -> OneStep:
        """:meth:`after_step` for a layer of one copy, on Python scalars (no numpy).

        The same monitor step, shaping and final verdict as :meth:`after_step` with ``N = 1``
        — the numbers are identical — at a fraction of the cost: what the single-environment
        wrapper runs on every step. Use one of the two per layer (each keeps its own
        episode totals).

        Args:
            reward: The environment reward.
            terminated: The episode ended (a complete trace).
            truncated: The episode was cut (counted only where not terminated).
            labels: The step's labels, name → Python bool or number.
            intervened: The shield replaced the proposed action.
            failed: No safe action existed.

        Returns:
            The :class:`OneStep` of the step.
        """
        cm = self.cost_monitor
        if cm.scalar:
            violations, verdict = cm.step_one(labels)
        else:  # a monitor without the plain-Python step: the batched one, on one copy
            arrays = {k: np.asarray([v]) for k, v in labels.items()}
            cost_a, verdict_a = cm.step(arrays)
            violations, verdict = int(cost_a[0]), int(verdict_a[0])
        if self.shield is not None and self.shield.source is not None:
            self.shield.observe(np.asarray([violations]), np.asarray([verdict]))
        cost = float(violations)
        if self.penalty is not None:
            shaped = reward - self.penalty.coefficient * cost
        elif self.lagrangian is not None:
            shaped = reward - self.lagrangian.value * cost
        else:
            shaped = reward
        t = self._one_totals
        t[0] += reward
        t[1] += shaped
        t[2] += 1.0
        t[3] += cost
        if intervened or failed:
            t[4] += intervened
            t[5] += failed
        if not (terminated or truncated):
            return _one_step((shaped, cost, verdict, None, None))
        trunc = truncated and not terminated
        if cm.scalar:
            final = cm.final_one(truncated=trunc)
        else:
            final = int(cm.monitor.final(cm.state, truncated=trunc)[0])
        episode = dict(zip(EPISODE_FIELDS, t))
        episode["violated"] = float(final == Verdict.VIOLATED)
        return _one_step((shaped, cost, verdict, final, episode))

    def _finished(self, done: np.ndarray, final: np.ndarray | None) -> dict[str, np.ndarray]:
        index = np.flatnonzero(done)
        out: dict[str, np.ndarray] = {name: v[index] for name, v in self._totals.items()}
        out["index"] = index
        violated = np.zeros(index.size) if final is None else final[index] == Verdict.VIOLATED
        out["violated"] = np.asarray(violated, dtype=np.float64)
        return out

    def reset(self) -> None:
        """Start new episodes in every copy (monitor and episode totals)."""
        self.cost_monitor.reset()
        if self.shield is not None:
            self.shield.reset_where(np.ones(self.num_envs, dtype=bool))
        self._totals_array[:] = 0.0
        self._one_totals = [0.0] * len(EPISODE_FIELDS)

    def reset_where(self, mask: np.ndarray) -> None:
        """Start new episodes in the copies where ``mask`` is true (after the environment's reset)."""
        self.cost_monitor.reset_where(mask)
        if self.shield is not None:
            self.shield.reset_where(mask)
        self._totals_array[:, mask] = 0.0
        if mask.any():
            self._one_totals = [0.0] * len(EPISODE_FIELDS)
