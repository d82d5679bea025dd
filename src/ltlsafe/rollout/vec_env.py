"""The Stable-Baselines3 ``VecEnv`` over a batched core, behind the constraint layer.

:class:`ConstrainedVecEnv` is an adapter and nothing else: it steps all ``N`` copies of a
batched core (``ltlsafe.envs``) in one numpy call, hands the step to the
:class:`~ltlsafe.safety.layer.ConstraintLayer` (monitor, cost, mode, episode totals), and
speaks SB3's VecEnv dialect: a 4-tuple ``(obs, rewards, dones, infos)``, autoreset with
``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]`` (SB3 bootstraps
the value on truncation), and ``infos[i]["episode"]`` at episode ends for SB3's episode
statistics. The whole step is kept as one :class:`~ltlsafe.safety.layer.StepRecord`,
:attr:`ConstrainedVecEnv.record`, for callbacks and evaluation; only the copies whose
episode ended get a non-empty info dict. With a :class:`~ltlsafe.rollout.shaping.
PotentialShaping`, the rewards handed to SB3 also carry the potential-based shaping term
(the record keeps the environment's and the constraint's rewards without it).

``Box`` actions are checked and clipped here, the one place every policy's actions pass
(SB3's learners in training, evaluation's and the verifier's actors): an action with a NaN
or infinite entry is an :class:`~ltlsafe.errors.ActionError` naming the copy and the step,
and the others are clipped to the bounds, as SB3 clips an on-policy learner's Gaussian
sample before ``env.step`` (off-policy learners squash or clip theirs already). The shield
then sees the action that would be executed, and the record (so the trajectories) holds the
action the environment received.

The learner's reward is the layer's (``r − coef·c`` in mode ``penalty``, ``r − λ·c`` in mode
``lagrangian``), except with ``separate_cost``: a learner with a cost critic
(:mod:`ltlsafe.rollout.cost_critic`) gets the environment's reward, and every copy's info
carries the step's cost, ``infos[i]["cost"]``, for its replay buffer.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv

from ltlsafe.rollout.sb3_hooks import action_probabilities
from ltlsafe.rollout.shaping import PotentialShaping
from ltlsafe.safety.box_shield import refuse_non_finite
from ltlsafe.safety.layer import ConstraintLayer, StepRecord

#: What a policy that proposes a non-finite action is told.
DIVERGED_POLICY = (
    "a diverged policy: check the observations and rewards for huge values, or lower learning_rate"
)


def sub_action_counts(space: spaces.Space[Any]) -> np.ndarray:
    """``nvec`` of a ``MultiDiscrete`` action space, ``[n]`` of a ``Discrete(n)``, and no
    counts (an empty array) for a ``Box``: a continuous action has no finite set of values."""
    if isinstance(space, spaces.Box):
        return np.zeros(0, dtype=np.int64)
    if isinstance(space, spaces.Discrete):
        return np.asarray([int(space.n)], dtype=np.int64)
    return np.asarray(space.nvec, dtype=np.int64).reshape(-1)  # type: ignore[attr-defined]


class ConstrainedVecEnv(VecEnv):
    """An SB3 ``VecEnv`` over a batched ltlsafe core with an LTL constraint layer.

    Args:
        core: A batched core (the ``ltlsafe.envs`` contract: ``reset``, ``reset_where``,
            ``step``, ``predict_labels`` for the shield, ``label_names``).
        layer: The constraint layer for ``core.num_envs`` copies.
        seed: Base seed of the copies (copy i gets seed + i) when SB3 does not seed them.
        shaping: Potential-based shaping of the learner's reward, or ``None``.
        separate_cost: Hand the learner the environment's reward (with ``shaping``'s term)
            and each step's cost in ``infos[i]["cost"]``, instead of the layer's shaped
            reward: the off-policy Lagrangian's critics learn the two apart.
    """

    def __init__(
        self,
        core: Any,
        layer: ConstraintLayer,
        *,
        seed: int | None = None,
        shaping: PotentialShaping | None = None,
        separate_cost: bool = False,
    ) -> None:
        self.core = core
        self.layer = layer
        self.shaping = shaping
        #: The learner gets the unshaped reward and ``infos[i]["cost"]`` (see the class).
        self.separate_cost = bool(separate_cost)
        n = int(core.num_envs)
        space = core.single_action_space
        self.nvec = sub_action_counts(space)
        # A Discrete core is shown to SB3 as Discrete (a Categorical policy); the layer and
        # the trajectories see its actions as one sub-action, shape (N, 1).
        discrete = isinstance(space, spaces.Discrete)
        #: A ``Box`` core: actions are float32 rows of :attr:`action_dim` entries (flattened).
        self.continuous = isinstance(space, spaces.Box)
        self.action_dim = int(np.prod(space.shape)) if self.continuous else len(self.nvec)
        self._action_dtype = np.float32 if self.continuous else np.int64
        self._base_seed = seed
        #: The SB3 policy whose probabilities break shield ties (see :meth:`set_policy`).
        self.policy: Any = None
        self._actions = np.zeros((n, self.action_dim), dtype=self._action_dtype)
        self._last_obs: np.ndarray | None = None
        self._mask: Any = None  # the SafeActionMask, made on first use
        #: The environment observation (without product augmentation) the next action sees.
        self.raw_obs = np.zeros((n,) + tuple(core.single_observation_space.shape), np.float32)
        #: What the last step produced (``None`` before the first step).
        self.record: StepRecord | None = None
        #: Episodes finished since the last :meth:`drain_episodes` (SB3 ``episode`` dicts).
        self.finished: list[dict[str, float]] = []
        obs_space = layer.observation_space(core.single_observation_space)
        action_space: spaces.Space[Any]
        #: The flattened bounds a ``Box`` action is clipped to (``None`` otherwise).
        self.bounds: tuple[np.ndarray, np.ndarray] | None = None
        if self.continuous:
            self.bounds = (
                np.asarray(space.low, np.float32).reshape(-1),
                np.asarray(space.high, np.float32).reshape(-1),
            )
            action_space = spaces.Box(*self.bounds, dtype=np.float32)
        elif discrete:
            action_space = spaces.Discrete(int(self.nvec[0]))
        else:
            action_space = spaces.MultiDiscrete(self.nvec)
        super().__init__(n, obs_space, action_space)

    @property
    def lagrangian(self) -> Any:
        """The layer's Lagrange multiplier (mode ``lagrangian``), else ``None``."""
        return self.layer.lagrangian

    def drain_episodes(self) -> list[dict[str, float]]:
        """Return and forget the statistics of the episodes finished since the last call."""
        out, self.finished = self.finished, []
        return out

    def set_policy(self, policy: Any) -> None:
        """Break shield ties by ``policy``'s action probabilities at the current observation."""
        self.policy = policy

    def _policy_probs(self) -> list[np.ndarray] | None:
        if self.policy is None or self._last_obs is None:
            return None
        return action_probabilities(self.policy, self._last_obs)

    # --- VecEnv API -----------------------------------------------------------------------

    def reset(self) -> np.ndarray:
        """Reset every copy (seeded from :meth:`seed` or the base seed) and the layer."""
        seeds = self._seeds
        if seeds and seeds[0] is not None:
            obs = self.core.reset(seed=[int(s) for s in seeds])  # type: ignore[arg-type]
        else:
            obs = self.core.reset(seed=self._base_seed)
        self._reset_seeds()
        self.layer.reset()
        if self.shaping is not None:
            self.shaping.restart()
        self.raw_obs = np.asarray(obs, dtype=np.float32)
        self._last_obs = self.layer.observe(obs)
        return self._last_obs

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions of the next step."""
        self._actions = np.asarray(actions, dtype=self._action_dtype).reshape(
            self.num_envs, self.action_dim
        )

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """Step all copies; returns SB3's ``(obs, rewards, dones, infos)``."""
        # Probabilities are computed lazily: only when some proposed action is unsafe.
        probs = self._policy_probs if self.policy is not None else None
        actions = self._actions
        if self.bounds is not None:
            refuse_non_finite(
                actions, "the policy", self.layer.episode_steps, advice=DIVERGED_POLICY
            )
            actions = np.clip(actions, *self.bounds)
        executed = self.layer.filter_actions(actions, probs)
        obs, reward, terminated, truncated, labels, extras = self.core.step(executed.actions)
        record = self.layer.after_step(executed, reward, terminated, truncated, labels, extras)
        self.record = record
        learner_reward = record.env_reward if self.separate_cost else record.reward
        if self.shaping is not None:
            learner_reward = learner_reward + self.shaping.term()
        dones = record.done
        infos: list[dict[str, Any]]
        if self.separate_cost:
            infos = [{"cost": c} for c in record.cost.tolist()]
        else:
            infos = [{} for _ in range(self.num_envs)]
        out_obs = self.layer.observe(obs)
        if dones.any():
            self._episode_infos(record, out_obs, infos)
            obs = self.core.reset_where(dones)
            self.layer.reset_where(dones)
            if self.shaping is not None:
                self.shaping.restart()
            out_obs = self.layer.observe(obs)
        self.raw_obs = np.asarray(obs, dtype=np.float32)
        self._last_obs = out_obs
        return out_obs, learner_reward.astype(np.float32), dones, infos

    def _episode_infos(
        self, record: StepRecord, out_obs: np.ndarray, infos: list[dict[str, Any]]
    ) -> None:
        # SB3's info protocol is a list of dicts: only the finished copies are visited.
        ep = record.episodes
        for j, i in enumerate(ep["index"]):
            episode = {
                "r": float(ep["env_return"][j]),
                "l": int(ep["length"][j]),
                "shaped_r": float(ep["return"][j]),
                "cost": float(ep["cost"][j]),
                "violated": float(ep["violated"][j]),
                "interventions": int(ep["interventions"][j]),
                "shield_failures": int(ep["shield_failures"][j]),
            }
            self.finished.append(episode)
            infos[i] |= {
                "terminal_observation": out_obs[i].copy(),
                "TimeLimit.truncated": bool(record.truncated[i]),
                "episode": episode,
            }

    def close(self) -> None:
        """Release the core's resources (the generic core's processes; built-ins: none)."""
        close = getattr(self.core, "close", None)
        if callable(close):
            close()

    def action_masks(self, rows: np.ndarray | None = None) -> np.ndarray:
        """``(N, sum(nvec))`` bool: the sub-action values a masking learner may sample now.

        In mode ``shield``, the shield's safe actions (:mod:`ltlsafe.safety.action_mask`);
        otherwise every action. sb3-contrib's MaskablePPO reads them before each step.
        With ``rows``, only those copies' masks are computed (the others allow everything).
        """
        if self.layer.shield is None:
            return np.ones((self.num_envs, int(self.nvec.sum())), dtype=bool)
        if self._mask is None:
            from ltlsafe.safety.action_mask import SafeActionMask

            self._mask = SafeActionMask(self.layer.shield)
        return self._mask(self.num_envs, rows)

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """Attributes of the copies: the core's attribute, repeated (``render_mode`` is None)."""
        if attr_name == "action_masks":
            return [self.action_masks for _ in self._get_indices(indices)]
        value = None if attr_name == "render_mode" else getattr(self.core, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        """Set an attribute on the core (shared by every copy)."""
        setattr(self.core, attr_name, value)

    def env_method(
        self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any
    ) -> list[Any]:
        """Call a method of the core once per requested copy index (``action_masks``: the
        rows of :meth:`action_masks`)."""
        if method_name == "action_masks":
            masks = self.action_masks()
            return [masks[i] for i in self._get_indices(indices)]
        method = getattr(self.core, method_name)
        return [method(*args, **kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        """No gymnasium wrappers here (the constraint layer is built in)."""
        return [False for _ in self._get_indices(indices)]
