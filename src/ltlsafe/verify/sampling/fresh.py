"""Fresh episodes of a run's policy: what abstractions are validated on and SMC samples.

The episodes come from the evaluation machinery itself — :func:`ltlsafe.rollout.venv.build_venv`
(the run's batched core behind its constraint layer: a shield stays on) and
:func:`ltlsafe.rollout.episodes.rollout` — with the policy the recorded evaluation used (the
run's model, greedy or sampled as the evaluation ran, a random policy, or one of the
environment's reference policies). They run in batches of copies; fresh episode ``j`` gets
the environment seed ``seed + j`` (the environment's randomness of an episode depends on its
seed alone; a sampled policy's draws are seeded per batch), and the default seeds
(:data:`VALIDATION_SEED_OFFSET`, :data:`SMC_SEED_OFFSET` past the evaluation's seed) never
repeat an evaluation episode. For a greedy or a random policy, one batch of ``N``
episodes from seed ``s`` is exactly ``ltlsafe evaluate RUN --episodes N --seed s`` (the
same seeding). A Lagrangian run's
recorded ``reward`` column uses the initial λ here; nothing the verifier measures reads it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from ltlsafe.errors import ConfigError
from ltlsafe.rollout.actors import Actor
from ltlsafe.rundir import MODEL, RunDir

if TYPE_CHECKING:
    import pandas as pd

#: Default seed of the validation episodes: the evaluation's seed plus this.
VALIDATION_SEED_OFFSET = 2_000_000
#: Default seed of the SMC episodes: the evaluation's seed plus this.
SMC_SEED_OFFSET = 4_000_000
#: Episodes run side by side (bounds the memory of one batch's rows).
BATCH = 2000


def default_seed(metadata: Mapping[str, Any], offset: int) -> int:
    """The evaluation's seed (trajectory metadata) plus ``offset``."""
    return int(metadata.get("seed") or 0) + int(offset)


def fresh_batches(
    run: RunDir,
    metadata: Mapping[str, Any],
    episodes: int,
    seed: int,
    *,
    batch: int = BATCH,
) -> Iterator[pd.DataFrame]:
    """Run ``episodes`` fresh episodes of the evaluation's policy, ``batch`` at a time.

    Args:
        run: the run directory (``config.json``; ``model.zip`` for the model's policy).
        metadata: the evaluation's trajectory metadata (``policy``, ``deterministic``).
        episodes: how many (≥ 1).
        seed: episode ``j`` gets the environment seed ``seed + j``.
        batch: episodes per rollout.

    Yields:
        One trajectory table per batch (the schema of :mod:`ltlsafe.rundir.trajectories`),
        its ``episode`` column numbering the fresh episodes globally.

    Raises:
        ConfigError: ``episodes`` < 1, or the run has no model for a model evaluation.
    """
    from ltlsafe.config import load_run_config
    from ltlsafe.rollout.episodes import rollout
    from ltlsafe.rollout.venv import build_venv, seed_everything

    if int(episodes) < 1:
        raise ConfigError(f"fresh episodes: need at least 1, got {episodes}")
    config = load_run_config(run.root)
    make_actor = _actor_factory(run, config, metadata)
    for start in range(0, int(episodes), int(batch)):
        n = min(int(batch), int(episodes) - start)
        seed_everything(seed + start)  # a sampled policy's torch draws, per batch
        venv = build_venv(config, num_envs=n, seed=seed + start)
        frame, _ = rollout(venv, make_actor(venv, seed + start), n)
        frame["episode"] = (frame["episode"].to_numpy() + start).astype(np.int32)
        yield frame


def _actor_factory(
    run: RunDir, config: Any, metadata: Mapping[str, Any]
) -> Callable[[Any, int], Actor]:
    """``(venv, seed) -> actor`` for the policy that produced the recorded evaluation (the
    model is loaded once, for every batch)."""
    from ltlsafe.rollout.actors import load_run_model, make_actor

    policy = str(metadata.get("policy") or MODEL)
    if policy != "random" and policy not in config.profile.reference_policies:
        policy = MODEL
    model = load_run_model(run, hint=" for fresh episodes") if policy == MODEL else None
    deterministic = bool(metadata.get("deterministic", True))

    def make(venv: Any, seed: int) -> Actor:
        return make_actor(config, venv, policy, seed=seed, deterministic=deterministic, model=model)

    return make
