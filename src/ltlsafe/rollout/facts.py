"""What verification reads from a run folder, read once and passed along."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ltlsafe.envs.profile import EnvProfile
from ltlsafe.rundir import RunDir

__all__ = ["RunFacts"]


@dataclass(frozen=True)
class RunFacts:
    """A run folder's facts, as ``ltlsafe verify`` reads them.

    Attributes:
        run: The run directory (with the policy whose evaluation is verified).
        config: The run's ``config.json``.
        trajectories: The evaluation's trajectory table (``pandas.DataFrame``).
        metadata: The trajectory file's metadata (policy, seed, greedy or not, …).
        env: The environment name (config ``env``).
        profile: The environment's profile, or ``None`` for an unknown one.
        spec: The LTL spec the evaluation monitored.
        horizon: The step limit (the ``k`` of bounded properties).
        atoms: The spec's Boolean atoms, for a profile without properties of its own.
    """

    run: RunDir
    config: dict[str, Any]
    trajectories: Any
    metadata: dict[str, Any]
    env: str
    profile: EnvProfile | None
    spec: str | None
    horizon: int
    atoms: tuple[str, ...] = ()
