"""The policies that act in an environment: a run's model, a random policy, a reference one.

:func:`make_actor` gives the ``obs -> actions`` callable of the policy a run's evaluation (or
the verifier's fresh episodes) names: ``model`` (the run's SB3 model, greedy or sampled),
``random`` (:class:`RandomPolicy`, seeded) or one of the environment's reference policies.
It applies the shield rules acting needs: in a shield run whose tie-break is ``policy``,
the venv's shield ranks equally close safe actions by the model's probabilities, and a
``maskable_ppo`` shield run acts under the shield's mask, as it trained
(:class:`MaskedModelActor`). Models are
loaded only through :mod:`ltlsafe.rollout.model_io`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from ltlsafe.config import TrainConfig
from ltlsafe.errors import ConfigError
from ltlsafe.rundir import MODEL, RunDir

__all__ = [
    "Actor",
    "MaskedModelActor",
    "ModelActor",
    "RandomPolicy",
    "UniformBoxPolicy",
    "attach_policy",
    "load_run_model",
    "make_actor",
    "masks_actions",
]

#: ``obs (N, d) -> actions (N, m)``: what acts in a batched environment.
Actor = Callable[[np.ndarray], np.ndarray]


class RandomPolicy:
    """Uniformly random sub-actions, seeded: the floor every learner must beat.

    Args:
        nvec: Sub-action counts, e.g. ``[8, 8, 8]``.
        seed: Seed of the generator.
    """

    def __init__(self, nvec: Iterable[int], seed: int | None = 0) -> None:
        self.nvec = np.asarray(list(nvec), dtype=np.int64)
        self.rng = np.random.default_rng(seed)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions ``(N, len(nvec))`` for ``N = len(obs)``."""
        return self.rng.integers(0, self.nvec, size=(len(obs), len(self.nvec)))


class UniformBoxPolicy:
    """Uniformly random continuous actions within a ``Box``'s bounds, seeded.

    Args:
        low: Lower bounds ``(m,)`` (finite; an unbounded entry is drawn from ``[-1, 1]``).
        high: Upper bounds ``(m,)``.
        seed: Seed of the generator.
    """

    def __init__(self, low: np.ndarray, high: np.ndarray, seed: int | None = 0) -> None:
        self.low = np.where(np.isfinite(low), low, -1.0).astype(np.float32)
        self.high = np.where(np.isfinite(high), high, 1.0).astype(np.float32)
        self.rng = np.random.default_rng(seed)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions ``(N, m)`` float32 for ``N = len(obs)``."""
        draw = self.rng.uniform(self.low, self.high, size=(len(obs), len(self.low)))
        return draw.astype(np.float32)


class ModelActor:
    """A trained model's ``obs -> actions`` (SB3 ``predict``), one row per copy.

    Each row's action depends on that row's observation only, so :func:`rollout` asks for
    the copies still running and no more: a batch of fresh episodes whose longest one runs
    to the horizon then costs one forward pass over the stragglers per step, not over all.

    Args:
        model: An SB3 model (``predict``).
        deterministic: Greedy actions (else sampled).
    """

    rows_independent = True

    def __init__(self, model: Any, deterministic: bool) -> None:
        self.model = model
        self.deterministic = bool(deterministic)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        actions, _ = self.model.predict(obs, deterministic=self.deterministic)
        return np.asarray(actions)


class MaskedModelActor:
    """A MaskablePPO model's ``obs -> actions`` under the shield's action mask.

    A ``maskable_ppo`` shield run trained on the masked distribution (the shield's safe set,
    :meth:`~ltlsafe.rollout.vec_env.ConstrainedVecEnv.action_masks`); acting with the same
    mask evaluates the policy it learned, not its unmasked network (which proposes unsafe
    actions for the post-shield to replace). Like :class:`ModelActor` it is asked for the
    copies still running only, and it takes their indices (``rows``) so that only their
    masks are computed (a simulating shield steps a copy per candidate action).

    Args:
        model: A MaskablePPO model (``predict(..., action_masks=...)``).
        deterministic: Greedy actions among the masked ones (else sampled).
        masks: ``rows -> (N, sum(nvec))`` the current masks of the copies in ``rows``
            (every copy's when ``None``).
    """

    rows_independent = True
    takes_rows = True

    def __init__(
        self, model: Any, deterministic: bool, masks: Callable[[np.ndarray | None], np.ndarray]
    ) -> None:
        self.model = model
        self.deterministic = bool(deterministic)
        self.masks = masks

    def __call__(self, obs: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        masks = self.masks(rows)
        if rows is not None:
            masks = masks[rows]
        actions, _ = self.model.predict(obs, deterministic=self.deterministic, action_masks=masks)
        return np.asarray(actions)


def masks_actions(algo: str, mode: str) -> bool:
    """Whether a run's model acts under the shield's mask (``maskable_ppo`` in mode shield)."""
    return algo == "maskable_ppo" and mode == "shield"


def attach_policy(config: TrainConfig, venv: Any, model: Any) -> None:
    """Let a shield run's shield break ties by ``model``'s action probabilities.

    In mode ``shield`` with ``shield_tiebreak: policy`` the shield replaces an unsafe
    action by the safe one the policy finds most probable; training, evaluation and fresh
    episodes all call this, so they shield alike.
    """
    if config.mode == "shield" and config.shield_tiebreak == "policy":
        venv.set_policy(model.policy)


def load_run_model(run: RunDir, env: Any = None, *, hint: str = "") -> Any:
    """The run's SB3 model (:func:`ltlsafe.rollout.model_io.load_model`).

    Raises:
        ConfigError: The run has no ``model.zip`` (``hint`` says what to do instead), or
            the file is damaged or does not fit ``env``.
    """
    from ltlsafe.rollout.model_io import load_model

    if not run.model.is_file():
        raise ConfigError(f"run: {str(run.root)!r} has no model.zip{hint}")
    return load_model(run.model, env=env)  # one-line errors for a damaged or foreign file


def make_actor(
    config: TrainConfig,
    venv: Any,
    policy: str,
    *,
    seed: int,
    deterministic: bool = True,
    model: Any = None,
) -> Actor:
    """``obs -> actions`` of ``policy`` (``model``, ``random`` or a reference policy's name).

    Args:
        config: The run's config (its profile has the reference policies).
        venv: The environment the actor acts in (:func:`ltlsafe.rollout.venv.build_venv`).
        policy: Which policy acts.
        seed: Seed of a random policy.
        deterministic: Greedy model actions (else sampled).
        model: The loaded model (:func:`load_run_model`), for ``policy == "model"``.
    """
    if policy == "random":
        if getattr(venv, "continuous", False):
            return UniformBoxPolicy(venv.action_space.low, venv.action_space.high, seed)
        return RandomPolicy(venv.nvec, seed)
    if policy != MODEL:
        reference: Actor = config.profile.make_policy(policy, config.env_options)
        return reference
    if model is None:
        raise ConfigError("make_actor: the model policy needs the loaded model")
    attach_policy(config, venv, model)
    if masks_actions(config.algo, config.mode):
        return MaskedModelActor(model, deterministic, venv.action_masks)
    return ModelActor(model, deterministic)
