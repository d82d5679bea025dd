"""A PPO policy for Serving Robots that reads the task's structure from the paper's observation.

The environment keeps the paper's 19 numbers (robot x, y and 13 request flags, floor
units). A plain MLP must learn from them that a robot should walk to *one* open request
that no other robot is closer to — an argmin over seats followed by a conversion of a
vector into one of 8 directions — and at 80k steps it does not (greedy PPO finishes ≈ 10 %
of episodes). :class:`ServingPolicy` computes, inside the network, the relative vectors
the task is about and lets the learning decide what to do with them:

* **Which request** (learned): for each robot ``i`` and each target — the 13 seats, and
  the robot's own start point as a "wait" target — a small shared MLP scores features of
  the pair: the robot's distance, the nearest *other* robot's distance, their difference,
  how many other robots are closer, whether it is the wait target, how many requests are
  open. A softmax over the open seats and the wait target gives each robot an attention
  over targets.
* **Where to step** (fixed geometry, learned sharpness): the logit of direction ``d`` is
  ``κ · u_d · ĝ_i``, ``ĝ_i`` the attention-weighted unit vector towards the targets and
  ``u_d`` the move direction — so a robot prefers the moves that close in on its target.
* **Keeping apart** (learned): the clearance between robot ``i``'s next position after
  move ``d`` and every other robot, through a few hinge functions with learned weights,
  is a penalty on that logit (zero at initialisation: avoidance is learned from the
  collision cost, not assumed).
* **Value**: an MLP over the observation and geometric summaries (each robot's nearest
  open request, the summed gap of the open requests to their nearest robots — the shaping
  potential —, how many are open).

Parameters are shared across robots (one scorer, one repulsion), so every robot-step
trains the same weights; the whole actor has 134 parameters. It is a standard SB3 ``ActorCriticPolicy``: the network is
supplied through ``_build_mlp_extractor`` (SB3's documented extension point for custom
networks), and its logits are the action distribution's, so ``action_net`` is the
identity. ``PPO.load(run/model.zip)`` works (the class is importable and its keyword
arguments — the environment options — are saved with the model); ``predict``,
``get_distribution`` (the shield's tie-breaks) and ``evaluate_actions`` are SB3's own.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.distributions import MultiCategoricalDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn
from torch.distributions import Categorical

from ltlsafe.envs.serving.options import DIRECTIONS, ServingOptions

__all__ = ["ServingNetwork", "ServingPolicy", "SharedMultiCategorical"]

#: Clearances (in safety distances) at which the repulsion's hinges start.
HINGES = (1.0, 1.5, 2.0, 3.0)


def _mlp(sizes: list[int], act: type[nn.Module] = nn.Tanh) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in zip(sizes, sizes[1:]):
        layers += [nn.Linear(a, b), act()]
    return nn.Sequential(*layers[:-1])  # no activation on the output


class ServingNetwork(nn.Module):
    """Actor logits ``(B, R·8)`` and a value latent from Serving Robots observations.

    Args:
        obs_dim: Width of the observation (19, or more with a product observation; the
            extra columns feed the value network only).
        options: The environment's options (seats, starts, floor, step, safety distance).
        hidden: Width of the target scorer's hidden layer.
        value_arch: Hidden layer sizes of the value MLP.
    """

    # Buffers, declared for the type checker (register_buffer sets them).
    targets: torch.Tensor
    is_home: torch.Tensor
    own_home: torch.Tensor
    self_inf: torch.Tensor
    moves: torch.Tensor
    units: torch.Tensor
    hinges: torch.Tensor
    others: torch.Tensor
    obs_scale: torch.Tensor

    def __init__(
        self,
        obs_dim: int,
        options: ServingOptions,
        hidden: int = 16,
        value_arch: tuple[int, ...] = (64, 64),
    ) -> None:
        super().__init__()
        o = options
        self.n_robots = r = len(o.robot_starts)
        self.n_seats = s = len(o.seats)
        self.floor = float(o.floor_size)
        self.safety = float(o.safety_distance)
        # Targets: the 13 seats, then the robots' start points ("wait" targets; robot i may
        # only pick its own). Constant geometry lives in buffers (saved, moved with .to()).
        targets = np.concatenate([np.asarray(o.seats), np.asarray(o.robot_starts)])
        self.register_buffer("targets", torch.tensor(targets, dtype=torch.float32))
        is_home = np.r_[np.zeros(s), np.ones(r)]
        self.register_buffer("is_home", torch.tensor(is_home, dtype=torch.float32))
        self.register_buffer("own_home", torch.eye(r, dtype=torch.bool))
        # +inf on the diagonal (no longer read: ``others`` indexes the other robots), kept
        # because saved models hold it and SB3 loads state dicts strictly.
        self.register_buffer("self_inf", torch.diag(torch.full((r,), float("inf"))))
        self.register_buffer("moves", torch.tensor(DIRECTIONS * o.step_length, dtype=torch.float32))
        self.register_buffer("units", torch.tensor(DIRECTIONS, dtype=torch.float32))
        self.register_buffer("hinges", torch.tensor(HINGES, dtype=torch.float32))
        # The value network reads positions in floor units / floor size, flags as they are.
        scale = np.r_[np.full(2 * r, 1.0 / float(o.floor_size)), np.ones(obs_dim - 2 * r)]
        self.register_buffer(
            "obs_scale", torch.tensor(scale, dtype=torch.float32), persistent=False
        )
        # Row i: the robots other than i (not saved: models saved before it still load).
        others = [[j for j in range(r) if j != i] for i in range(r)]
        self.register_buffer("others", torch.tensor(others, dtype=torch.long), persistent=False)
        self.scorer = _mlp([6, hidden, 1])
        # Repulsion: a learned mix of hinges relu(c − clearance/safety) at a few clearances
        # c — cheap (no MLP over the R·8·R pairs) and zero at initialisation, so avoidance
        # is learned from the collision cost, not assumed.
        self.repulsion = nn.Parameter(torch.zeros(len(HINGES)))
        self.log_kappa = nn.Parameter(torch.tensor(math.log(3.0)))
        self.value = _mlp([obs_dim + 2 * r + 2, *value_arch])
        self.latent_dim_pi = r * len(DIRECTIONS)
        self.latent_dim_vf = value_arch[-1]

    def _geometry(self, obs: torch.Tensor) -> dict[str, torch.Tensor]:
        r, s = self.n_robots, self.n_seats
        pos = obs[:, : 2 * r].reshape(-1, r, 2)
        open_ = obs[:, 2 * r : 2 * r + s] > 0.5
        rel = self.targets - pos[:, :, None]  # (B, R, T, 2), T = S + R targets
        dist = torch.hypot(rel[..., 0], rel[..., 1])  # (B, R, T); norm over 2 is slower
        return {"pos": pos, "open": open_, "rel": rel, "dist": dist}

    def forward_actor(self, obs: torch.Tensor) -> torch.Tensor:
        """Logits of every robot's 8 moves, ``(B, R·8)``."""
        return self._actor(self._geometry(obs))

    def forward_critic(self, obs: torch.Tensor) -> torch.Tensor:
        """The value network's last hidden layer."""
        return self._critic(obs, self._geometry(obs))

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(actor logits, value latent)`` (SB3's ``mlp_extractor`` protocol)."""
        g = self._geometry(obs)  # once for both heads
        return self._actor(g), self._critic(obs, g)

    def _actor(self, g: dict[str, torch.Tensor]) -> torch.Tensor:
        pos, open_, rel, dist = g["pos"], g["open"], g["rel"], g["dist"]
        b, r, t = dist.shape
        # Only the allowed targets are scored — the open seats and the robot's own start
        # point, a few of the T per robot; the others get -1e9 (zero attention) either way.
        # The features are gathered for those rows alone: ``allowed`` flattened, ``idx`` the
        # rows, ``robot``/``target`` their indices (the same numbers as scoring every target
        # and masking, at a fifth of the work).
        allowed = torch.cat(
            [open_[:, None].expand(b, r, self.n_seats), self.own_home.expand(b, r, r)], 2
        )
        idx = allowed.reshape(-1).nonzero().squeeze(1)
        row, target = idx // t, idx % t  # row = batch·R + robot
        batch, robot = row // r, row % r
        d = dist.reshape(-1)[idx]
        # Other robots matter for the seats; a robot's wait target is its own.
        others = dist[batch[:, None], self.others[robot], target[:, None]]  # (rows, R-1)
        seat = 1.0 - self.is_home[target]
        other_min = others.amin(dim=1) * seat
        closer = (others < d[:, None]).sum(dim=1) * seat
        n_open = open_.sum(dim=1).float()[batch] / self.n_seats
        features = torch.stack(
            [
                d / self.floor,
                other_min / self.floor,
                (d - other_min) / self.floor,
                closer / max(r - 1, 1),
                self.is_home[target],
                n_open,
            ],
            dim=-1,
        )
        scores = dist.new_full((b * r * t,), -1e9).index_put((idx,), self.scorer(features)[:, 0])
        attention = torch.softmax(scores.reshape(b, r, t), dim=-1)
        unit = rel / dist.clamp_min(1e-3)[..., None]
        heading = torch.einsum("brt,brtc->brc", attention, unit)
        logits = self.log_kappa.exp() * (heading @ self.units.T)  # (B, R, 8)
        # Clearance of each robot's next position after each move from the other robots,
        # through the hinges relu(c − clearance/safety).
        # The other robots lead the axes, so summing over them is elementwise, not a
        # reduction over a trailing axis of R-1.
        nxt = (pos[:, :, None] + self.moves).clamp(0.0, self.floor)  # (B, R, 8, 2)
        other = pos[:, self.others].permute(2, 0, 1, 3)[..., None, :]  # (R-1, B, R, 1, 2)
        gap = torch.hypot(nxt[..., 0] - other[..., 0], nxt[..., 1] - other[..., 1])
        gap = gap / self.safety  # (R-1, B, R, 8)
        # The hinge levels on a leading axis: a trailing broadcast over them is slow.
        levels = self.hinges.view(-1, 1, 1, 1, 1)
        hinge = torch.relu(levels - gap).sum(dim=1)  # (H, B, R, 8)
        logits = logits - torch.tensordot(self.repulsion, hinge, dims=1)
        return logits.reshape(b, -1)

    def _critic(self, obs: torch.Tensor, g: dict[str, torch.Tensor]) -> torch.Tensor:
        s = self.n_seats
        dist, open_ = g["dist"][..., :s], g["open"]
        # Each robot's nearest open request (0 when none is open), and the summed gap of the
        # open requests to their nearest robot (the shaping potential, which the value has
        # to undo).
        nearest = dist.masked_fill(~open_[:, None], float("inf")).amin(dim=2)  # (B, R)
        some = open_.any(dim=1, keepdim=True)  # (B, 1)
        nearest = nearest.masked_fill(~some, 0.0)
        seat_gap = (dist.amin(dim=1) * open_).sum(dim=1, keepdim=True)  # (B, 1)
        n_open = open_.sum(dim=1, keepdim=True)
        inputs = torch.cat(
            [
                obs * self.obs_scale,
                nearest / self.floor,
                some.expand_as(nearest),
                seat_gap / self.floor,
                n_open / s,
            ],
            dim=1,
        )
        out: torch.Tensor = torch.tanh(self.value(inputs))
        return out


class SharedMultiCategorical(MultiCategoricalDistribution):
    """SB3's ``MultiCategoricalDistribution`` for sub-actions of one size, as one Categorical.

    SB3 builds one ``Categorical`` per sub-action and samples, scores and sums them one by
    one; with every robot choosing among the same 8 moves the logits reshape to ``(B, R, 8)``
    and one batched ``Categorical`` (:attr:`joint`, batch shape ``(B, R)``) does it all, a
    third of the distribution's calls on every rollout step and minibatch. The same
    distribution: independent sub-actions, each a softmax of its logits.
    :attr:`distribution` stays what SB3 documents, one ``Categorical`` per sub-action
    (built when read).

    Args:
        count: Number of sub-actions (robots).
        size: Choices per sub-action.
    """

    def __init__(self, count: int, size: int) -> None:
        self.joint: Categorical | None = None
        super().__init__([size] * count)
        self.count, self.size = int(count), int(size)

    @property  # type: ignore[override]
    def distribution(self) -> list[Categorical] | None:
        """One ``Categorical`` per sub-action (SB3's ``MultiCategoricalDistribution`` API)."""
        if self.joint is None:
            return None
        logits = self.joint.logits
        return [Categorical(logits=logits[:, j]) for j in range(self.count)]

    @distribution.setter
    def distribution(self, value: Any) -> None:
        if value is not None:  # SB3's constructor sets None; nothing else assigns it
            raise AttributeError("set the distribution through proba_distribution")
        self.joint = None

    def proba_distribution(self, action_logits: torch.Tensor) -> SharedMultiCategorical:
        """Set the distribution from flat logits ``(B, count·size)``."""
        self.joint = Categorical(logits=action_logits.reshape(-1, self.count, self.size))
        return self

    def log_prob(self, actions: torch.Tensor) -> torch.Tensor:
        """Joint log-probability ``(B,)`` of actions ``(B, count)``."""
        return self._joint.log_prob(actions.reshape(-1, self.count)).sum(dim=1)

    def entropy(self) -> torch.Tensor:
        """Joint entropy ``(B,)``: the sub-actions' sum."""
        return self._joint.entropy().sum(dim=1)

    def sample(self) -> torch.Tensor:
        """Actions ``(B, count)``."""
        return self._joint.sample()

    def mode(self) -> torch.Tensor:
        """The most likely action of every sub-action ``(B, count)`` (as SB3: argmax of probs)."""
        return torch.argmax(self._joint.probs, dim=-1)

    @property
    def _joint(self) -> Categorical:
        if self.joint is None:
            raise RuntimeError("call proba_distribution first")
        return self.joint


class ServingPolicy(ActorCriticPolicy):
    """SB3's ``ActorCriticPolicy`` with :class:`ServingNetwork` as its network.

    Args:
        observation_space: As SB3 passes it.
        action_space: ``MultiDiscrete([8] * R)``.
        lr_schedule: As SB3 passes it.
        env_options: The environment's options (recorded with the model, so ``PPO.load``
            rebuilds the same geometry).
        hidden: Width of the target scorer's hidden layer.
        value_arch: Hidden sizes of the value MLP.
        **kwargs: Passed to ``ActorCriticPolicy`` (``net_arch`` is not used).
    """

    def __init__(
        self,
        observation_space: Any,
        action_space: Any,
        lr_schedule: Any,
        env_options: Mapping[str, Any] | None = None,
        hidden: int = 16,
        value_arch: tuple[int, ...] | list[int] = (64, 64),
        **kwargs: Any,
    ) -> None:
        self.env_options = dict(env_options or {})
        self.hidden = int(hidden)
        self.value_arch = tuple(int(v) for v in value_arch)
        kwargs.pop("net_arch", None)
        kwargs.setdefault("ortho_init", False)  # the network initialises itself
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)
        # The network's logits are the distribution's: no extra linear layer on top.
        self.action_net = nn.Identity()
        nvec = [int(n) for n in getattr(action_space, "nvec", [])]
        if nvec and len(set(nvec)) == 1:  # every robot picks among the same moves
            self.action_dist = SharedMultiCategorical(len(nvec), nvec[0])
        self.optimizer = self.optimizer_class(  # as ActorCriticPolicy._build makes it
            self.parameters(),
            lr=lr_schedule(1),
            **self.optimizer_kwargs,  # type: ignore[call-arg]
        )

    def forward(
        self, obs: torch.Tensor, deterministic: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """SB3's ``forward`` (actions, values, log-probabilities), keeping the distribution.

        The shield breaks ties by the probabilities the rollout just sampled from; keeping
        them here (:attr:`last_distribution`) spares a second forward pass on every step
        where some proposal is unsafe (``ltlsafe.rollout.sb3_hooks.action_probabilities``).
        """
        latent_pi, latent_vf = self.mlp_extractor(self.extract_features(obs))
        values = self.value_net(latent_vf)
        distribution = self.action_dist.proba_distribution(action_logits=latent_pi)
        actions = distribution.get_actions(deterministic=deterministic)
        log_prob = distribution.log_prob(actions)
        #: ``(observations as numpy, distribution)`` of the last forward pass.
        self.last_distribution = (obs.detach().cpu().numpy(), distribution)
        return actions.reshape((-1, *self.action_space.shape)), values, log_prob  # type: ignore[misc]

    def _build_mlp_extractor(self) -> None:
        options = ServingOptions.from_kwargs(**self.env_options)
        obs_dim = int(np.prod(self.observation_space.shape or (0,)))
        # SB3 types the attribute as its MlpExtractor; any module with its protocol works.
        self.mlp_extractor = ServingNetwork(  # type: ignore[assignment]
            obs_dim, options, self.hidden, self.value_arch
        )
