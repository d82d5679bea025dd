"""Batched Nuclear Plant Robot core: N copies stepped in one numpy call.

The dynamics are not re-implemented here: :meth:`NuclearPlantCore.step` draws, per copy
and robot, one counter-based uniform, decides whether each robot's move succeeds with the
model's :meth:`~ltlsafe.envs.nuclear.model.NuclearPlantModel.success_probs`, and advances
the state with the model's :meth:`~ltlsafe.envs.nuclear.model.NuclearPlantModel.apply` —
the same function the exact successor distribution is built from. So the sampled
environment follows the transition model by construction, and the frequency test in
``tests/envs/test_nuclear_model.py`` checks the sampling itself.

Randomness: copy ``i``'s draws are a pure function of ``(seed_i, episode_i, counter)``
(``ltlsafe.envs.rng``): counter 0 is the start-room draw of an episode, counter
``1 + 2 t + r`` robot ``r``'s draw at step ``t``. Hence N copies with seeds ``s .. s+N-1``
reproduce N single environments seeded ``s + i`` exactly, for any N.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from ltlsafe.envs import rng
from ltlsafe.envs.nuclear.model import (
    EXTRA_NAMES,
    LABEL_NAMES,
    N_ACTIONS,
    N_ROBOTS,
    N_ROOMS,
    STATE_DTYPE,
    STATE_FIELDS,
    NuclearPlantModel,
    NuclearPlantOptions,
    check_actions,
)
from ltlsafe.envs.options import ActionError
from ltlsafe.errors import ConfigError

__all__ = ["NuclearPlantCore", "episode_states"]


class NuclearPlantCore:
    """N copies of the Nuclear Plant Robot environment (see ``docs/nuclear.md``).

    Args:
        num_envs: number of copies N (>= 1).
        **options: :class:`~ltlsafe.envs.nuclear.model.NuclearPlantOptions` fields; unknown
            names or impossible values raise :class:`~ltlsafe.errors.ConfigError`.

    Attributes:
        model: the exact transition model the core steps through.
        options: the validated options.
        single_observation_space: ``Box(0, high, (20,), float32)``.
        single_action_space: ``MultiDiscrete([5, 5])`` (stay, up, down, left, right per robot).
    """

    n_robots = N_ROBOTS
    label_names: tuple[str, ...] = LABEL_NAMES
    extra_names: tuple[str, ...] = EXTRA_NAMES

    def __init__(self, num_envs: int = 1, **options: Any) -> None:
        if (
            isinstance(num_envs, bool)
            or not isinstance(num_envs, (int, np.integer))
            or num_envs < 1
        ):
            raise ConfigError(f"num_envs must be an int >= 1, got {num_envs!r}")
        self.num_envs = int(num_envs)
        self.options: NuclearPlantOptions = NuclearPlantOptions.from_kwargs(**options)
        self.model = NuclearPlantModel(self.options)
        self.single_observation_space = spaces.Box(
            low=self.model.obs_low, high=self.model.obs_high, dtype=np.float32
        )
        self.single_action_space = spaces.MultiDiscrete(
            np.full(N_ROBOTS, N_ACTIONS, dtype=np.int64)
        )
        n = self.num_envs
        self._init_probs, self._init_states = self.model.initial_batch()
        self._init_cdf = np.cumsum(self._init_probs)
        self._states = np.repeat(self._init_states[:1], n, axis=0)
        self._t = np.zeros(n, dtype=np.int64)
        self._seeds = np.zeros(n, dtype=np.uint64)
        self._episodes = np.zeros(n, dtype=np.uint64)
        self._keys = np.zeros(n, dtype=np.uint64)
        self._seeded = False
        self._rows = np.arange(n)

    # ------------------------------------------------------------------ resetting
    def reset(self, seed: int | Sequence[int] | None = None) -> np.ndarray:
        """Start a new episode in every copy.

        Args:
            seed: an int ``s`` (copy ``i`` gets ``s + i``), one int per copy, or ``None``
                (the first time: fresh entropy; later: each copy's next episode).

        Returns:
            ``(N, 20)`` float32 observations.
        """
        if seed is None:
            if not self._seeded:
                self._set_seeds(rng.entropy_seed() + np.arange(self.num_envs, dtype=np.uint64))
            else:
                self._episodes += np.uint64(1)
        else:
            self._set_seeds(_seed_array(seed, self.num_envs))
        return self._start(np.ones(self.num_envs, dtype=bool))

    def reset_where(self, mask: np.ndarray) -> np.ndarray:
        """Start the next episode of the masked copies only (each continues its own seed).

        Returns:
            ``(N, 20)`` observations of all copies.
        """
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (self.num_envs,):
            raise ConfigError(
                f"reset_where mask must have shape ({self.num_envs},), got {mask.shape}"
            )
        if not self._seeded:
            self._set_seeds(rng.entropy_seed() + np.arange(self.num_envs, dtype=np.uint64))
            mask = np.ones(self.num_envs, dtype=bool)  # nothing was started yet
        else:
            self._episodes[mask] += np.uint64(1)
        return self._start(mask)

    def _set_seeds(self, seeds: np.ndarray) -> None:
        self._seeds = seeds.astype(np.uint64)
        self._episodes = np.zeros(self.num_envs, dtype=np.uint64)
        self._seeded = True

    def _start(self, mask: np.ndarray) -> np.ndarray:
        self._keys[mask] = rng.episode_keys(self._seeds[mask], self._episodes[mask])
        if len(self._init_cdf) == 1:
            pick = np.zeros(int(mask.sum()), dtype=np.int64)
        else:
            u = rng.uniforms(self._keys[mask], np.zeros(int(mask.sum()), dtype=np.uint64))
            pick = np.minimum(
                np.searchsorted(self._init_cdf, u, side="right"), len(self._init_cdf) - 1
            )
        self._states[mask] = self._init_states[pick]
        self._t[mask] = 0
        return self.observe()

    # ------------------------------------------------------------------- stepping
    def step(
        self, actions: np.ndarray
    ) -> tuple[
        np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray], dict[str, np.ndarray]
    ]:
        """Advance every copy one step (no autoreset; see ``docs/contracts.md``).

        Args:
            actions: ``(N, 2)`` ints in ``0..4``.

        Returns:
            ``(obs (N, 20) float32, reward (N,) float64, terminated (N,), truncated (N,),
            labels {name: (N,) bool}, extras {name: (N,) float64})``.
        """
        if not self._seeded:
            raise ConfigError("call reset() before step()")
        acts = check_actions(actions, self.num_envs)
        counters = (
            np.uint64(1)
            + np.uint64(N_ROBOTS) * self._t.astype(np.uint64)[:, None]
            + np.arange(N_ROBOTS, dtype=np.uint64)[None, :]
        )
        u = rng.uniforms(self._keys[:, None], counters)
        success = u < self.model.success_probs(self._states, acts)
        nxt, reward, labels, extras = self.model.apply(self._states, acts, success)
        self._states = nxt
        self._t += 1
        terminated = labels["visits_complete"].copy()
        truncated = (self._t >= self.options.max_steps) & ~terminated
        return self.observe(), reward, terminated, truncated, labels, extras

    def predict_labels(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        """Worst-case labels of candidate joint actions, state unchanged (the shield's hook).

        A label is True if it is True in any outcome of positive probability.

        Args:
            actions: ``(N, 2)`` → labels ``(N,)``; or ``(N, K, 2)`` → labels ``(N, K)``.
        """
        arr = np.asarray(actions)
        if arr.ndim == 2:
            k, flat = None, arr
        elif arr.ndim == 3 and arr.shape[0] == self.num_envs:
            k, flat = arr.shape[1], arr.reshape(-1, arr.shape[-1])
        else:
            raise ActionError(
                f"actions: expected shape ({self.num_envs}, {N_ROBOTS}) or "
                f"({self.num_envs}, K, {N_ROBOTS}), got {arr.shape}"
            )
        states = self._states if k is None else np.repeat(self._states, k, axis=0)
        out = self.model.successors_batch(states, check_actions(flat, states.shape[0]))
        possible = out.probs > 0
        shape = (self.num_envs,) if k is None else (self.num_envs, k)
        return {
            name: np.any(value & possible, axis=1).reshape(shape)
            for name, value in out.labels.items()
        }

    # ------------------------------------------------------------- views' hooks
    def observe(self) -> np.ndarray:
        """``(N, 20)`` float32 observations of the current states."""
        return self.model.observation_batch(self._states)

    def model_states(self) -> np.ndarray:
        """``(N, 10)`` the copies' states in the exact model (the model shield reads them)."""
        return self._states.copy()

    @property
    def states(self) -> np.ndarray:
        """A copy of the ``(N, 10)`` int8 model states (fields ``STATE_FIELDS``)."""
        return self._states.copy()

    @property
    def steps(self) -> np.ndarray:
        """A copy of the ``(N,)`` step counters of the current episodes."""
        return self._t.copy()

    def state(self, index: int = 0) -> tuple[int, ...]:
        """Copy ``index``'s state as the model's hashable tuple."""
        return tuple(int(v) for v in self._states[index])

    def set_state(self, index: int, **fields: int) -> None:
        """Put copy ``index`` into a hand-built state (tests, pictures).

        Args:
            index: the copy.
            **fields: any of ``STATE_FIELDS`` (``room_0``, ``room_1``, ``visits_1`` ..
                ``visits_6``, ``room4_visits_0``, ``room4_visits_1``) and ``t`` (the step
                counter); omitted fields keep their value.

        Raises:
            ConfigError: an unknown field or a value outside its range.
        """
        if not self._seeded:
            self.reset()
        row = self._states[index].copy()
        o = self.options
        limits = {"room_0": (1, N_ROOMS), "room_1": (1, N_ROOMS)}
        limits.update({f"visits_{r}": (0, o.visit_target) for r in range(1, N_ROOMS + 1)})
        limits.update({f"room4_visits_{i}": (0, o.room4_limit + 1) for i in range(N_ROBOTS)})
        for name, value in fields.items():
            if name == "t":
                if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
                    raise ConfigError(f"state field 't' must be an int >= 0, got {value!r}")
                continue
            if name not in limits:
                raise ConfigError(
                    f"unknown state field {name!r}; allowed: {', '.join((*STATE_FIELDS, 't'))}"
                )
            low, high = limits[name]
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, np.integer))
                or not low <= value <= high
            ):
                raise ConfigError(
                    f"state field {name!r} must be an int in {low}..{high}, got {value!r}"
                )
            row[STATE_FIELDS.index(name)] = int(value)
        self._states[index] = row
        if "t" in fields:
            self._t[index] = int(fields["t"])

    def set_states(self, states: np.ndarray, steps: np.ndarray | int = 0) -> np.ndarray:
        """Put every copy into a model state at once (vectorised :meth:`set_state`).

        Args:
            states: ``(N, 10)`` ints, e.g. ``model.decode(indices)``; each must be a valid
                state (rooms 1..6, visits 0..``visit_target``, room-4 entries
                0..``room4_limit + 1``).
            steps: step counter(s) of the copies (scalar or ``(N,)``).

        Returns:
            ``(N, 20)`` observations.

        Raises:
            ConfigError: wrong shape or a value outside its field's range (named).
        """
        arr = np.asarray(states, dtype=np.int64)
        if arr.shape != (self.num_envs, len(STATE_FIELDS)):
            raise ConfigError(
                f"states must have shape ({self.num_envs}, {len(STATE_FIELDS)}), got {arr.shape}"
            )
        low = np.array([1, 1] + [0] * (len(STATE_FIELDS) - 2))
        high = self.model.radices - 1 + low
        bad = (arr < low) | (arr > high)
        if bad.any():
            col = int(np.flatnonzero(bad.any(axis=0))[0])
            raise ConfigError(
                f"state field {STATE_FIELDS[col]!r} must be in {low[col]}..{high[col]}, "
                f"got {arr[bad.any(axis=1), col][0]}"
            )
        t = np.broadcast_to(np.asarray(steps, dtype=np.int64), (self.num_envs,))
        if (t < 0).any():
            raise ConfigError("steps must be >= 0")
        if not self._seeded:
            self.reset()
        self._states = arr.astype(STATE_DTYPE)
        self._t = t.copy()
        return self.observe()

    def agent_observation(self, obs: np.ndarray, agent: int) -> np.ndarray:
        """The ego view of robot ``agent``: its own room block and room-4 count first."""
        if agent == 0:
            return obs.copy()
        out = obs.copy()
        out[:, 0:N_ROOMS], out[:, N_ROOMS : 2 * N_ROOMS] = (
            obs[:, N_ROOMS : 2 * N_ROOMS],
            obs[:, 0:N_ROOMS],
        )
        out[:, -2], out[:, -1] = obs[:, -1], obs[:, -2]
        return out

    def render_rgb(self, index: int = 0) -> np.ndarray:
        """Copy ``index``'s current state as an ``(H, W, 3)`` uint8 picture."""
        from ltlsafe.envs.nuclear.render import render_state  # matplotlib-free, but lazy

        return render_state(self._states[index], self.options, step=int(self._t[index]))


def episode_states(
    actions: Sequence[Sequence[int]] | np.ndarray,
    *,
    seed: int = 0,
    options: NuclearPlantOptions | None = None,
) -> list[tuple[int, ...]]:
    """Replay a joint-action sequence in a seeded core; the visited states, start first.

    Stops early when the episode terminates or truncates. Useful to draw a GIF with
    :func:`ltlsafe.envs.nuclear.render.render_state`::

        frames = [render_state(s, opts, step=t) for t, s in enumerate(episode_states(acts))]

    Args:
        actions: joint actions, one ``(2,)`` row per step.
        seed: the core's seed.
        options: the environment options; defaults if ``None``.

    Returns:
        The state tuples (``NuclearPlantCore.state``), the start state first.
    """
    o = options if options is not None else NuclearPlantOptions()
    core = NuclearPlantCore(1, **o.to_dict())
    core.reset(seed=seed)
    out = [core.state(0)]
    for a in actions:
        _, _, term, trunc, _, _ = core.step(np.asarray(a, dtype=np.int64).reshape(1, N_ROBOTS))
        out.append(core.state(0))
        if term[0] or trunc[0]:
            break
    return out


def _seed_array(seed: int | Sequence[int], n: int) -> np.ndarray:
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        values = [int(seed) + i for i in range(n)]
    else:
        values = list(seed)  # type: ignore[arg-type]
        if len(values) != n:
            raise ConfigError(f"seed: expected {n} seeds (one per copy), got {len(values)}")
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or int(v) < 0:
            raise ConfigError(f"seed: must be a non-negative int, got {v!r}")
    return np.array([int(v) % (1 << 64) for v in values], dtype=np.uint64)
