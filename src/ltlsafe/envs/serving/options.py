"""Serving Robots' floor layout and options: the default seats and starts, the eight move
directions, and :class:`ServingOptions` with its validation.

Separate from :mod:`ltlsafe.envs.serving.core` (which re-exports every name here) so that
the dynamics module holds only the batched stepping, and so that the options can be read
without the core: they are plain data, with no state and no randomness.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ltlsafe.envs.options import (
    EnvOptions,
    check_int_range,
    check_non_negative,
    check_positive,
    check_probability,
)
from ltlsafe.errors import ConfigError

__all__ = ["DEFAULT_SEATS", "DEFAULT_STARTS", "DIRECTIONS", "POTENTIALS", "ServingOptions"]

#: The shaping potentials :class:`ServingOptions` knows.
POTENTIALS = ("nearest", "matching")

#: Robot start points: spread over the floor so each robot covers one region.
DEFAULT_STARTS: tuple[tuple[float, float], ...] = ((2.0, 2.0), (8.0, 2.0), (5.0, 8.0))

#: The 13 seats (x, y): three rows of tables; every pair is ≥ 2.0 apart, so one robot
#: serves at most one seat at a time with the default service range.
DEFAULT_SEATS: tuple[tuple[float, float], ...] = (
    (1.0, 4.5),
    (1.0, 8.0),
    (3.0, 6.5),
    (3.5, 1.0),
    (3.5, 4.0),
    (5.0, 5.5),
    (6.5, 1.0),
    (6.5, 4.0),
    (7.0, 6.5),
    (9.0, 4.5),
    (9.0, 8.0),
    (3.0, 9.0),
    (7.0, 9.0),
)

_SQ = float(np.sqrt(0.5))
#: Unit moves for actions 0..7: clockwise from 12 o'clock (+y).
DIRECTIONS = np.array(
    [
        (0.0, 1.0),
        (_SQ, _SQ),
        (1.0, 0.0),
        (_SQ, -_SQ),
        (0.0, -1.0),
        (-_SQ, -_SQ),
        (-1.0, 0.0),
        (-_SQ, _SQ),
    ]
)


@dataclasses.dataclass(frozen=True)
class ServingOptions(EnvOptions):
    """Options of Serving Robots (all distances in floor units, the floor is ``floor_size`` wide).

    Attributes:
        floor_size: side of the square floor (10.0, the paper's 10 × 10).
        robot_starts: start point of each robot; its length is the number of robots (3).
        seats: seat coordinates; its length is the number of seats (13).
        step_length: distance of one move (0.5).
        service_range: a request is served when a robot is within this distance (0.6).
        safety_distance: ``collision`` when two robots are closer than this (0.5).
        quota: requests issued per episode (8); serving all of them ends the episode.
        initial_requests: requests already open at reset (2; at most ``quota``).
        request_prob: per step, the chance that an idle seat issues a request while the quota
            is not used up (0.03: with 13 seats about one request every 2.6 steps, so the
            quota is usually issued within the first ~20 steps).
        max_open: at most this many requests are open at once (0 = no limit, the default;
            e.g. 3 = one per robot). Measured with PPO at 80k steps it did not learn better
            than the default (docs/envs.md), so it is off.
        max_steps: step limit; the episode is truncated after this many steps (200).
        battery_capacity: initial charge of each robot (1.0).
        battery_drain: charge used per unit of distance moved (0.008: a full episode of
            moves uses 0.8, so ``battery_i > 0.2`` is a meaningful spec).
        serve_bonus: reward per served request (1.0).
        energy_weight: reward cost per unit of battery used, summed over robots (1.0).
        collision_penalty: reward cost of a step with a collision (0.5).
        potential: the potential Φ that :meth:`ServingRobotsCore.potential` reports, for
            potential-based shaping during training (``ltlsafe train`` adds
            ``shaping × (γ·Φ(s′) − Φ(s))`` with PPO's γ; the environment's reward has no
            shaping term). ``"nearest"`` (default): −Σ over the open requests of the gap
            between the nearest robot and the seat's service range. ``"matching"``: −Σ of the
            gaps of a greedy one-robot-per-request matching (closest pair first): the
            nearest-robot potential lets one robot "own" several requests, whose summed
            distance is smallest between them, the matching commits each robot to one.
        trail_length: robot positions remembered for drawing trails (8; 0 = none).
    """

    floor_size: float = 10.0
    robot_starts: tuple[tuple[float, float], ...] = DEFAULT_STARTS
    seats: tuple[tuple[float, float], ...] = DEFAULT_SEATS
    step_length: float = 0.5
    service_range: float = 0.6
    safety_distance: float = 0.5
    quota: int = 8
    initial_requests: int = 2
    request_prob: float = 0.03
    max_open: int = 0
    max_steps: int = 200
    battery_capacity: float = 1.0
    battery_drain: float = 0.008
    serve_bonus: float = 1.0
    energy_weight: float = 1.0
    collision_penalty: float = 0.5
    potential: str = "nearest"
    trail_length: int = 8

    def validate(self) -> None:
        """Reject impossible values, naming the field."""
        check_positive(self, "floor_size")
        check_positive(self, "step_length")
        check_non_negative(self, "service_range")
        check_non_negative(self, "safety_distance")
        check_int_range(self, "quota", 1)
        check_int_range(self, "initial_requests", 0, self.quota)
        check_probability(self, "request_prob")
        check_int_range(self, "max_open", 0, len(self.seats))
        if self.max_open and self.initial_requests > self.max_open:
            raise ConfigError(
                f"option 'initial_requests' ({self.initial_requests}) must be <= "
                f"'max_open' ({self.max_open}) when max_open is set"
            )
        if self.potential not in POTENTIALS:
            raise ConfigError(
                f"option 'potential' must be one of {', '.join(POTENTIALS)}, got {self.potential!r}"
            )
        check_int_range(self, "max_steps", 1)
        check_positive(self, "battery_capacity")
        check_non_negative(self, "battery_drain")
        check_non_negative(self, "energy_weight")
        check_non_negative(self, "collision_penalty")
        check_int_range(self, "trail_length", 0, 10_000)
        for name in ("robot_starts", "seats"):
            arr = _points(getattr(self, name), name)
            if np.any(arr < 0) or np.any(arr > self.floor_size):
                raise ConfigError(
                    f"option {name!r}: every point must lie on the floor [0, {self.floor_size:g}]²"
                )
        if len(self.robot_starts) < 2:
            raise ConfigError("option 'robot_starts' needs at least 2 robots")
        if not 1 <= len(self.seats) <= 62:
            raise ConfigError("option 'seats' needs 1 to 62 seats (open requests are bit sets)")


def _points(value: Any, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"option {name!r} must be a list of (x, y) pairs") from exc
    if arr.ndim != 2 or arr.shape[1] != 2 or not np.all(np.isfinite(arr)):
        raise ConfigError(
            f"option {name!r} must be a list of finite (x, y) pairs, got shape {arr.shape}"
        )
    return arr
