"""The shield's safe actions as an action mask: a pre-shield for a masking learner.

sb3-contrib's MaskablePPO samples from a distribution restricted by ``action_masks()``. In
mode ``shield`` that mask is the shield's safe-action set at the current monitor state, so
the learner learns from the masked distribution instead of having its unsafe samples
replaced after the fact; the post-shield (:class:`~ltlsafe.safety.shield.Shield`) stays as
the backstop (e.g. for an evaluation that samples without masks).

SB3's mask is factored: one boolean per value of each sub-action, concatenated. For
``Discrete(n)`` that is exactly the safe set. For ``MultiDiscrete`` the mask allows value
``v`` of sub-action ``j`` when *some* safe joint action has ``a_j = v`` (the projection of
the safe set: a superset of it, which the post-shield then narrows). A copy with no safe
action gets an all-true mask: the post-shield records the failure as usual.
"""

from __future__ import annotations

import itertools

import numpy as np

from ltlsafe.errors import ConfigError
from ltlsafe.safety.shield import Shield

#: The most joint actions enumerated per copy and step for a mask.
MAX_JOINT_ACTIONS = 4096


def joint_actions(nvec: np.ndarray) -> np.ndarray:
    """Every joint action ``(K, m)`` of ``MultiDiscrete(nvec)``, in lexicographic order.

    Raises:
        ConfigError: More than :data:`MAX_JOINT_ACTIONS` joint actions.
    """
    total = int(np.prod(nvec))
    if total > MAX_JOINT_ACTIONS:
        raise ConfigError(
            f"algo: 'maskable_ppo' in mode 'shield' checks every joint action each step, and "
            f"this action space has {total} (at most {MAX_JOINT_ACTIONS}); use algo ppo"
        )
    grid = itertools.product(*(range(int(k)) for k in nvec))
    return np.asarray(list(grid), dtype=np.int64).reshape(total, len(nvec))


class SafeActionMask:
    """``action_masks()`` of ``N`` copies from a shield's predictor and monitor.

    Args:
        shield: The layer's shield (its predictor and monitor are read, never changed).
    """

    def __init__(self, shield: Shield) -> None:
        self.shield = shield
        self.nvec = shield.nvec
        self.candidates = joint_actions(self.nvec)

    def __call__(self, num_envs: int, rows: np.ndarray | None = None) -> np.ndarray:
        """``(N, sum(nvec))`` bool: the values each sub-action may take now.

        With ``rows``, only those copies are judged (a simulating shield steps a copy per
        candidate); the others get an all-true mask.
        """
        n = int(num_envs)
        cand = np.broadcast_to(self.candidates, (n, *self.candidates.shape))
        # The shield's own judgement (its label predictor, or the model shield's allowed set).
        judged = self.shield.violations(np.ascontiguousarray(cand), rows)
        safe = np.asarray(judged) == 0  # (N, K)
        parts = []
        for j, k in enumerate(self.nvec):
            # allowed[i, v]: some safe joint action of copy i has sub-action j = v
            onehot = self.candidates[:, j][None, :] == np.arange(int(k))[:, None]  # (k, K)
            parts.append((safe[:, None, :] & onehot[None, :, :]).any(axis=2))
        mask = np.concatenate(parts, axis=1)
        mask[~safe.any(axis=1)] = True  # nothing safe: leave it to the post-shield
        return mask
