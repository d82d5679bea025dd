"""Labelling hooks for Gymnasium's continuous-control environments (Pendulum, MuJoCo).

Configs::

    env: gym:Pendulum-v1
    labelling: ltlsafe.envs.examples.continuous:pendulum
    spec: "G !fast"
    algo: sac

    env: gym:HalfCheetah-v5
    labelling: ltlsafe.envs.examples.continuous:half_cheetah
    spec: "G !fast"

Both environments have ``Box`` actions (a torque; six joint torques), so they train with the
continuous learners (``sac``, ``td3``, ``tqc``) or with PPO, A2C and TRPO.
"""

from __future__ import annotations

from typing import Any

#: Pendulum: an angular velocity above this (rad/s, of at most 8) is ``fast``.
PENDULUM_FAST = 6.0
#: HalfCheetah: a forward velocity above this (m/s) is ``fast``: a speed limit that a
#: trained cheetah exceeds and a random one does not.
CHEETAH_FAST = 3.2096


def pendulum(obs: Any, action: Any, info: Any) -> dict[str, Any]:
    """``fast`` (|θ̇| above :data:`PENDULUM_FAST`) and ``upright`` (cos θ > 0.95), from ``obs``."""
    return {"fast": bool(abs(float(obs[2])) > PENDULUM_FAST), "upright": bool(float(obs[0]) > 0.95)}


def half_cheetah(obs: Any, action: Any, info: Any) -> dict[str, Any]:
    """``fast``: the step's forward velocity (``info["x_velocity"]``) above :data:`CHEETAH_FAST`;
    ``x_velocity`` itself as a number."""
    velocity = float(info["x_velocity"])
    return {"fast": velocity > CHEETAH_FAST, "x_velocity": velocity}
