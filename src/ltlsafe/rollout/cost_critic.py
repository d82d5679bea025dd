"""The off-policy Lagrangian: SAC and TD3 with a cost critic (SAC-Lag and TD3-Lag).

Mode ``lagrangian`` with ``algo: sac`` or ``td3`` trains :class:`SACLagrangian` or
:class:`TD3Lagrangian`, Stable-Baselines3's learner with a second critic for the cost
(docs/design.md, "The Lagrangian"):

* **Reward critic**: SB3's own, on the environment's reward, *not* ``r − λ·c``. The VecEnv
  hands such a learner the unshaped reward and each step's cost apart, in
  ``infos[i]["cost"]`` (:class:`~ltlsafe.rollout.vec_env.ConstrainedVecEnv` with
  ``separate_cost``), and :class:`CostReplayBuffer` stores the cost beside the transition.
* **Cost critic** ``Q_c(s, a)``: the reward critic's class and size (the policy's
  ``make_critic``: same ``net_arch``, same number of heads), its own optimiser and its own
  target network, moved by the same polyak ``tau`` at the same moments. Its TD target is the
  algorithm's own with ``c`` for ``r``, and the min over heads becomes a max::

      y_c = c + γ · (1 − done) · max_k Q_c,k_target(s', a')

  It is the reward critic of ``−c``: clipped double-Q's pessimism about reward is pessimism
  about cost, an over-estimate. ``a'`` is the next action the reward target uses (SAC: drawn
  from the policy, with no entropy term, which belongs to the reward; TD3: the target
  actor's, with its clipped noise), γ is ``gamma`` (the reward's; n-step returns are
  refused), and ``done`` is SB3's: with ``handle_timeout_termination`` (the default) a
  time-limit truncation bootstraps, for the cost as for the reward.
* **Actor**: ``(−Q_r + λ·Q_c) / (1 + λ)``, OmniSafe's SAC-Lag and TD3-Lag form. SAC:
  ``(α·log π − min_k Q_r,k + λ·max_k Q_c,k) / (1 + λ)``; TD3: the first heads, as SB3's
  TD3 does. Dividing by ``1 + λ`` keeps the loss's scale bounded as λ grows (the reward
  term fades instead of the cost term exploding); the optimum is the same.
* **λ**: :attr:`~SACLagrangian.lagrangian_lambda`, a plain number the learner only reads.
  Training's callback (:class:`ltlsafe.train.hooks.ConstraintCallback`) takes the dual step
  on the layer's :class:`~ltlsafe.safety.lagrangian.LagrangeMultiplier` and copies the new
  λ here, before the gradient steps that use it.

The classes live in the rollout layer, not in ``train``: a run's ``model.zip`` names them
(its pickled attributes), and :mod:`ltlsafe.rollout.model_io` must load it below ``train``.
TQC (a quantile critic) has no cost critic here.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any, NamedTuple

import numpy as np
import torch as th
from stable_baselines3 import SAC, TD3
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.utils import get_parameters_by_name, polyak_update
from torch.nn import functional as F

__all__ = [
    "LAGRANGIAN_LEARNERS",
    "CostReplayBuffer",
    "CostReplayBufferSamples",
    "SACLagrangian",
    "TD3Lagrangian",
]


class CostReplayBufferSamples(NamedTuple):
    """SB3's ``ReplayBufferSamples`` with the transitions' costs (``(batch, 1)``)."""

    observations: th.Tensor
    actions: th.Tensor
    next_observations: th.Tensor
    dones: th.Tensor
    rewards: th.Tensor
    costs: th.Tensor
    discounts: th.Tensor | None = None


class CostReplayBuffer(ReplayBuffer):
    """SB3's ``ReplayBuffer`` that also stores each transition's cost (``infos[i]["cost"]``).

    Sampling is SB3's, random draws in the same order (the rows, then the copies), with the
    cost taken from the same (row, copy) as the rest of each transition.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.costs = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)

    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """Store the transition and its costs (``super().add`` moves ``pos`` on)."""
        try:
            self.costs[self.pos] = [info["cost"] for info in infos]
        except KeyError:
            raise ValueError(
                "CostReplayBuffer: a step's infos carry no 'cost'; the cost critic needs the "
                "VecEnv of a Lagrangian run (ConstrainedVecEnv with separate_cost=True)"
            ) from None
        super().add(obs, next_obs, action, reward, done, infos)

    def _get_samples(  # type: ignore[override]
        self, batch_inds: np.ndarray, env: Any = None
    ) -> CostReplayBufferSamples:
        # SB3's own sampling, re-done because it draws the copy indices inside: the costs
        # must come from the same (index, copy) pairs as the rest of the transition.
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        if self.optimize_memory_usage:
            next_obs = self.observations[(batch_inds + 1) % self.buffer_size, env_indices, :]
        else:
            next_obs = self.next_observations[batch_inds, env_indices, :]
        dones = self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])
        rewards = self.rewards[batch_inds, env_indices].reshape(-1, 1)
        data = (
            self._normalize_obs(self.observations[batch_inds, env_indices, :], env),
            self.actions[batch_inds, env_indices, :],
            self._normalize_obs(next_obs, env),
            dones.reshape(-1, 1),
            self._normalize_reward(rewards, env),
            self.costs[batch_inds, env_indices].reshape(-1, 1),
        )
        return CostReplayBufferSamples(*(self.to_torch(np.asarray(a)) for a in data))


def _with_cost_buffer(kwargs: dict[str, Any]) -> dict[str, Any]:
    """``kwargs`` with :class:`CostReplayBuffer`; a foreign buffer or n-step returns refused."""
    buffer = kwargs.get("replay_buffer_class") or CostReplayBuffer
    if not (isinstance(buffer, type) and issubclass(buffer, CostReplayBuffer)):
        raise ValueError(
            "replay_buffer_class: the cost critic reads costs from its CostReplayBuffer; "
            "leave replay_buffer_class unset"
        )
    if int(kwargs.get("n_steps", 1)) != 1:
        raise ValueError("n_steps: the cost critic learns one-step targets; leave n_steps at 1")
    return {**kwargs, "replay_buffer_class": buffer}


class _CostCriticLearner(OffPolicyAlgorithm):
    """What SAC-Lag and TD3-Lag share: the cost critic, its target, the actor's λ-loss, saving.

    Listed before SB3's class in the learners' bases, so ``super()`` reaches SAC or TD3.
    """

    #: The factor of the critics' summed MSE (SB3's SAC halves it, its TD3 does not).
    critic_loss_scale = 1.0
    cost_critic: Any
    cost_critic_target: Any

    def __init__(
        self, policy: Any, env: Any, *, lagrangian_lambda: float = 0.0, **kwargs: Any
    ) -> None:
        #: λ of the actor's loss, ≥ 0 (copied in by training's callback after each dual step).
        self.lagrangian_lambda = float(lagrangian_lambda)
        super().__init__(policy, env, **_with_cost_buffer(kwargs))

    def _setup_model(self) -> None:
        super()._setup_model()
        policy: Any = self.policy
        # Its own features extractor (never the actor's): only its own optimiser moves it.
        self.cost_critic = policy.make_critic(features_extractor=None)
        self.cost_critic_target = policy.make_critic(features_extractor=None)
        self.cost_critic_target.load_state_dict(self.cost_critic.state_dict())
        self.cost_critic_target.set_training_mode(False)
        self.cost_critic.optimizer = policy.optimizer_class(
            self.cost_critic.parameters(), lr=self.lr_schedule(1), **policy.optimizer_kwargs
        )
        self._cost_norm_stats = get_parameters_by_name(self.cost_critic, ["running_"])
        self._cost_norm_stats_target = get_parameters_by_name(self.cost_critic_target, ["running_"])

    def cost_target(
        self, data: CostReplayBufferSamples, next_actions: th.Tensor, discounts: Any
    ) -> th.Tensor:
        """``y_c = c + γ·(1 − done)·max_k Q_c,k_target(s', a')`` of a batch (no gradient)."""
        with th.no_grad():
            heads = th.cat(self.cost_critic_target(data.next_observations, next_actions), dim=1)
            next_cost, _ = th.max(heads, dim=1, keepdim=True)
            return data.costs + (1 - data.dones) * discounts * next_cost

    def _train_cost_critic(
        self, data: CostReplayBufferSamples, next_actions: th.Tensor, discounts: Any
    ) -> float:
        """One gradient step of the cost critic towards :meth:`cost_target`; its loss."""
        target = self.cost_target(data, next_actions, discounts)
        heads = self.cost_critic(data.observations, data.actions)
        loss = self.critic_loss_scale * sum(F.mse_loss(q, target) for q in heads)
        assert isinstance(loss, th.Tensor)
        _step(self.cost_critic.optimizer, loss)
        return float(loss.item())

    def _actor_loss(self, reward_loss: th.Tensor, cost_q: th.Tensor) -> th.Tensor:
        """``mean(reward_loss + λ·Q_c) / (1 + λ)`` (``reward_loss`` is the plain actor's)."""
        lam = float(self.lagrangian_lambda)
        return (reward_loss + lam * cost_q).mean() / (1.0 + lam)

    def _update_cost_target(self) -> None:
        polyak_update(self.cost_critic.parameters(), self.cost_critic_target.parameters(), self.tau)
        polyak_update(self._cost_norm_stats, self._cost_norm_stats_target, 1.0)

    def _record(self, losses: dict[str, list[float]]) -> None:
        for key, values in losses.items():
            self.logger.record(f"train/{key}", float(np.mean(values)))
        self.logger.record("train/lagrangian_lambda", float(self.lagrangian_lambda))

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "cost_critic",
            "cost_critic_target",
            "_cost_norm_stats",
            "_cost_norm_stats_target",
        ]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, variables = super()._get_torch_save_params()
        extra = ["cost_critic", "cost_critic_target", "cost_critic.optimizer"]
        return [*state_dicts, *extra], variables


def _step(optimizer: th.optim.Optimizer, loss: th.Tensor) -> None:
    optimizer.zero_grad()
    loss.backward()  # type: ignore[no-untyped-call]
    optimizer.step()


class SACLagrangian(_CostCriticLearner, SAC):
    """SB3's SAC with a cost critic and the actor loss of SAC-Lag (module docstring).

    Takes SAC's arguments, plus ``lagrangian_lambda`` (the λ to start from, default 0).
    """

    critic_loss_scale = 0.5

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """SAC's update (entropy coefficient, reward critic, actor, targets) with the cost
        critic stepped after the reward critic on the same batch and next actions, and the
        actor's loss ``(α·log π − min Q_r + λ·max Q_c) / (1 + λ)``."""
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer, self.cost_critic.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers.append(self.ent_coef_optimizer)
        self._update_learning_rate(optimizers)
        losses: dict[str, list[float]] = defaultdict(list)
        for gradient_step in range(gradient_steps):
            data: Any = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            discounts = data.discounts if data.discounts is not None else self.gamma
            if self.use_sde:
                self.actor.reset_noise()
            actions_pi, log_prob = self.actor.action_log_prob(data.observations)
            log_prob = log_prob.reshape(-1, 1)
            ent_coef = self._entropy_step(log_prob, losses)
            with th.no_grad():
                next_actions, next_log_prob = self.actor.action_log_prob(data.next_observations)
                next_q = th.cat(self.critic_target(data.next_observations, next_actions), dim=1)
                next_q, _ = th.min(next_q, dim=1, keepdim=True)
                next_q = next_q - ent_coef * next_log_prob.reshape(-1, 1)
                target_q = data.rewards + (1 - data.dones) * discounts * next_q
            heads = self.critic(data.observations, data.actions)
            critic_loss = 0.5 * sum(F.mse_loss(q, target_q) for q in heads)
            assert isinstance(critic_loss, th.Tensor)
            _step(self.critic.optimizer, critic_loss)
            losses["critic_loss"].append(critic_loss.item())
            cost_loss = self._train_cost_critic(data, next_actions, discounts)
            losses["cost_critic_loss"].append(cost_loss)

            reward_q = th.cat(self.critic(data.observations, actions_pi), dim=1)
            min_reward_q, _ = th.min(reward_q, dim=1, keepdim=True)
            cost_q = th.cat(self.cost_critic(data.observations, actions_pi), dim=1)
            max_cost_q, _ = th.max(cost_q, dim=1, keepdim=True)
            actor_loss = self._actor_loss(ent_coef * log_prob - min_reward_q, max_cost_q)
            _step(self.actor.optimizer, actor_loss)
            losses["actor_loss"].append(actor_loss.item())

            if gradient_step % self.target_update_interval == 0:
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)
                self._update_cost_target()
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self._record(losses)

    def _entropy_step(self, log_prob: th.Tensor, losses: dict[str, list[float]]) -> th.Tensor:
        """SAC's entropy coefficient α for this step (after its own gradient step, if learned)."""
        if self.ent_coef_optimizer is None or self.log_ent_coef is None:
            losses["ent_coef"].append(self.ent_coef_tensor.item())
            return self.ent_coef_tensor
        # The value before this step's update, detached, as SB3's SAC uses it.
        ent_coef = th.exp(self.log_ent_coef.detach())
        assert isinstance(self.target_entropy, float)
        loss = -(self.log_ent_coef * (log_prob + self.target_entropy).detach()).mean()
        _step(self.ent_coef_optimizer, loss)
        losses["ent_coef"].append(ent_coef.item())
        losses["ent_coef_loss"].append(loss.item())
        return ent_coef


class TD3Lagrangian(_CostCriticLearner, TD3):
    """SB3's TD3 with a cost critic and the actor loss of TD3-Lag (module docstring).

    Takes TD3's arguments, plus ``lagrangian_lambda`` (the λ to start from, default 0).
    """

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """TD3's update with the cost critic stepped after the reward critic on the same
        batch and target-policy actions; every ``policy_delay`` updates the actor's loss
        ``(−Q_r,1 + λ·Q_c,1) / (1 + λ)`` and the polyak step of all three targets."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(
            [self.actor.optimizer, self.critic.optimizer, self.cost_critic.optimizer]
        )
        losses: dict[str, list[float]] = defaultdict(list)
        for _ in range(gradient_steps):
            self._n_updates += 1
            data: Any = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            discounts = data.discounts if data.discounts is not None else self.gamma
            with th.no_grad():
                noise = data.actions.clone().data.normal_(0, self.target_policy_noise)
                noise = noise.clamp(-self.target_noise_clip, self.target_noise_clip)
                next_actions = (self.actor_target(data.next_observations) + noise).clamp(-1, 1)
                next_q = th.cat(self.critic_target(data.next_observations, next_actions), dim=1)
                next_q, _ = th.min(next_q, dim=1, keepdim=True)
                target_q = data.rewards + (1 - data.dones) * discounts * next_q
            heads = self.critic(data.observations, data.actions)
            critic_loss = sum(F.mse_loss(q, target_q) for q in heads)
            assert isinstance(critic_loss, th.Tensor)
            _step(self.critic.optimizer, critic_loss)
            losses["critic_loss"].append(critic_loss.item())
            cost_loss = self._train_cost_critic(data, next_actions, discounts)
            losses["cost_critic_loss"].append(cost_loss)

            if self._n_updates % self.policy_delay == 0:
                actions = self.actor(data.observations)
                reward_q = self.critic.q1_forward(data.observations, actions)
                cost_q = self.cost_critic.q1_forward(data.observations, actions)
                actor_loss = self._actor_loss(-reward_q, cost_q)
                _step(self.actor.optimizer, actor_loss)
                losses["actor_loss"].append(actor_loss.item())
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                polyak_update(self.actor.parameters(), self.actor_target.parameters(), self.tau)
                polyak_update(
                    self.critic_batch_norm_stats, self.critic_batch_norm_stats_target, 1.0
                )
                polyak_update(self.actor_batch_norm_stats, self.actor_batch_norm_stats_target, 1.0)
                self._update_cost_target()
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self._record(losses)


#: The cost-critic learner of each ``algo`` whose row has ``cost_critic``.
LAGRANGIAN_LEARNERS: dict[str, type[OffPolicyAlgorithm]] = {
    "sac": SACLagrangian,
    "td3": TD3Lagrangian,
}
