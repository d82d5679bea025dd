"""Generic Gymnasium and PettingZoo views over any batched environment core.

One implementation of the dynamics lives in a *batched core* (N copies stepped by numpy in
one call, see ``docs/contracts.md``); every user-facing interface is a thin view over it:

* :class:`CoreEnv` — a ``gymnasium.Env``: the core with ``num_envs=1``; ``step`` only
  reshapes the action and unpacks row 0.
* :class:`CoreVectorEnv` — a ``gymnasium.vector.VectorEnv``: the core with ``num_envs=N``
  and **same-step autoreset** (``AutoresetMode.SAME_STEP``, see below).
* :class:`CoreParallelEnv` — a PettingZoo ``ParallelEnv``: agents ``robot_0``, ``robot_1``,
  …, one ``Discrete`` action each, a shared reward, and (by default) the full state as
  every agent's observation.

An environment package subclasses each view and sets ``core_cls`` (and ``metadata``)::

    class ServingRobotsEnv(CoreEnv):
        core_cls = ServingRobotsCore
        metadata = {"render_modes": ["rgb_array"], "render_fps": 8}

The view contract (what a core must offer beyond ``docs/contracts.md``):

* ``core_cls(num_envs, **options)`` validates ``options`` (raising ``ConfigError``).
* ``observe() -> obs (N, obs_dim)`` — the current observations, state unchanged.
* ``render_rgb(index: int = 0) -> np.ndarray (H, W, 3) uint8`` — **the rendering hook**:
  a picture of copy ``index``'s current state.
* ``set_state(index: int, **fields) -> None`` — optional; puts copy ``index`` into a
  hand-built state (tests, pictures). Views reach it through
  ``reset(options={"state": {...}})``.
* ``agent_observation(obs: (N, obs_dim), agent: int) -> (N, obs_dim)`` — optional; the
  observation agent ``agent`` gets when a ``CoreParallelEnv`` is built with
  ``agent_view="ego"`` (same space as the full observation).

Info conventions:

* Single env: ``info["labels"]`` is a dict name → Python ``bool`` / ``float`` (the labels
  produced by this step), every extra is a top-level key (``info["battery_used"]``).
  ``reset`` returns an empty info (labels are produced by steps).
* Vector env: ``info["labels"]`` is a dict name → ``(N,)`` array, extras are ``(N,)`` arrays
  at the top level; every key ``k`` has Gymnasium's mask ``info["_k"]`` (all True).
* Same-step autoreset: when copy ``i`` terminates or truncates, the returned observation row
  ``i`` is already the first observation of its next episode; the last observation of the
  finished episode is ``info["final_obs"][i]`` (object array, ``None`` elsewhere, mask
  ``info["_final_obs"]``) and its info ``info["final_info"]`` (masked by
  ``info["_final_info"]``). The step's ``labels``, ``reward``, ``terminated`` and
  ``truncated`` always describe the step just taken, so a monitor steps on them and then
  resets the finished copies. We chose same-step (not Gymnasium's default next-step) because
  it wastes no step on a reset and matches Stable-Baselines3's ``VecEnv`` semantics.
* Reset options: ``{"state": {...}}`` calls ``core.set_state(i, **state)`` after the reset
  (single and parallel env: copy 0; vector env: every copy, or a list of dicts, one per
  copy). Other reset-option keys are ignored, as Gymnasium environments conventionally do
  (PettingZoo's API test passes arbitrary ones).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar, Protocol, runtime_checkable

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from pettingzoo import ParallelEnv

from ltlsafe.envs.options import ActionError
from ltlsafe.errors import ConfigError

__all__ = [
    "ActionError",
    "BatchedCore",
    "CoreEnv",
    "CoreParallelEnv",
    "CoreVectorEnv",
    "labels_to_python",
]


@runtime_checkable
class BatchedCore(Protocol):
    """What the views need from a batched core (``docs/contracts.md`` plus the view hooks)."""

    num_envs: int
    single_observation_space: spaces.Box
    single_action_space: spaces.MultiDiscrete
    label_names: tuple[str, ...]
    extra_names: tuple[str, ...]

    def reset(self, seed: int | Sequence[int] | None = None) -> np.ndarray: ...

    def reset_where(self, mask: np.ndarray) -> np.ndarray: ...

    def step(
        self, actions: np.ndarray
    ) -> tuple[
        np.ndarray,
        np.ndarray,
        np.ndarray,
        np.ndarray,
        dict[str, np.ndarray],
        dict[str, np.ndarray],
    ]: ...

    def predict_labels(self, actions: np.ndarray) -> dict[str, np.ndarray]: ...

    def observe(self) -> np.ndarray: ...

    def render_rgb(self, index: int = 0) -> np.ndarray: ...


def labels_to_python(arrays: Mapping[str, np.ndarray], index: int = 0) -> dict[str, Any]:
    """Row ``index`` of a dict of ``(N,)`` arrays as Python scalars (``bool`` / ``float``)."""
    return {name: value[index].item() for name, value in arrays.items()}


def _check_render_mode(render_mode: str | None, metadata: Mapping[str, Any]) -> None:
    allowed = metadata.get("render_modes", [])
    if render_mode is not None and render_mode not in allowed:
        raise ConfigError(
            f"render_mode={render_mode!r} is not supported; allowed: {allowed} or None"
        )


def _reset_single_copy(core: Any, seed: int | None, options: dict[str, Any] | None) -> np.ndarray:
    """Reset a one-copy core (the single-env and PettingZoo views); returns ``(1, d)`` obs.

    Without a seed the copy continues its own seed stream; ``options["state"]`` hand-builds it.
    """
    if seed is not None:
        obs = core.reset(seed=int(seed))
    else:
        obs = core.reset_where(np.ones(1, dtype=bool))
    if _apply_state_option(core, options, range(1)):
        obs = core.observe()
    return np.asarray(obs)


def _apply_state_option(core: Any, options: Mapping[str, Any] | None, indices: range) -> bool:
    """Apply ``options["state"]`` through ``core.set_state``; return whether it did."""
    if not options or "state" not in options:
        return False
    state = options["state"]
    if not hasattr(core, "set_state"):
        raise ConfigError(f"reset option 'state' is not supported by {type(core).__name__}")
    if isinstance(state, Mapping):
        per_copy: list[Mapping[str, Any]] = [state] * len(indices)
    elif isinstance(state, Sequence) and len(state) == len(indices):
        per_copy = list(state)
    else:
        raise ConfigError(
            f"reset option 'state' must be a dict of state fields or a list of {len(indices)} dicts"
        )
    for i, fields in zip(indices, per_copy):
        core.set_state(i, **dict(fields))
    return True


class CoreEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """A ``gymnasium.Env`` over a batched core with one copy.

    Args:
        render_mode: ``None`` or ``"rgb_array"`` (``render()`` returns an ``(H, W, 3)``
            ``uint8`` array drawn by the core's ``render_rgb``).
        **options: environment options, validated by the core (unknown names and impossible
            values raise :class:`~ltlsafe.errors.ConfigError`).

    Attributes:
        core: the underlying batched core (``num_envs == 1``); use it for ``set_state``.
    """

    core_cls: ClassVar[type[Any]]
    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 8}  # noqa: RUF012

    def __init__(self, render_mode: str | None = None, **options: Any) -> None:
        _check_render_mode(render_mode, self.metadata)
        self.core = self.core_cls(1, **options)
        self.render_mode = render_mode
        self.observation_space = self.core.single_observation_space
        self.action_space = self.core.single_action_space
        self._nvec = np.asarray(self.core.single_action_space.nvec, dtype=np.int64)
        self._n_act = int(len(self._nvec))

    @property
    def options(self) -> Any:
        """The validated option dataclass of the core."""
        return self.core.options

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``seed`` makes it reproducible, ``options["state"]`` hand-builds it."""
        super().reset(seed=seed)
        obs = _reset_single_copy(self.core, seed, options)
        return obs[0], {}

    def _as_action(self, action: Any) -> np.ndarray:
        arr = np.asarray(action)
        if arr.shape != (self._n_act,) or not np.issubdtype(arr.dtype, np.integer):
            if arr.shape == (self._n_act,) and np.all(np.mod(arr, 1) == 0):
                arr = arr.astype(np.int64)
            else:
                raise ActionError(
                    f"action must be {self._n_act} integers (one per robot), got {action!r}"
                )
        if np.any(arr < 0) or np.any(arr >= self._nvec):
            raise ActionError(f"action {arr.tolist()} outside {self.action_space}")
        return arr.reshape(1, self._n_act)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Advance one step; ``info["labels"]`` holds the labels this step produced."""
        obs, reward, terminated, truncated, labels, extras = self.core.step(self._as_action(action))
        info: dict[str, Any] = {"labels": labels_to_python(labels)}
        info.update(labels_to_python(extras))
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), info

    def predict_labels(self, actions: Any) -> dict[str, Any]:
        """Labels each candidate action would produce next, state unchanged (the shield hook).

        Args:
            actions: one joint action ``(n_robots,)`` → dict of Python scalars, or ``K``
                candidates ``(K, n_robots)`` → dict of ``(K,)`` arrays.
        """
        arr = np.asarray(actions, dtype=np.int64)
        if arr.ndim == 1:
            return labels_to_python(self.core.predict_labels(arr.reshape(1, -1)))
        if arr.ndim == 2:
            out = self.core.predict_labels(arr.reshape(1, *arr.shape))
            return {k: v[0] for k, v in out.items()}
        raise ActionError(f"actions must have shape (n_robots,) or (K, n_robots), got {arr.shape}")

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """The current state as an RGB array when ``render_mode == "rgb_array"``."""
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render() called without render_mode; pass render_mode='rgb_array'"
            )
            return None
        frame: np.ndarray = self.core.render_rgb(0)
        return frame


class CoreVectorEnv(VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """A Gymnasium ``VectorEnv`` over a batched core, with same-step autoreset.

    Args:
        num_envs: number of copies N.
        render_mode: ``None`` or ``"rgb_array"`` (``render()`` returns a tuple of N frames).
        **options: environment options, validated by the core.
    """

    core_cls: ClassVar[type[Any]]
    metadata: dict[str, Any] = {  # noqa: RUF012
        "render_modes": ["rgb_array"],
        "render_fps": 8,
        "autoreset_mode": AutoresetMode.SAME_STEP,
    }

    def __init__(self, num_envs: int = 1, render_mode: str | None = None, **options: Any) -> None:
        _check_render_mode(render_mode, self.metadata)
        if int(num_envs) < 1:
            raise ConfigError(f"num_envs must be >= 1, got {num_envs}")
        self.num_envs = int(num_envs)
        self.core = self.core_cls(self.num_envs, **options)
        self.render_mode = render_mode
        self.single_observation_space = self.core.single_observation_space
        self.single_action_space = self.core.single_action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._all = np.ones(self.num_envs, dtype=bool)

    @property
    def options(self) -> Any:
        """The validated option dataclass of the core."""
        return self.core.options

    def reset(
        self,
        *,
        seed: int | Sequence[int] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every copy (int seed s → copy i gets s + i; a list gives one per copy)."""
        if seed is not None:
            self._np_random, self._np_random_seed = gymnasium.utils.seeding.np_random(
                seed if isinstance(seed, int) else int(list(seed)[0])
            )
            obs = self.core.reset(seed=seed)
        else:
            obs = self.core.reset_where(self._all)
        if _apply_state_option(self.core, options, range(self.num_envs)):
            obs = self.core.observe()
        return obs, {}

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step all copies; finished copies are reset in the same call (see module docs)."""
        acts = np.asarray(actions)
        if acts.shape != (self.num_envs, len(self.core.single_action_space.nvec)):
            raise ActionError(
                f"actions must have shape {(self.num_envs, len(self.core.single_action_space.nvec))}, "
                f"got {acts.shape}"
            )
        obs, reward, terminated, truncated, labels, extras = self.core.step(acts)
        info = self._info(labels, extras)
        done = terminated | truncated
        if done.any():
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done):
                final_obs[i] = obs[i].copy()
            info["final_obs"] = final_obs
            info["_final_obs"] = done.copy()
            final_info = {k: v for k, v in info.items()}
            info["final_info"] = final_info
            info["_final_info"] = done.copy()
            obs = self.core.reset_where(done)
        return obs, reward, terminated, truncated, info

    def _info(self, labels: dict[str, np.ndarray], extras: dict[str, np.ndarray]) -> dict[str, Any]:
        all_true = self._all
        lab: dict[str, Any] = dict(labels)
        for name in labels:
            lab["_" + name] = all_true
        info: dict[str, Any] = {"labels": lab, "_labels": all_true}
        for name, value in extras.items():
            info[name] = value
            info["_" + name] = all_true
        return info

    def predict_labels(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        """The core's ``predict_labels`` (``(N, m)`` → ``(N,)``, ``(N, K, m)`` → ``(N, K)``)."""
        out: dict[str, np.ndarray] = self.core.predict_labels(np.asarray(actions))
        return out

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One RGB frame per copy when ``render_mode == "rgb_array"``."""
        if self.render_mode is None:
            return None
        return tuple(self.core.render_rgb(i) for i in range(self.num_envs))


class CoreParallelEnv(ParallelEnv[str, np.ndarray, int]):
    """A PettingZoo ``ParallelEnv`` over a batched core with one copy.

    Each robot is an agent ``robot_<i>`` with a ``Discrete`` action (its entry of the joint
    ``MultiDiscrete`` action); the reward is shared (every agent gets the team reward);
    every agent's ``info`` is the single-env info (labels and extras). When the episode ends
    all agents terminate (or truncate) together and ``agents`` becomes empty.

    Args:
        render_mode: ``None`` or ``"rgb_array"``.
        agent_view: ``"full"`` (default: each agent observes the full state) or ``"ego"``
            (the core's ``agent_observation`` hook, e.g. own position first).
        **options: environment options, validated by the core.
    """

    core_cls: ClassVar[type[Any]]
    metadata: dict[str, Any] = {  # noqa: RUF012
        "name": "ltlsafe_core_v0",
        "render_modes": ["rgb_array"],
        "render_fps": 8,
        "is_parallelizable": True,
    }

    def __init__(
        self, render_mode: str | None = None, agent_view: str = "full", **options: Any
    ) -> None:
        _check_render_mode(render_mode, self.metadata)
        if agent_view not in ("full", "ego"):
            raise ConfigError(f"agent_view={agent_view!r} is not allowed; use 'full' or 'ego'")
        self.core = self.core_cls(1, **options)
        if agent_view == "ego" and not hasattr(self.core, "agent_observation"):
            raise ConfigError(f"agent_view='ego' is not supported by {type(self.core).__name__}")
        self.agent_view = agent_view
        self.render_mode = render_mode
        nvec = np.asarray(self.core.single_action_space.nvec)
        self.possible_agents = [f"robot_{i}" for i in range(len(nvec))]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._action_spaces = {a: spaces.Discrete(int(nvec[i])) for a, i in self._index.items()}
        self._obs_space = self.core.single_observation_space
        self._last_obs: np.ndarray = np.zeros((1, self._obs_space.shape[0]), dtype=np.float32)

    @functools.cache  # noqa: B019 - PettingZoo requires the same object
    def observation_space(self, agent: str) -> spaces.Space[Any]:
        """Every agent's observation space (the full-state Box)."""
        return self._obs_space

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Space[Any]:
        """The agent's ``Discrete`` action space."""
        return self._action_spaces[agent]

    def state(self) -> np.ndarray:
        """The global state (the full observation)."""
        return self._last_obs[0].copy()

    def _observations(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        if self.agent_view == "full":
            return {a: obs[0].copy() for a in self.agents}
        return {a: self.core.agent_observation(obs, i)[0] for a, i in self._index.items()}

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start an episode; all agents become live."""
        obs = _reset_single_copy(self.core, seed, options)
        self.agents = list(self.possible_agents)
        self._last_obs = obs
        return self._observations(obs), {a: {} for a in self.agents}

    def step(
        self, actions: Mapping[str, Any]
    ) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """Step with one action per live agent; returns per-agent dicts."""
        if not self.agents:
            return {}, {}, {}, {}, {}
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ActionError(f"missing actions for agents {missing}; every live agent must act")
        joint = np.zeros((1, len(self.possible_agents)), dtype=np.int64)
        for agent, i in self._index.items():
            a = int(actions[agent])
            if not 0 <= a < self._action_spaces[agent].n:
                raise ActionError(f"action {a} of {agent} outside {self._action_spaces[agent]}")
            joint[0, i] = a
        obs, reward, terminated, truncated, labels, extras = self.core.step(joint)
        self._last_obs = obs
        observations = self._observations(obs)
        info: dict[str, Any] = {"labels": labels_to_python(labels)}
        info.update(labels_to_python(extras))
        r, term, trunc = float(reward[0]), bool(terminated[0]), bool(truncated[0])
        agents = self.agents
        result = (
            observations,
            {a: r for a in agents},
            {a: term for a in agents},
            {a: trunc for a in agents},
            {a: dict(info) for a in agents},
        )
        if term or trunc:
            self.agents = []
        return result

    def render(self) -> np.ndarray | None:
        """The current state as an RGB array when ``render_mode == "rgb_array"``."""
        if self.render_mode is None:
            return None
        frame: np.ndarray = self.core.render_rgb(0)
        return frame

    def close(self) -> None:
        """Nothing to release."""
