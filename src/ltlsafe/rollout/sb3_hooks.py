"""Where acting reaches into Stable-Baselines3 beyond ``predict``, through public API.

:func:`action_probabilities` — the policy's per-sub-action probabilities at some
observations, from ``policy.get_distribution`` (the shield breaks ties by them), or from the
distribution the policy kept of its last forward pass on the same observations (a policy may
offer ``last_distribution``, as ServingPolicy does). Pinned by ``tests/train/test_hooks.py``:
the distribution's probabilities are those ``predict`` samples from.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def action_probabilities(policy: Any, obs: np.ndarray) -> list[np.ndarray] | None:
    """Per-sub-action probabilities ``(n, nvec[j])`` of an SB3 policy at ``obs`` ``(n, d)``.

    Returns ``None`` when the policy's distribution is not a (multi-)categorical one, or
    the policy has none (a Q-network: DQN's ties are then broken in the fixed order).
    """
    import torch

    if not callable(getattr(policy, "get_distribution", None)):
        return None
    cached = getattr(policy, "last_distribution", None)  # a policy that keeps its last pass
    if cached is not None and cached[0].shape == obs.shape and np.array_equal(cached[0], obs):
        dist = cached[1]
    else:
        with torch.no_grad():
            obs_t = policy.obs_to_tensor(obs)[0]
            dist = policy.get_distribution(obs_t)
    joint = getattr(dist, "joint", None)  # one Categorical over (n, sub-actions, k)
    if joint is not None and getattr(joint, "probs", None) is not None and joint.probs.ndim == 3:
        probs = list(np.moveaxis(joint.probs.detach().cpu().numpy(), 1, 0))
    else:
        parts = getattr(dist, "distribution", None)
        if parts is None:  # sb3-contrib's masked MultiDiscrete keeps a list of its own
            parts = getattr(dist, "distributions", None)
        if not isinstance(parts, (list, tuple)):
            parts = [parts] if parts is not None and hasattr(parts, "probs") else None
        if not parts:
            return None
        probs = [p.probs.detach().cpu().numpy() for p in parts]
    if probs[0].shape[0] != obs.shape[0]:
        return None
    return probs
