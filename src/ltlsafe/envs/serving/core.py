"""Serving Robots (the paper's first case study, §3.3.1; docs/envs.md) as a batched numpy core: N restaurants per call.

Three robots move on a continuous 10 × 10 floor and serve requests issued by 13 seats.
This module holds the only implementation of the dynamics; the Gymnasium, VectorEnv and
PettingZoo classes in this package are views over :class:`ServingRobotsCore`. The layout
and the options (:class:`ServingOptions`, ``DEFAULT_SEATS``, ``DIRECTIONS``, …) are defined
in :mod:`ltlsafe.envs.serving.options` and re-exported here.

One step, for every copy at once (the order matters and is part of the definition):

1. Every robot with charge left moves ``step_length`` in its direction (0 = +y, then
   clockwise in 45° steps: 1 = north-east, 2 = +x, …, 7 = north-west); positions are clipped
   to ``[0, floor_size]``. A robot whose battery is empty stays put.
2. Each robot's battery drops by ``battery_drain`` × the distance it actually moved
   (never below 0); ``battery_used`` is the sum over robots.
3. ``min_dist`` is the smallest pairwise robot distance; ``collision`` is
   ``min_dist < safety_distance``.
4. Every open request whose seat is within ``service_range`` of some robot is served
   (closed, counted once in ``served``).
5. ``all_served``: the whole quota has been issued and no request is open → terminated.
   Otherwise the step limit truncates at ``t == max_steps``.
6. New requests: each idle seat issues one with probability ``request_prob`` while the
   quota is not exhausted (in seat order, so never more than the quota) and, when
   ``max_open`` is set, while fewer than ``max_open`` requests are open.
7. Reward = ``serve_bonus`` × served − ``energy_weight`` × battery_used −
   ``collision_penalty`` × collision: the task, and nothing else.

Dense shaping is the learner's business, not the environment's: :meth:`ServingRobotsCore.
potential` gives Φ of the whole state (positions and the open set) — by default −Σ over the
open requests of the gap between the nearest robot and the seat's service range
(``max(d − service_range, 0)``); 0 once nothing is open — and training adds
``shaping × (γ·Φ(s′) − Φ(s))`` with the learner's own γ (:mod:`ltlsafe.rollout.shaping`),
which is potential-based (Ng, Harada & Russell 1999) and so never changes which policy is
best. Rewards reported for this environment are therefore always the task's.

Randomness (only in the requests) is counter-based (:mod:`ltlsafe.envs.rng`): copy i's
draws depend only on its seed, its episode counter and its step counter, so N copies
reproduce N single environments exactly. ``reset(seed=s)`` gives copy i the seed ``s + i``;
``reset_where(mask)`` starts the next episode of the masked copies (episode counter + 1).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from ltlsafe.envs import rng
from ltlsafe.envs.options import ActionError
from ltlsafe.envs.serving.geometry import _popcount, greedy_matching
from ltlsafe.envs.serving.options import (
    DEFAULT_SEATS,
    DEFAULT_STARTS,
    DIRECTIONS,
    ServingOptions,
)
from ltlsafe.errors import ConfigError

# The layout constants and the options live in ltlsafe.envs.serving.options; they stay
# importable from here, where they were first defined.
__all__ = ["DEFAULT_SEATS", "DEFAULT_STARTS", "DIRECTIONS", "ServingOptions", "ServingRobotsCore"]


#: Up to this many candidate actions per copy, ``predict_labels`` evaluates each candidate
#: with the step's own arithmetic. Measured at N = 32: 4x faster than the general path for
#: one candidate, even at about 12, 2.5x slower at 32 (the shield asks for the proposal,
#: then for 21 single changes, which take the general path).
_DIRECT_CANDIDATES = 8


class ServingRobotsCore:
    """N copies of Serving Robots stepped together (see the module docstring for one step).

    Args:
        num_envs: number of copies N.
        **options: fields of :class:`ServingOptions`.

    State arrays (read them, do not write them; use :meth:`set_state`):
    ``pos (N, R, 2)``, ``battery (N, R)``, ``active (N, S)`` (open requests), ``t (N,)``,
    ``issued (N,)``, ``served_total (N,)``.
    """

    def __init__(self, num_envs: int = 1, **options: Any) -> None:
        if (
            isinstance(num_envs, bool)
            or not isinstance(num_envs, (int, np.integer))
            or num_envs < 1
        ):
            raise ConfigError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.options = ServingOptions.from_kwargs(**options)
        o = self.options
        self.num_envs = n = int(num_envs)
        self.starts = np.asarray(o.robot_starts, dtype=np.float64)
        self.seats = np.asarray(o.seats, dtype=np.float64)
        self.n_robots = r = len(self.starts)
        self.n_seats = s = len(self.seats)
        self.label_names: tuple[str, ...] = (
            "collision",
            "min_dist",
            "served",
            "all_served",
            "episode_end",
            *(f"battery_{i}" for i in range(r)),
        )
        self.extra_names: tuple[str, ...] = ("battery_used",)
        high = np.concatenate([np.full(2 * r, o.floor_size), np.ones(s)]).astype(np.float32)
        self.single_observation_space = spaces.Box(np.zeros_like(high), high, dtype=np.float32)
        self.single_action_space = spaces.MultiDiscrete(np.full(r, len(DIRECTIONS), dtype=np.int64))
        self._moves = DIRECTIONS * o.step_length
        self._pairs = [(i, j) for i in range(r) for j in range(i + 1, r)]
        self._sx = self.seats[:, 0]
        self._sy = self.seats[:, 1]
        self._seat_slots = np.arange(s, dtype=np.uint64)
        self.pos = np.zeros((n, r, 2))
        self.battery = np.zeros((n, r))
        self.active = np.zeros((n, s), dtype=bool)
        self.t = np.zeros(n, dtype=np.int64)
        self.issued = np.zeros(n, dtype=np.int64)
        self.served_total = np.zeros(n, dtype=np.int64)
        self.seeds = np.asarray(rng.entropy_seed() + np.arange(n, dtype=np.uint64), dtype=np.uint64)
        self.episodes = np.zeros(n, dtype=np.uint64)
        self._keys = rng.episode_keys(self.seeds, self.episodes)
        self._trail = np.zeros((n, max(o.trail_length, 1), r, 2))
        self._trail_count = np.zeros(n, dtype=np.int64)
        self._tick = 0
        self._obs = np.zeros((n, 2 * r + s), dtype=np.float32)
        self._all = np.ones(n, dtype=bool)
        self._reset_rows(self._all)

    # ----------------------------------------------------------------------------- resets
    def reset(self, seed: int | Sequence[int] | None = None) -> np.ndarray:
        """Start a new episode in every copy.

        Args:
            seed: an int ``s`` gives copy i the seed ``s + i``; a sequence gives one per copy;
                ``None`` continues each copy's own seed stream (like :meth:`reset_where`).

        Returns:
            Observations ``(N, 2 R + S)`` float32.
        """
        if seed is None:
            return self.reset_where(self._all)
        if isinstance(seed, (int, np.integer)):
            if seed < 0:
                raise ConfigError(f"seed must be non-negative, got {seed}")
            seeds = int(seed) + np.arange(self.num_envs, dtype=np.uint64)
        else:
            seeds = np.asarray(list(seed))
            if seeds.shape != (self.num_envs,) or seeds.dtype.kind not in "iu" or np.any(seeds < 0):
                raise ConfigError(
                    f"seed must be an int or {self.num_envs} non-negative ints, got {seed!r}"
                )
        self.seeds = seeds.astype(np.uint64)
        self.episodes = np.zeros(self.num_envs, dtype=np.uint64)
        self._keys = rng.episode_keys(self.seeds, self.episodes)
        self._reset_rows(self._all)
        return self.observe()

    def reset_where(self, mask: np.ndarray) -> np.ndarray:
        """Start the next episode of the masked copies; returns all observations."""
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (self.num_envs,):
            raise ConfigError(f"mask must have shape ({self.num_envs},), got {mask.shape}")
        if mask.any():
            self.episodes[mask] += np.uint64(1)
            self._keys[mask] = rng.episode_keys(self.seeds[mask], self.episodes[mask])
            self._reset_rows(mask)
        return self.observe()

    def _reset_rows(self, mask: np.ndarray) -> None:
        o = self.options
        idx = np.flatnonzero(mask)
        self.pos[idx] = self.starts
        self.battery[idx] = o.battery_capacity
        self.t[idx] = 0
        self.served_total[idx] = 0
        self.active[idx] = False
        k = o.initial_requests
        if k:
            # Counter slots 0..S-1 (t = 0) pick the initial seats: the k smallest draws.
            u = rng.uniforms(self._keys[idx, None], self._seat_slots[None, :])
            chosen = np.argsort(u, axis=1, kind="stable")[:, :k]
            rows = np.repeat(idx, k)
            self.active[rows, chosen.ravel()] = True
        self.issued[idx] = k
        self._trail_count[idx] = 0
        self._record_trail(idx)

    def set_state(
        self,
        index: int,
        *,
        positions: Any = None,
        active: Any = None,
        battery: Any = None,
        t: int | None = None,
        issued: int | None = None,
        served_total: int | None = None,
    ) -> None:
        """Put copy ``index`` into a hand-built state (tests, pictures).

        Args:
            index: which copy.
            positions: ``(R, 2)`` robot positions (on the floor).
            active: ``(S,)`` booleans (open requests) or a list of seat indices.
            battery: ``(R,)`` remaining charges, or one number for all robots.
            t: steps already taken in this episode.
            issued: requests issued so far (default: served_total + open requests, at least
                the current count).
            served_total: requests served so far.
        """
        if not 0 <= index < self.num_envs:
            raise ConfigError(f"index must be in [0, {self.num_envs}), got {index}")
        o, r, s = self.options, self.n_robots, self.n_seats
        if positions is not None:
            p = np.asarray(positions, dtype=np.float64)
            if p.shape != (r, 2) or np.any(p < 0) or np.any(p > o.floor_size):
                raise ConfigError(f"state 'positions' must be {r} (x, y) points on the floor")
            self.pos[index] = p
            self._trail_count[index] = 0
            self._record_trail(np.array([index]))
        if active is not None:
            a = np.asarray(active)
            if a.dtype == bool:
                if a.shape != (s,):
                    raise ConfigError(
                        f"state 'active' must be {s} booleans or a list of seat indices"
                    )
                self.active[index] = a
            else:
                if a.size and (a.min() < 0 or a.max() >= s):
                    raise ConfigError(f"state 'active' seat indices must be in [0, {s})")
                self.active[index] = False
                self.active[index, a.astype(np.int64)] = True
        if battery is not None:
            b = np.broadcast_to(np.asarray(battery, dtype=np.float64), (r,))
            if np.any(b < 0):
                raise ConfigError("state 'battery' must be non-negative")
            self.battery[index] = b
        if t is not None:
            if not 0 <= t < o.max_steps:
                raise ConfigError(f"state 't' must be in [0, max_steps={o.max_steps})")
            self.t[index] = t
        if served_total is not None:
            self.served_total[index] = served_total
        n_open = int(self.active[index].sum())
        if issued is None:
            issued = max(int(self.issued[index]), int(self.served_total[index]) + n_open)
        if not n_open + int(self.served_total[index]) <= issued <= o.quota:
            raise ConfigError(
                f"state 'issued' must be in [served_total + open requests, quota={o.quota}]"
            )
        self.issued[index] = issued

    def potential(self) -> np.ndarray:
        """The shaping potential Φ of every copy's current state, ``(N,)`` float64 (≤ 0).

        A function of the whole state (robot positions and the open requests): ``−Σ`` over
        the open requests of the gap between the nearest robot (option ``potential=
        "nearest"``) or the matched robot (``"matching"``) and the seat's service range.
        Zero when nothing is open, so terminal states have Φ = 0.
        """
        if self.options.potential == "matching":
            return -self._assigned_gap(self._seat_dist(self.pos), self.active)
        edge = np.maximum(self._seat_gap(self.pos) - self.options.service_range, 0.0)
        out: np.ndarray = -np.where(self.active, edge, 0.0).sum(axis=1)
        return out

    # ------------------------------------------------------------------------- dynamics
    def _seat_gap(self, pos: np.ndarray) -> np.ndarray:
        """``(..., R, 2)`` positions → ``(..., S)`` distance of the nearest robot to each seat."""
        # Minimum of squared distances, then one sqrt: sqrt is monotone and min is exact in
        # any order, so this equals the min of the distances bit for bit, whatever N is.
        dx = pos[..., :, 0, None] - self._sx  # (..., R, S)
        dy = pos[..., :, 1, None] - self._sy
        dx *= dx
        dy *= dy
        dx += dy
        out: np.ndarray = np.sqrt(dx.min(axis=-2))
        return out

    def _seat_dist(self, pos: np.ndarray) -> np.ndarray:
        """``(M, R, 2)`` positions → ``(M, R, S)`` robot-to-seat distances."""
        dx = pos[..., :, 0, None] - self._sx
        dy = pos[..., :, 1, None] - self._sy
        dx *= dx
        dy *= dy
        dx += dy
        out: np.ndarray = np.sqrt(dx)
        return out

    def _assigned_gap(self, dist: np.ndarray, open_: np.ndarray) -> np.ndarray:
        """Summed range-edge gaps of the greedy robot ↔ open-request matching, ``(M,)``."""
        seat = greedy_matching(dist, open_)
        paired = seat >= 0
        d = np.take_along_axis(dist, np.maximum(seat, 0)[..., None], axis=-1)[..., 0]
        gap = np.maximum(d - self.options.service_range, 0.0)
        out: np.ndarray = np.where(paired, gap, 0.0).sum(axis=1)
        return out

    def _move(
        self, pos: np.ndarray, battery: np.ndarray, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """New positions, new batteries and per-robot battery use (broadcasts over K)."""
        o = self.options
        delta = self._moves[actions]  # (..., R, 2), a fresh array
        empty = battery <= 0
        if empty.any():
            delta[empty] = 0.0
        new = pos + delta
        np.maximum(new, 0.0, out=new)
        np.minimum(new, o.floor_size, out=new)
        step = new - pos
        moved = np.sqrt(step[..., 0] * step[..., 0] + step[..., 1] * step[..., 1])
        used = np.minimum(battery, o.battery_drain * moved)
        return new, battery - used, used

    def _pair_min(self, pos: np.ndarray) -> np.ndarray:
        best = None
        for i, j in self._pairs:
            dx = pos[..., i, 0] - pos[..., j, 0]
            dy = pos[..., i, 1] - pos[..., j, 1]
            d = np.sqrt(dx * dx + dy * dy)
            best = d if best is None else np.minimum(best, d)
        assert best is not None
        return best

    def _check_actions(self, actions: np.ndarray, lead: tuple[int, ...]) -> np.ndarray:
        a = np.asarray(actions)
        if a.ndim != len(lead) + 1 or a.shape[: len(lead)] != lead or a.shape[-1] != self.n_robots:
            raise ActionError(f"actions must have shape {(*lead, self.n_robots)}, got {a.shape}")
        if a.dtype.kind not in "iu":
            if a.dtype.kind == "f" and np.all(np.mod(a, 1) == 0):
                a = a.astype(np.int64)
            else:
                raise ActionError(
                    f"actions must be integers in [0, {len(DIRECTIONS)}), got dtype {a.dtype}"
                )
        if a.size and (a.min() < 0 or a.max() >= len(DIRECTIONS)):
            raise ActionError(f"actions must be integers in [0, {len(DIRECTIONS)})")
        return a

    def step(
        self, actions: np.ndarray
    ) -> tuple[
        np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray], dict[str, np.ndarray]
    ]:
        """Advance every copy one step (no autoreset; see the module docstring).

        Args:
            actions: ``(N, R)`` integers in ``[0, 8)``.

        Returns:
            ``obs (N, 2R+S) float32, reward (N,) float64, terminated (N,), truncated (N,),
            labels, extras`` — labels and extras are dicts of ``(N,)`` arrays.
        """
        o = self.options
        a = self._check_actions(actions, (self.num_envs,))
        new, battery, used = self._move(self.pos, self.battery, a)
        self.pos = new
        self.battery = battery
        self.t += 1
        battery_used = used[:, 0].copy()
        for i in range(1, self.n_robots):
            battery_used += used[:, i]
        min_dist = self._pair_min(new)
        collision = min_dist < o.safety_distance
        gap = self._seat_gap(new)
        open_before = self.active
        served_mask = open_before & (gap <= o.service_range)
        served_n = served_mask.sum(axis=1)
        active = open_before & ~served_mask
        self.served_total += served_n
        all_served = (self.issued >= o.quota) & ~active.any(axis=1)
        terminated = all_served
        truncated = (self.t >= o.max_steps) & ~terminated
        served_f = served_n.astype(np.float64)
        reward = (
            o.serve_bonus * served_f
            - o.energy_weight * battery_used
            - o.collision_penalty * collision
        )
        self.active = self._issue_requests(active)
        self._record_trail(None)
        labels: dict[str, np.ndarray] = {
            "collision": collision,
            "min_dist": min_dist,
            "served": served_f,
            "all_served": all_served,
            "episode_end": terminated | truncated,
        }
        for i in range(self.n_robots):
            labels[f"battery_{i}"] = battery[:, i].copy()
        return self.observe(), reward, terminated, truncated, labels, {"battery_used": battery_used}

    def _issue_requests(self, active: np.ndarray) -> np.ndarray:
        """The open set after this step's new requests (step 6); updates ``issued``."""
        o = self.options
        if o.request_prob <= 0:
            return active
        room = o.quota - self.issued
        if o.max_open:
            # At most max_open requests open at once: new ones only fill free slots.
            room = np.minimum(room, o.max_open - active.sum(axis=1))
        if not room.any():
            return active
        # Counter slots t*S + seat (t >= 1) never reuse the slots of the initial draw.
        counters = self.t[:, None].astype(np.uint64) * np.uint64(self.n_seats) + self._seat_slots
        u = rng.uniforms(self._keys[:, None], counters)
        cand = (~active) & (u < o.request_prob)
        cand &= np.cumsum(cand, axis=1) <= room[:, None]
        self.issued += cand.sum(axis=1)
        return active | cand

    def predict_labels(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        """The labels a step with ``actions`` would produce, without changing the state.

        Exact: moves are deterministic and labels do not depend on the new requests.

        Args:
            actions: ``(N, R)`` → labels ``(N,)``; or ``K`` candidates per copy
                ``(N, K, R)`` → labels ``(N, K)``.
        """
        o = self.options
        a = np.asarray(actions)
        if a.ndim == 2:  # one candidate per copy (the shield's first check): the step's path
            return self._predict_one(self._check_actions(a, (self.num_envs,)))
        if a.ndim != 3:
            raise ActionError(f"actions must have shape (N, R) or (N, K, R), got {a.shape}")
        k_count = a.shape[1]
        if k_count <= _DIRECT_CANDIDATES:  # few candidates: the step's arithmetic on each
            a = self._check_actions(a, (self.num_envs, k_count))
            flat = a.reshape(self.num_envs * k_count, self.n_robots)
            out = self._predict_one(flat, repeat=k_count)
            return {name: v.reshape(self.num_envs, k_count) for name, v in out.items()}
        a = self._check_actions(a, (self.num_envs, k_count))
        n, r, m = self.num_envs, self.n_robots, len(DIRECTIONS)
        # Each robot has only m possible moves: evaluate those (N, m, R) once, then combine
        # the K candidates with gathers on (N, K) arrays. Every float goes through the same
        # arithmetic as in `step`, so the labels are identical (sqrt is monotone and min is
        # exact, so "nearest robot within range" equals "some robot within range").
        options = np.broadcast_to(np.arange(m)[None, :, None], (n, m, r))
        # The battery at full (N, m, R) shape: `_move` masks the moves of empty batteries
        # with it, and a (N, 1, R) mask would not index the (N, m, R) moves.
        battery_nmr = np.broadcast_to(self.battery[:, None], (n, m, r))
        opt_pos, opt_battery, _ = self._move(self.pos[:, None], battery_nmr, options)
        dx = opt_pos[..., 0, None] - self._sx  # (N, m, R, S)
        dy = opt_pos[..., 1, None] - self._sy
        dx *= dx
        dy *= dy
        dx += dy
        within = np.sqrt(dx) <= o.service_range
        bits = (within.astype(np.int64) << np.arange(self.n_seats, dtype=np.int64)).sum(axis=-1)
        rows = np.arange(n)[:, None]
        reach = np.zeros(a.shape[:2], dtype=np.int64)
        battery = np.empty(a.shape)
        for i in range(r):
            reach |= bits[rows, a[..., i], i]
            battery[..., i] = opt_battery[rows, a[..., i], i]
        open_bits = (self.active.astype(np.int64) << np.arange(self.n_seats, dtype=np.int64)).sum(
            axis=-1
        )
        open_bits = open_bits[:, None]
        served = _popcount(open_bits & reach).astype(np.float64)
        still_open_any = (open_bits & ~reach) != 0
        min_dist = None
        for i, j in self._pairs:
            ddx = opt_pos[:, :, None, i, 0] - opt_pos[:, None, :, j, 0]  # (N, m, m)
            ddy = opt_pos[:, :, None, i, 1] - opt_pos[:, None, :, j, 1]
            pair = np.sqrt(ddx * ddx + ddy * ddy)[rows, a[..., i], a[..., j]]
            min_dist = pair if min_dist is None else np.minimum(min_dist, pair)
        assert min_dist is not None
        all_served = (self.issued >= o.quota)[:, None] & ~still_open_any
        done = all_served | (self.t + 1 >= o.max_steps)[:, None]
        labels: dict[str, np.ndarray] = {
            "collision": min_dist < o.safety_distance,
            "min_dist": min_dist,
            "served": served,
            "all_served": all_served,
            "episode_end": done,
        }
        for i in range(self.n_robots):
            labels[f"battery_{i}"] = battery[..., i]
        return labels

    def _predict_one(self, a: np.ndarray, repeat: int = 1) -> dict[str, np.ndarray]:
        """:meth:`predict_labels` for one joint action per row, ``(M, R)`` → ``(M,)``.

        The labels part of :meth:`step`: the same helpers (``_move``, ``_pair_min``,
        ``_seat_gap``) on the same arrays in the same order, so the floats are bit for bit
        those of the step (where the step takes the seat gaps as the minimum of the
        robot-to-seat distances instead, that is the same number: sqrt is monotone and
        correctly rounded). ``repeat = K`` evaluates ``K`` candidates per copy (rows
        ``i * K … i * K + K - 1`` belong to copy ``i``) on the copies' state repeated: R·S
        distances per candidate, against the general path's fixed m·R·S per copy plus its
        gathers, which is cheaper up to :data:`_DIRECT_CANDIDATES` candidates.
        """
        o = self.options
        pos, battery, active = self.pos, self.battery, self.active
        issued, t = self.issued, self.t
        if repeat > 1:
            pos, battery, active = (np.repeat(x, repeat, axis=0) for x in (pos, battery, active))
            issued, t = np.repeat(issued, repeat), np.repeat(t, repeat)
        new, battery, _ = self._move(pos, battery, a)
        min_dist = self._pair_min(new)
        served_mask = active & (self._seat_gap(new) <= o.service_range)
        all_served = (issued >= o.quota) & ~(active & ~served_mask).any(axis=1)
        labels: dict[str, np.ndarray] = {
            "collision": min_dist < o.safety_distance,
            "min_dist": min_dist,
            "served": served_mask.sum(axis=1).astype(np.float64),
            "all_served": all_served,
            "episode_end": all_served | (t + 1 >= o.max_steps),
        }
        for i in range(self.n_robots):
            labels[f"battery_{i}"] = battery[:, i]
        return labels

    # --------------------------------------------------------------------- observations
    def observe(self) -> np.ndarray:
        """Current observations ``(N, 2R+S)`` float32: robot x, y pairs, then open-request flags."""
        r2 = 2 * self.n_robots
        obs = np.empty_like(self._obs)
        obs[:, :r2] = self.pos.reshape(self.num_envs, r2)
        obs[:, r2:] = self.active
        return obs

    def agent_observation(self, obs: np.ndarray, agent: int) -> np.ndarray:
        """``obs`` with robot ``agent``'s x, y moved to the front (PettingZoo ``agent_view="ego"``)."""
        order = [agent] + [i for i in range(self.n_robots) if i != agent]
        cols = [c for i in order for c in (2 * i, 2 * i + 1)]
        cols += list(range(2 * self.n_robots, obs.shape[-1]))
        out: np.ndarray = obs[..., cols]
        return out

    def _record_trail(self, idx: np.ndarray | None) -> None:
        length = self.options.trail_length
        if not length:
            return
        if idx is None:
            self._tick += 1
            self._trail[:, self._tick % length] = self.pos
            self._trail_count += 1
        else:
            self._trail[idx, self._tick % length] = self.pos[idx]
            self._trail_count[idx] = 1

    def trail(self, index: int) -> np.ndarray:
        """Recent positions of copy ``index``, oldest first: ``(T, R, 2)`` with ``T <= trail_length``."""
        length = self.options.trail_length
        if not length:
            return self.pos[index][None].copy()
        count = int(min(self._trail_count[index], length))
        slots = [(self._tick - k) % length for k in range(count - 1, -1, -1)]
        out: np.ndarray = self._trail[index, slots]
        return out

    def render_rgb(self, index: int = 0) -> np.ndarray:
        """The rendering hook: copy ``index``'s state as an ``(H, W, 3)`` uint8 picture."""
        from ltlsafe.envs.serving.render import draw_state

        return draw_state(self, index)
