"""A scripted batched core for the SB3-adapter and hook tests (``from scripted import ...``)."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from ltlsafe.logic import compile as compile_ltl
from ltlsafe.rollout.vec_env import ConstrainedVecEnv
from ltlsafe.safety.layer import ConstraintLayer


class ScriptedCore:
    """A tiny batched core: episodes of ``length`` steps; ``bad`` is True on scripted steps.

    Copy 0 terminates, copy 1 is truncated (time limit). ``bad`` holds on the last step, so a
    monitor reset before stepping would miss it (the autoreset pitfall).
    """

    label_names = ("bad",)
    extra_names = ()

    def __init__(self, num_envs: int = 2, length: int = 3, bad_at: tuple[int, ...] = (2,)) -> None:
        self.num_envs = num_envs
        self.length = length
        self.bad_at = bad_at
        self.single_observation_space = spaces.Box(0.0, 100.0, (1,), np.float32)
        self.single_action_space = spaces.MultiDiscrete([2])
        self.t = np.zeros(num_envs, dtype=np.int64)

    def reset(self, seed: Any = None) -> np.ndarray:
        self.t[:] = 0
        return self.t[:, None].astype(np.float32)

    def reset_where(self, mask: np.ndarray) -> np.ndarray:
        self.t[mask] = 0
        return self.t[:, None].astype(np.float32)

    def step(self, actions: np.ndarray):  # type: ignore[no-untyped-def]
        bad = np.isin(self.t, self.bad_at)
        self.t += 1
        end = self.t >= self.length
        terminated = end & (np.arange(self.num_envs) == 0)
        truncated = end & (np.arange(self.num_envs) != 0)
        obs = self.t[:, None].astype(np.float32)
        return obs, np.ones(self.num_envs), terminated, truncated, {"bad": bad}, {}


def scripted_venv(core: ScriptedCore, spec: str = "G !bad", **layer: Any) -> ConstrainedVecEnv:
    """The adapter over ``core`` with a constraint layer of the given options."""
    monitor = compile_ltl(spec)
    return ConstrainedVecEnv(core, ConstraintLayer(monitor, core.num_envs, nvec=[2], **layer))
