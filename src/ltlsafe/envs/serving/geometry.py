"""Array helpers of Serving Robots' geometry, shared by the core, the heuristic and the policy.

Pure functions on numpy arrays (no state): the greedy robot ↔ request matching (the
scripted heuristic's assignment and the ``"matching"`` shaping potential) and a popcount
for the bit sets of open requests that ``predict_labels`` uses.
"""

from __future__ import annotations

import numpy as np

__all__ = ["greedy_matching"]


def _popcount(x: np.ndarray) -> np.ndarray:
    """Set bits per element of a non-negative int64 array (numpy < 2 has no bitwise_count)."""
    if hasattr(np, "bitwise_count"):
        out: np.ndarray = np.bitwise_count(x)
        return out
    count = np.zeros(x.shape, dtype=np.int64)
    y = x.copy()
    while y.any():
        count += y & 1
        y >>= 1
    return count


def greedy_matching(dist: np.ndarray, open_: np.ndarray) -> np.ndarray:
    """Greedy robot ↔ open-request pairs, the closest pair first: ``(M, R)`` seat or −1.

    Repeatedly pair the closest (robot, open seat) pair and remove both, so each robot gets
    at most one request and each request one robot (the scripted heuristic's assignment and
    the ``"matching"`` potential).

    Args:
        dist: ``(M, R, S)`` robot-to-seat distances.
        open_: ``(M, S)`` open requests.
    """
    m, r, s = dist.shape
    cost = np.where(open_[:, None, :], dist, np.inf)
    target = np.full((m, r), -1, dtype=np.int64)
    rows = np.arange(m)
    flat = cost.reshape(m, -1)  # a view: the removals below update it
    for _ in range(min(r, s)):
        k = flat.argmin(axis=1)
        ok = np.isfinite(flat[rows, k])
        if not ok.any():
            break
        robot, seat = np.divmod(k, s)
        target[rows[ok], robot[ok]] = seat[ok]
        cost[rows[ok], robot[ok], :] = np.inf
        cost[rows[ok], :, seat[ok]] = np.inf
    return target
