"""Reference policies for Serving Robots: what the environment allows, to measure agents by.

* :class:`HeuristicPolicy` — a scripted policy: each robot is paired with one open request
  (the closest (robot, request) pair first, each robot and each request used once), and
  each robot takes the move that brings it closest to its request among the moves that keep
  it ``safety_distance`` away from the other robots (robots decide in index order, each
  against the others' already chosen moves). A robot without a request heads for its start
  point, where it waits by stepping back and forth. It reads only the observation (robot
  positions and request flags) and the options, batched over N copies.
* :func:`arrival_lower_bound` — no policy can finish an episode before its last request has
  been issued and then served. Requests are issued only at idle seats, so the fastest
  possible issuing is when every request is served the step after it appears; replaying the
  request process under that assumption gives, per seed, a step before which no policy can
  finish.

Both follow the form of ``ltlsafe evaluate --policy``: ``policy(obs) -> actions``
with ``obs (N, d)`` (extra columns beyond the 19 of the environment, such as a product
observation's automaton state, are ignored) and ``actions (N, R)`` integers.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from ltlsafe.envs import rng
from ltlsafe.envs.serving.core import ServingRobotsCore
from ltlsafe.envs.serving.geometry import greedy_matching
from ltlsafe.envs.serving.options import DIRECTIONS, ServingOptions

__all__ = ["HeuristicPolicy", "arrival_lower_bound"]


class HeuristicPolicy:
    """Matching plus avoidance (see the module docstring), for N copies at once.

    Args:
        options: The environment's options (a :class:`ServingOptions` or its keywords).
    """

    def __init__(self, options: ServingOptions | None = None, **kwargs: Any) -> None:
        self.options = options if options is not None else ServingOptions.from_kwargs(**kwargs)
        o = self.options
        self.seats = np.asarray(o.seats, dtype=np.float64)
        self.starts = np.asarray(o.robot_starts, dtype=np.float64)
        self.n_robots = len(self.starts)
        self.moves = DIRECTIONS * o.step_length  # (8, 2)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions ``(N, R)`` for observations ``(N, d)``."""
        o, r = self.options, self.n_robots
        x = np.asarray(obs, dtype=np.float64)
        pos = x[:, : 2 * r].reshape(-1, r, 2)
        open_ = x[:, 2 * r : 2 * r + len(self.seats)] > 0.5
        n = pos.shape[0]
        dist = np.linalg.norm(pos[:, :, None, :] - self.seats[None, None], axis=-1)  # (N, R, S)
        seat = greedy_matching(dist, open_)
        goal = np.where(
            (seat >= 0)[..., None], self.seats[np.maximum(seat, 0)], self.starts[None]
        )  # (N, R, 2)
        cand = np.clip(pos[:, :, None, :] + self.moves, 0.0, o.floor_size)  # (N, R, 8, 2)
        to_goal = np.linalg.norm(cand - goal[:, :, None, :], axis=-1)  # (N, R, 8)
        actions = np.zeros((n, r), dtype=np.int64)
        planned = pos.copy()  # robots < i at their chosen next position, the others where they are
        rows = np.arange(n)
        for i in range(r):
            others = [j for j in range(r) if j != i]
            sep = np.linalg.norm(cand[:, i, :, None, :] - planned[:, None, others, :], axis=-1)
            clearance = sep.min(axis=-1)  # (N, 8)
            safe = clearance >= o.safety_distance
            # Safe moves by distance to the goal; with none safe, the move that keeps the
            # most room (a collision then is at least not walked into).
            score = np.where(safe, to_goal[:, i], np.inf)
            best = np.argmin(score, axis=1)
            stuck = ~safe.any(axis=1)
            best = np.where(stuck, np.argmax(clearance, axis=1), best)
            actions[:, i] = best
            planned[:, i] = cand[rows, i, best]
        return actions


def arrival_lower_bound(
    seeds: Iterable[int], options: ServingOptions | None = None, **kwargs: Any
) -> np.ndarray:
    """Per seed, a number of steps no policy can finish an episode in fewer than.

    The episode of copy ``seed`` (the first episode after ``reset(seed=...)``, as
    ``ltlsafe evaluate`` runs them) is replayed with every request served one step after it
    is issued — the most idle seats any policy can have at each step, hence the earliest
    possible issue of the whole quota (a seat issues only while idle; the request draws are
    the environment's own counter-based uniforms). The last request must then still be
    served, one more step at least. Requests open at reset must be reached too: the bound is
    at least the steps the nearest robot needs to reach the service range of each of them.

    Args:
        seeds: Environment seeds (one episode each).
        options: The environment's options (or their keywords).

    Returns:
        ``(E,)`` int64 lower bounds on the episode length of a completed episode.
    """
    o = options if options is not None else ServingOptions.from_kwargs(**kwargs)
    seed_list = [int(s) for s in seeds]
    core = ServingRobotsCore(len(seed_list), **o.to_dict())
    core.reset(seed=seed_list)
    start = core.active.copy()
    dist = np.linalg.norm(core.pos[:, :, None, :] - core.seats[None, None], axis=-1).min(axis=1)
    reach = np.ceil(np.maximum(dist - o.service_range, 0.0) / o.step_length)
    travel = np.where(start, reach, 0.0).max(axis=1).astype(np.int64)

    n, s = len(seed_list), core.n_seats
    issued = core.issued.copy()
    done_at = np.where(issued >= o.quota, 0, -1)
    active = np.zeros((n, s), dtype=bool)  # every open request is served before the next issue
    slots = np.arange(s, dtype=np.uint64)
    for t in range(1, o.max_steps + 1):
        if (done_at >= 0).all():
            break
        room = o.quota - issued
        if o.max_open:
            room = np.minimum(room, o.max_open)  # nothing stays open: every slot is free
        counters = np.uint64(t) * np.uint64(s) + slots
        u = rng.uniforms(core._keys[:, None], counters[None, :])
        cand = (~active) & (u < o.request_prob)
        cand &= np.cumsum(cand, axis=1) <= room[:, None]
        issued += cand.sum(axis=1)
        done_at = np.where((done_at < 0) & (issued >= o.quota), t, done_at)
    last_issue = np.where(done_at < 0, o.max_steps, done_at)
    # A request issued after step t opens for step t + 1: served there at the earliest.
    return np.maximum(last_issue + 1, travel)
