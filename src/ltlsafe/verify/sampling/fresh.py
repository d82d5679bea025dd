"""Fresh episodes of a run's policy: what abstractions are validated on and SMC samples.

The episodes come from the evaluation machinery itself — :func:`ltlsafe.train.run.build_venv`
(the run's batched core behind its constraint layer: a shield stays on) and
:func:`ltlsafe.train.evaluate.rollout` — with the policy the recorded evaluation used (the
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
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from ltlsafe.errors import ConfigError
from ltlsafe.rundir import MODEL, RunDir

if TYPE_CHECKING:
    import pandas as pd

#: Default seed of the validation episodes: the evaluation's seed plus this.
VALIDATION_SEED_OFFSET = 2_000_000
#: Default seed of the SMC episodes: the evaluation's seed plus this.
SMC_SEED_OFFSET = 4_000_000
#: Episodes run side by side (bounds the memory of one batch's rows).
BATCH = 2000


class RunFacts(Protocol):
    """What the verifier read from a run (``ltlsafe.verify.pipeline``'s facts), read-only."""

    @property
    def run(self) -> RunDir: ...
    @property
    def config(self) -> dict[str, Any]: ...
    @property
    def trajectories(self) -> Any: ...  # pandas.DataFrame
    @property
    def metadata(self) -> dict[str, Any]: ...
    @property
    def profile(self) -> Any: ...  # EnvProfile | None
    @property
    def spec(self) -> str | None: ...
    @property
    def horizon(self) -> int: ...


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
    from ltlsafe.train.evaluate import load_config, rollout
    from ltlsafe.train.run import build_venv, seed_everything

    if int(episodes) < 1:
        raise ConfigError(f"fresh episodes: need at least 1, got {episodes}")
    config = load_config(run.root)
    make_actor = _actor_factory(run, config, metadata)
    for start in range(0, int(episodes), int(batch)):
        n = min(int(batch), int(episodes) - start)
        seed_everything(seed + start)  # a sampled policy's torch draws, per batch
        venv = build_venv(config, num_envs=n, seed=seed + start)
        frame, _ = rollout(venv, make_actor(venv, seed + start), n)
        frame["episode"] = (frame["episode"].to_numpy() + start).astype(np.int32)
        yield frame


Actor = Callable[[np.ndarray], np.ndarray]


def _actor_factory(
    run: RunDir, config: Any, metadata: Mapping[str, Any]
) -> Callable[[Any, int], Actor]:
    """``(venv, seed) -> actor`` for the policy that produced the recorded evaluation."""
    from ltlsafe.train.evaluate import RandomPolicy

    policy = str(metadata.get("policy") or MODEL)
    if policy == "random":
        return lambda venv, seed: RandomPolicy(venv.nvec, seed)
    if policy in config.profile.reference_policies:
        return lambda venv, seed: config.profile.make_policy(policy, config.env_options)
    if not run.model.is_file():
        raise ConfigError(f"run: {str(run.root)!r} has no model.zip for fresh episodes")
    from stable_baselines3 import PPO

    from ltlsafe.train.evaluate import ModelActor

    model = PPO.load(run.model, device="cpu")
    deterministic = bool(metadata.get("deterministic", True))

    def make(venv: Any, seed: int) -> Actor:
        if config.mode == "shield" and config.shield_tiebreak == "policy":
            venv.set_policy(model.policy)  # as evaluate does: the shield ranks by π
        return ModelActor(model, deterministic)

    return make
