"""The Nuclear Plant Robot's exact transition model (the one source of its dynamics).

Six rooms in a 2 x 3 grid (the default ``layout``; the ``hub`` layout, room 4 as the hub
of a plus, is in :mod:`ltlsafe.envs.nuclear.layout`); room 4 (bottom left) has high
radiation::

    +-----+-----+-----+
    |  1  |  2  |  3  |
    +-----+-----+-----+
    | 4 ☢ |  5  |  6  |
    +-----+-----+-----+

Two robots patrol; each picks one of five actions per step (``0`` stay, ``1`` up, ``2`` down,
``3`` left, ``4`` right). A move into a wall leaves the robot where it is (like staying); a
move through a door fails with probability ``move_failure_prob`` (the robot stays). Entering
a room is one visit to it (by that robot); with ``count_start_visits`` the start rooms count
as one visit each. The task is complete when every room has ``visit_target`` visits (both
robots' visits count); that transition pays ``completion_reward`` and the episode ends.

A state is a tuple of ten ints (``STATE_FIELDS``): the two robots' rooms (1..6), the visit
count of rooms 1..6 (capped at ``visit_target``: more visits change nothing), and each robot's
number of entries into room 4 (capped at ``room4_limit + 1``: enough to decide ``exceed``).
The step counter is *not* part of the state: the model is the time-unbounded chain, and the
step limit only truncates sampled episodes. Completed states are absorbing: every action
loops back with probability 1, reward 0, zero extras and ``done`` False.

:class:`NuclearPlantModel` offers the scalar API (``successors`` on one tuple) for clarity
and a batched API on ``(B, 10)`` int8 arrays for speed (``successors_batch`` per joint
action, ``successors_under_policy`` for a policy's action distribution, ``encode`` /
``decode`` to flat indices); :meth:`NuclearPlantModel.apply` is the one function that both
the enumeration and the sampled core step through.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from ltlsafe.envs.nuclear.layout import LAYOUTS, Layout
from ltlsafe.envs.options import (
    ActionError,
    EnvOptions,
    check_choice,
    check_int_range,
    check_non_negative,
    check_probability,
)
from ltlsafe.errors import ConfigError

N_ROBOTS = 2
N_ROOMS = 6
RADIATION_ROOM = 4
ACTION_NAMES = ("stay", "up", "down", "left", "right")
N_ACTIONS = len(ACTION_NAMES)
#: Room numbers of the default layout as drawn in the module docstring (row 0 is the top
#: row); the other layouts are in :mod:`ltlsafe.envs.nuclear.layout`.
GRID = LAYOUTS["grid"].cells
STATE_FIELDS = (
    "room_0",
    "room_1",
    *(f"visits_{r}" for r in range(1, N_ROOMS + 1)),
    "room4_visits_0",
    "room4_visits_1",
)
STATE_DIM = len(STATE_FIELDS)
LABEL_NAMES = ("in_room4", "exceed", "done", "visits_complete")
EXTRA_NAMES = ("battery_used", "radiation")
#: Observation: one-hot room of robot 0 (6), of robot 1 (6), visits of rooms 1..6 (6),
#: room-4 entries of robot 0 and robot 1 (2).
OBS_DIM = 2 * N_ROOMS + N_ROOMS + N_ROBOTS
_VISITS = slice(2, 2 + N_ROOMS)
_R4 = slice(2 + N_ROOMS, 2 + N_ROOMS + N_ROBOTS)


#: The default layout's move table, ``NEXT_ROOM[room, action]`` (row 0 unused); a model's
#: own table (its ``layout`` option) is ``model.next_room``.
NEXT_ROOM = LAYOUTS["grid"].next_room_table()
#: dtype of state arrays: every field is a small count (options cap them at 51), and int8
#: arrays make the batched transition memory-light (the cost at 10^5..10^6 rows).
STATE_DTYPE = np.int8
_ROOM_IDS = np.arange(1, N_ROOMS + 1, dtype=STATE_DTYPE)


@dataclasses.dataclass(frozen=True)
class NuclearPlantOptions(EnvOptions):
    """Every constant of the Nuclear Plant Robot environment (defaults in docs/nuclear.md).

    Attributes:
        move_failure_prob: probability that a move through a door fails (the robot stays).
        visit_target: visits every room needs for the task to be complete (paper: three).
        room4_limit: ``exceed`` holds once *both* robots have each entered room 4 more than
            this many times (paper: twice).
        start_rooms: start rooms of robot 0 and robot 1; ``None`` draws each robot's start
            room uniformly from the six rooms.
        count_start_visits: whether a robot's start room counts as one visit (and as a room-4
            entry when it is room 4).
        completion_reward: reward of the transition that completes the task (the episode
            then terminates).
        radiation_penalty: reward subtracted per robot in room 4 after each step.
        move_battery: battery units one successful move between rooms uses (reported as
            the extra ``battery_used``; failed moves, stays and wall bumps use none).
        battery_penalty: reward subtracted per battery unit used (a move costs 0.1 reward
            by default).
        max_steps: step limit of sampled episodes (truncation); not part of the model.
        layout: where the rooms are and which share a door (:data:`LAYOUTS`): ``grid``, the
            paper's 2 x 3 plant, or ``hub``, room 4 as the hub every trip between the other
            rooms' wings crosses (:mod:`ltlsafe.envs.nuclear.layout`).
    """

    move_failure_prob: float = 0.1
    visit_target: int = 3
    room4_limit: int = 2
    start_rooms: tuple[int, int] | None = (1, 3)
    count_start_visits: bool = True
    completion_reward: float = 100.0
    radiation_penalty: float = 0.04
    move_battery: float = 1.0
    battery_penalty: float = 0.1
    max_steps: int = 200
    layout: str = "grid"

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first impossible option."""
        check_choice(self, "layout", tuple(LAYOUTS))
        check_probability(self, "move_failure_prob")
        check_int_range(self, "visit_target", 1, 50)
        check_int_range(self, "room4_limit", 0, 50)
        check_int_range(self, "max_steps", 1)
        for name in ("completion_reward", "radiation_penalty", "move_battery", "battery_penalty"):
            check_non_negative(self, name)
            if math.isinf(float(getattr(self, name))):
                raise ConfigError(f"option {name!r} must be finite, got {getattr(self, name)!r}")
        if not isinstance(self.count_start_visits, bool):
            raise ConfigError(
                f"option 'count_start_visits' must be true or false, got {self.count_start_visits!r}"
            )
        s = self.start_rooms
        if s is not None and (
            not isinstance(s, tuple)
            or len(s) != N_ROBOTS
            or not all(_is_int(r) and 1 <= r <= N_ROOMS for r in s)
        ):
            raise ConfigError(
                f"option 'start_rooms' must be None or two room numbers in 1..{N_ROOMS}, got {s!r}"
            )


def _is_int(v: object) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


class Successors(NamedTuple):
    """Every outcome of a batch of (state, joint action) pairs.

    Outcome ``k`` (``K = 4``) is: ``0`` both moves succeed, ``1`` robot 0 succeeds and
    robot 1 fails, ``2`` robot 0 fails and robot 1 succeeds, ``3`` both fail. An action that
    does not move a robot (stay, wall) "succeeds" with probability 1, so its failure outcomes
    have probability 0: zero-probability entries are padding, and the positive entries of
    one row have pairwise distinct next states.
    """

    probs: np.ndarray  # (B, K) float64, rows sum to 1
    next_states: np.ndarray  # (B, K, STATE_DIM) STATE_DTYPE (int8)
    rewards: np.ndarray  # (B, K) float64
    labels: dict[str, np.ndarray]  # name -> (B, K) bool
    extras: dict[str, np.ndarray]  # name -> (B, K) float64


# success pattern of each outcome k: (robot 0 succeeds, robot 1 succeeds)
_OUTCOMES = np.array([[True, True], [True, False], [False, True], [False, False]])
N_OUTCOMES = len(_OUTCOMES)


class NuclearPlantModel:
    """Exact, enumerable transition model of the Nuclear Plant Robot environment.

    Args:
        options: validated options; or pass option keywords instead.
        **kwargs: option names and values (see :class:`NuclearPlantOptions`).
    """

    def __init__(self, options: NuclearPlantOptions | None = None, **kwargs: Any) -> None:
        if options is not None and kwargs:
            raise ConfigError("pass either an options object or option keywords, not both")
        self.options = options if options is not None else NuclearPlantOptions.from_kwargs(**kwargs)
        o = self.options
        self.state_fields = STATE_FIELDS
        self.label_names = LABEL_NAMES
        self.extra_names = EXTRA_NAMES
        #: Every joint action ``(a0, a1)``, robot 0's action varying slowest.
        self.actions: list[tuple[int, int]] = [
            (a0, a1) for a0 in range(N_ACTIONS) for a1 in range(N_ACTIONS)
        ]
        self._r4_cap = o.room4_limit + 1
        #: The layout and its move table ``next_room[room, action]`` (row 0 unused).
        self.layout: Layout = LAYOUTS[o.layout]
        self.next_room = self.layout.next_room_table()
        # indexed by room * N_ACTIONS + action
        self._next_flat = self.next_room.reshape(-1).astype(STATE_DTYPE)
        # Mixed radix of each state field (the last field varies fastest in the index).
        self.radices = np.array(
            [N_ROOMS, N_ROOMS] + [o.visit_target + 1] * N_ROOMS + [self._r4_cap + 1] * N_ROBOTS,
            dtype=np.int64,
        )
        self._offsets = np.array([1, 1] + [0] * (STATE_DIM - 2), dtype=np.int64)
        mult = np.ones(STATE_DIM, dtype=np.int64)
        for i in range(STATE_DIM - 2, -1, -1):
            mult[i] = mult[i + 1] * self.radices[i + 1]
        self._mult = mult
        self._base = int(self._offsets @ mult)
        #: Size of the index space of :meth:`encode` (not the reachable count).
        self.n_index = int(mult[0] * self.radices[0])
        self.obs_low = np.zeros(OBS_DIM, dtype=np.float32)
        self.obs_high = np.array(
            [1.0] * (2 * N_ROOMS) + [o.visit_target] * N_ROOMS + [self._r4_cap] * N_ROBOTS,
            dtype=np.float32,
        )

    # ----------------------------------------------------------------- initial states
    def initial_batch(self) -> tuple[np.ndarray, np.ndarray]:
        """Initial distribution as arrays: ``(probs (M,), states (M, STATE_DIM))``."""
        o = self.options
        if o.start_rooms is None:
            pairs = [(r0, r1) for r0 in range(1, N_ROOMS + 1) for r1 in range(1, N_ROOMS + 1)]
        else:
            pairs = [o.start_rooms]
        states = np.zeros((len(pairs), STATE_DIM), dtype=STATE_DTYPE)
        states[:, :2] = np.array(pairs, dtype=STATE_DTYPE)
        if o.count_start_visits:
            rows = np.arange(len(pairs))
            for robot in range(N_ROBOTS):
                room = states[:, robot]
                states[rows, 1 + room] += 1  # visits_r lives at column 1 + r
                states[:, _R4.start + robot] += room == RADIATION_ROOM
            states[:, _VISITS] = np.minimum(states[:, _VISITS], o.visit_target)
            states[:, _R4] = np.minimum(states[:, _R4], self._r4_cap)
        probs = np.full(len(pairs), 1.0 / len(pairs))
        return probs, states

    def initial_states(self) -> list[tuple[float, tuple[int, ...]]]:
        """The initial distribution: ``[(probability, state), ...]``."""
        probs, states = self.initial_batch()
        return [(float(p), _as_tuple(s)) for p, s in zip(probs, states)]

    # ------------------------------------------------------------------- dynamics
    def is_terminal_batch(self, states: np.ndarray) -> np.ndarray:
        """``(B,)`` bool: the task is complete (every room has ``visit_target`` visits)."""
        return np.asarray((states[..., _VISITS] >= self.options.visit_target).all(axis=-1))

    def is_terminal(self, state: Sequence[int]) -> bool:
        """Whether ``state`` is complete (absorbing; the sampled episode terminated there)."""
        return bool(self.is_terminal_batch(np.asarray(state, dtype=STATE_DTYPE)[None])[0])

    def success_probs(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """``(B, 2)`` probability that each robot's action has its intended effect.

        ``1 - move_failure_prob`` for a move through a door, 1 for stay, a wall or any action
        in a completed (absorbing) state.
        """
        moves = self.next_room[states[:, :2], actions] != states[:, :2]
        moves &= ~self.is_terminal_batch(states)[:, None]
        return np.where(moves, 1.0 - float(self.options.move_failure_prob), 1.0)

    def apply(
        self, states: np.ndarray, actions: np.ndarray, success: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray], dict[str, np.ndarray]]:
        """One deterministic transition per row given which robots' moves succeed.

        Args:
            states: ``(B, STATE_DIM)`` of ``STATE_DTYPE`` (int8).
            actions: ``(B, 2)`` ints in ``0..4`` (validated by the caller).
            success: ``(B, 2)`` bool, whether each robot's move succeeds.

        Returns:
            ``(next_states, rewards, labels, extras)`` with ``(B,)`` rewards, labels and extras.
        """
        o = self.options
        terminal = self.is_terminal_batch(states)
        rooms = states[:, :2]
        go = success & ~terminal[:, None]
        new_rooms = np.where(go, self._next_flat[rooms * N_ACTIONS + actions], rooms)
        moved = new_rooms != rooms
        # Visit increments as one-hot rows rather than a scatter-add: both robots may
        # enter the same room in one step, and this counts both.
        entered = (new_rooms[:, :, None] == _ROOM_IDS) & moved[:, :, None]  # (B, 2, 6)
        nxt = np.empty_like(states)
        nxt[:, :2] = new_rooms
        np.minimum(
            states[:, _VISITS] + entered[:, 0] + entered[:, 1], o.visit_target, out=nxt[:, _VISITS]
        )
        np.minimum(
            states[:, _R4] + entered[:, :, RADIATION_ROOM - 1], self._r4_cap, out=nxt[:, _R4]
        )
        # Two robots: column operations beat reductions over a length-2 axis.
        in4_0 = new_rooms[:, 0] == RADIATION_ROOM
        in4_1 = new_rooms[:, 1] == RADIATION_ROOM
        complete = self.is_terminal_batch(nxt)
        done = complete & ~terminal
        battery = (moved[:, 0].astype(np.float64) + moved[:, 1]) * float(o.move_battery)
        radiation = (in4_0.astype(np.float64) + in4_1) * ~terminal
        reward = (
            float(o.completion_reward) * done
            - float(o.battery_penalty) * battery
            - float(o.radiation_penalty) * radiation
        )
        limit = o.room4_limit
        labels = {
            "in_room4": in4_0 | in4_1,
            "exceed": (nxt[:, _R4.start] > limit) & (nxt[:, _R4.start + 1] > limit),
            "done": done,
            "visits_complete": complete,
        }
        extras = {"battery_used": battery, "radiation": radiation}
        return nxt, reward, labels, extras

    def successors_batch(self, states: np.ndarray, actions: np.ndarray) -> Successors:
        """All outcomes of each (state, joint action) row; see :class:`Successors`.

        Args:
            states: ``(B, STATE_DIM)`` ints (e.g. from :meth:`decode`).
            actions: ``(B, 2)`` ints in ``0..4``.
        """
        states = np.asarray(states, dtype=STATE_DTYPE)
        actions = check_actions(actions, states.shape[0])
        b = states.shape[0]
        ps = self.success_probs(states, actions)  # (B, 2)
        probs = np.ones((b, N_OUTCOMES))
        for robot in range(N_ROBOTS):
            p = ps[:, robot][:, None]
            probs *= np.where(_OUTCOMES[None, :, robot], p, 1.0 - p)
        # One apply over B*K rows: the same code path as the sampled step.
        rep_s = np.repeat(states, N_OUTCOMES, axis=0)
        rep_a = np.repeat(actions, N_OUTCOMES, axis=0)
        succ = np.tile(_OUTCOMES, (b, 1))
        nxt, rew, labels, extras = self.apply(rep_s, rep_a, succ)
        shape = (b, N_OUTCOMES)
        return Successors(
            probs=probs,
            next_states=nxt.reshape(b, N_OUTCOMES, STATE_DIM),
            rewards=rew.reshape(shape),
            labels={k: v.reshape(shape) for k, v in labels.items()},
            extras={k: v.reshape(shape) for k, v in extras.items()},
        )

    def successors_under_policy(self, states: np.ndarray, action_probs: np.ndarray) -> Successors:
        """The successor distribution of each state under a stochastic policy (K = 25).

        For an induced DTMC weighted by a policy's full action distribution: instead of
        25 actions x 4 outcomes per state, the outcome is the pair of *destination slots*
        ``(d0, d1)`` (slot 0: the robot stays; slot ``j``: it made move ``j``), outcome
        ``k = 5 * d0 + d1``, with ``P(d0, d1) = sum_a pi(a) P0(d0 | a0) P1(d1 | a1)``.
        Reward, labels and extras depend only on the outcome, so they are exact too.
        Slots that cannot happen (walls, absorbing states) have probability 0 (padding).

        Args:
            states: ``(B, STATE_DIM)`` states.
            action_probs: ``(B, 25)`` probabilities of the joint actions in the order of
                :attr:`actions` (robot 0's action varying slowest), or ``(B, 5, 5)``.
        """
        states = np.asarray(states, dtype=STATE_DTYPE)
        b = states.shape[0]
        pi = np.asarray(action_probs, dtype=np.float64).reshape(b, N_ACTIONS, N_ACTIONS)
        acts = np.arange(N_ACTIONS)
        # Per robot: M[b, a, d] = P(slot d | action a) -- the move's own slot or slot 0.
        p_ok = 1.0 - float(self.options.move_failure_prob)
        terminal = self.is_terminal_batch(states)
        mats = []
        for robot in range(N_ROBOTS):
            room = states[:, robot].astype(np.int64)
            valid = (self.next_room[room[:, None], acts[None, :]] != room[:, None]) & ~terminal[
                :, None
            ]
            m = np.zeros((b, N_ACTIONS, N_ACTIONS))
            m[:, acts, acts] = np.where(valid, p_ok, 0.0)
            m[:, :, 0] += np.where(valid, 1.0 - p_ok, 1.0)
            mats.append(m)
        # P[b, d0, d1] = sum_{a0, a1} M0[b, a0, d0] pi[b, a0, a1] M1[b, a1, d1]
        probs = np.matmul(np.swapaxes(mats[0], 1, 2), np.matmul(pi, mats[1]))
        k = N_ACTIONS * N_ACTIONS
        slots = np.array(self.actions, dtype=np.int64)  # outcome k -> (d0, d1)
        rep_s = np.repeat(states, k, axis=0)
        rep_a = np.tile(slots, (b, 1))
        nxt, rew, labels, extras = self.apply(rep_s, rep_a, np.ones(rep_a.shape, dtype=bool))
        shape = (b, k)
        return Successors(
            probs=probs.reshape(shape),
            next_states=nxt.reshape(b, k, STATE_DIM),
            rewards=rew.reshape(shape),
            labels={n: v.reshape(shape) for n, v in labels.items()},
            extras={n: v.reshape(shape) for n, v in extras.items()},
        )

    def successors(
        self, state: Sequence[int], joint_action: Sequence[int] | int
    ) -> list[tuple[float, tuple[int, ...], float, dict[str, bool], dict[str, float]]]:
        """The successor distribution of one state under one joint action.

        Args:
            state: the 10 state fields.
            joint_action: ``(a0, a1)``, or an index into :attr:`actions` (``5 * a0 + a1``).

        Returns:
            ``[(probability, next_state, reward, labels, extras), ...]`` with positive
            probabilities summing to 1 and distinct next states.
        """
        s = np.asarray(state, dtype=STATE_DTYPE).reshape(1, STATE_DIM)
        if isinstance(joint_action, (int, np.integer)) and 0 <= joint_action < len(self.actions):
            joint_action = self.actions[int(joint_action)]  # an index into ``actions``
        a = np.asarray(joint_action).reshape(1, -1)
        out = self.successors_batch(s, a)
        merged: dict[tuple[int, ...], list[Any]] = {}
        for k in range(N_OUTCOMES):
            p = float(out.probs[0, k])
            if p <= 0.0:
                continue
            key = _as_tuple(out.next_states[0, k])
            if key in merged:  # cannot happen by construction; merge defensively
                merged[key][0] += p
                continue
            merged[key] = [
                p,
                key,
                float(out.rewards[0, k]),
                {n: bool(v[0, k]) for n, v in out.labels.items()},
                {n: float(v[0, k]) for n, v in out.extras.items()},
            ]
        return [(m[0], m[1], m[2], m[3], m[4]) for m in merged.values()]

    # ---------------------------------------------------------------- observations
    def observation_batch(self, states: np.ndarray) -> np.ndarray:
        """``(B, OBS_DIM)`` float32 observations (the core's observation of each state)."""
        states = np.asarray(states, dtype=STATE_DTYPE)
        b = states.shape[0]
        obs = np.zeros((b, OBS_DIM), dtype=np.float32)
        rows = np.arange(b)
        obs[rows, states[:, 0] - 1] = 1.0
        obs[rows, N_ROOMS + states[:, 1] - 1] = 1.0
        obs[:, 2 * N_ROOMS :] = states[:, 2:]
        return obs

    def observation(self, state: Sequence[int]) -> np.ndarray:
        """The ``(OBS_DIM,)`` float32 observation of one state."""
        return self.observation_batch(np.asarray(state, dtype=STATE_DTYPE)[None])[0]

    # -------------------------------------------------------------------- indexing
    def encode(self, states: np.ndarray | Sequence[int]) -> np.ndarray:
        """Mixed-radix int64 index of each state (``(B, STATE_DIM)`` → ``(B,)``; a tuple → scalar array)."""
        arr = np.asarray(states)
        # Column by column on the small-int array: ~4x faster than an int64 matmul.
        out = arr[..., 0].astype(np.int64) * self._mult[0]
        for i in range(1, STATE_DIM):
            out += arr[..., i] * self._mult[i]
        result: np.ndarray = out - self._base
        return result

    def decode(self, index: np.ndarray | int) -> np.ndarray:
        """Inverse of :meth:`encode`: ``(B,)`` → ``(B, STATE_DIM)`` int8 (scalar → ``(STATE_DIM,)``)."""
        idx = np.asarray(index, dtype=np.int64)
        out = (idx[..., None] // self._mult) % self.radices + self._offsets
        return out.astype(STATE_DTYPE)

    def reachable(self, *, chunk: int = 4096) -> np.ndarray:
        """Sorted indices of every state reachable from the initial states under any actions.

        Breadth-first over all 25 joint actions, vectorised per frontier chunk. A failed
        move leaves the robot where "stay" would, so the successors of a state under all
        actions are exactly its all-moves-succeed outcomes (25 rows per state, not 100);
        with ``move_failure_prob == 1`` only the stay outcome is possible.
        """
        seen = np.zeros(self.n_index, dtype=bool)
        _, init = self.initial_batch()
        frontier = np.unique(self.encode(init))
        seen[frontier] = True
        acts = np.array(self.actions, dtype=np.int64)
        can_move = float(self.options.move_failure_prob) < 1.0
        n_act = len(acts)
        while frontier.size:
            found = []
            for start in range(0, frontier.size, chunk):
                states = self.decode(frontier[start : start + chunk])
                states = states[~self.is_terminal_batch(states)]  # absorbing: self-loops only
                if not states.size:
                    continue
                rep_s = np.repeat(states, n_act, axis=0)
                rep_a = np.tile(acts, (states.shape[0], 1))
                succ = np.full(rep_a.shape, can_move)
                nxt = self.apply(rep_s, rep_a, succ)[0]
                idx = np.unique(self.encode(nxt))
                idx = idx[~seen[idx]]
                seen[idx] = True
                found.append(idx)
            frontier = np.concatenate(found) if found else np.zeros(0, dtype=np.int64)
        return np.flatnonzero(seen)


def check_actions(actions: np.ndarray | Sequence[Any], n: int) -> np.ndarray:
    """Validate a ``(n, 2)`` joint-action array of ints in ``0..4`` and return it as int64.

    Raises:
        ActionError: wrong shape, non-integer dtype or an entry out of range.
    """
    arr = np.asarray(actions)
    if arr.shape != (n, N_ROBOTS):
        raise ActionError(
            f"actions: expected shape ({n}, {N_ROBOTS}) (one action per robot), got {arr.shape}"
        )
    if arr.dtype.kind not in "iu":
        if arr.dtype.kind == "f" and np.all(arr == np.round(arr)):
            arr = arr.astype(np.int64)
        else:
            raise ActionError(
                f"actions: must be integers in 0..{N_ACTIONS - 1}, got dtype {arr.dtype}"
            )
    if arr.size and (arr.min() < 0 or arr.max() >= N_ACTIONS):
        raise ActionError(
            f"actions: entries must be in 0..{N_ACTIONS - 1} {ACTION_NAMES}, got {arr.min()}..{arr.max()}"
        )
    return arr.astype(np.int64, copy=False)


def _as_tuple(row: np.ndarray) -> tuple[int, ...]:
    return tuple(int(v) for v in row)
