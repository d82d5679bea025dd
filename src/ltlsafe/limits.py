"""Size limits checked before anything is allocated: copies, rollouts, recorded episodes.

A typo such as ``--episodes 10000000000`` or ``n_envs=100000000`` used to reach numpy as an
allocation of hundreds of GiB (or the kernel's OOM killer). The limits here refuse it up
front, with a one-line :class:`~ltlsafe.errors.ConfigError` that names the field and says
what is allowed:

* :data:`MAX_COPIES` environment copies in one batched core (``n_envs``; an evaluation
  runs one copy per episode, so also ``evaluate --episodes``);
* :data:`MAX_ROLLOUT` samples in one PPO rollout (``n_envs × n_steps``);
* recorded episodes (``evaluate --episodes``, ``verify --validate``) whose trajectory table,
  estimated as episodes × step limit × columns × 8 bytes, fits in the machine's memory.
  The step limit makes this an upper bound (episodes may end earlier), the right side to
  err on before a run that would otherwise be killed hours in.
"""

from __future__ import annotations

import os

from ltlsafe.errors import ConfigError

#: The most environment copies one batched core holds (and evaluation episodes per run).
MAX_COPIES = 1_000_000
#: The most samples in one PPO rollout (``n_envs × n_steps``): SB3's buffer holds them all.
MAX_ROLLOUT = 2**24
#: Bytes per recorded value in the estimate (float64 / int64 columns).
BYTES_PER_VALUE = 8
#: Columns every trajectory table has besides observations, actions and labels (episode, t,
#: reward, cost, terminated, truncated, verdict, monitor state, shield columns …).
BOOKKEEPING_COLUMNS = 10
#: The memory assumed when the machine's cannot be read.
FALLBACK_MEMORY = 8 * 2**30


def memory_bytes() -> int:
    """The machine's physical memory in bytes (:data:`FALLBACK_MEMORY` if unknown)."""
    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return FALLBACK_MEMORY


def format_bytes(n: float) -> str:
    """``n`` bytes in binary units (``447.0 GiB``)."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024
    raise AssertionError("unreachable")  # pragma: no cover


def check_copies(field: str, n: int, why: str = "") -> None:
    """Refuse more than :data:`MAX_COPIES` copies in one core (``why``: for the message)."""
    if n > MAX_COPIES:
        raise ConfigError(
            f"{field}: {n:,} environment copies{why} is more than the {MAX_COPIES:,} one "
            "core holds (each copy keeps its own state in memory)"
        )


def check_rollout(n_envs: int, n_steps: int) -> None:
    """Refuse a PPO rollout of more than :data:`MAX_ROLLOUT` samples."""
    if n_envs * n_steps > MAX_ROLLOUT:
        raise ConfigError(
            f"n_steps: a rollout of n_envs × n_steps = {n_envs:,} × {n_steps:,} samples is "
            f"more than the {MAX_ROLLOUT:,} allowed (SB3 keeps a whole rollout in memory)"
        )


def check_recorded_episodes(
    field: str, episodes: int, horizon: int, columns: int, *, most: int | None = None
) -> None:
    """Refuse episodes whose trajectory table could not fit in memory (see the module doc).

    Args:
        field: The option, for the message (``--episodes``, ``--validate``).
        episodes: How many episodes are recorded.
        horizon: The environment's step limit (rows per episode at most).
        columns: Columns per row.
        most: A further cap on the episodes the message suggests.
    """
    need = float(episodes) * max(int(horizon), 1) * max(int(columns), 1) * BYTES_PER_VALUE
    have = memory_bytes()
    if need > have:
        fits = max(1, have // (max(int(horizon), 1) * max(int(columns), 1) * BYTES_PER_VALUE))
        most = fits if most is None else min(fits, most)
        raise ConfigError(
            f"{field}: {episodes:,} episodes of up to {horizon:,} steps × {columns} columns "
            f"would need up to {format_bytes(need)} of trajectories, more than this machine's "
            f"memory ({format_bytes(have)}); use at most {most:,} episodes"
        )
