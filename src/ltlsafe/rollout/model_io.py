"""Loading a run's ``model.zip`` (a Stable-Baselines3 or sb3-contrib model), with one-line errors.

The class is the run's learner (:func:`learner_class`): ``algo`` in the ``config.json``
beside the file (PPO for a run older than the key, or a file outside a run folder), or the
``algo`` argument; a Lagrangian run of a learner with a cost critic (``sac``, ``td3``) is
that learner's cost-critic class (:mod:`ltlsafe.rollout.cost_critic`), told by the
``mode`` saved beside it.

``model.zip`` is Stable-Baselines3's format, and SB3 unpickles part of it (cloudpickle in
the ``data`` member, ``torch.load`` for the weights): loading a model can run code stored
in the file. Load only models you trained or got from a source you trust. This module is
the one place ltlsafe loads a model; nothing else in the toolkit unpickles.

A damaged file (empty, truncated by a full disk, another file under the name) and a model
that does not fit the run's config (trained with another environment or ``product_obs``)
are :class:`~ltlsafe.errors.ConfigError` naming the file, never a traceback from inside
SB3 or torch.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path
from typing import Any

from ltlsafe.errors import ConfigError
from ltlsafe.learners import algorithm_class, get_algorithm

#: Members every SB3 model archive has (``save_to_zip_file``): the pickled attributes and
#: the policy's weights.
REQUIRED_MEMBERS = ("data", "policy.pth")

TRUST_NOTE = (
    "model.zip is Stable-Baselines3's format, which unpickles part of the file: load only "
    "models you trained or got from a trusted source"
)


def check_model_file(path: str | os.PathLike[str]) -> Path:
    """``path`` if it is a readable, undamaged SB3 model archive (nothing is unpickled).

    Raises:
        ConfigError: The file is missing, is not a zip archive (empty, truncated, another
            file), lacks SB3's members, or fails its checksums.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"model: {str(p)!r} does not exist; train the run first")
    hint = "; train the run again (or restore the file)"
    try:
        if not zipfile.is_zipfile(p):
            raise ConfigError(
                f"model: {str(p)!r} is not a Stable-Baselines3 model (not a zip archive: "
                f"empty, truncated or another file){hint}"
            )
        with zipfile.ZipFile(p) as archive:
            missing = [m for m in REQUIRED_MEMBERS if m not in archive.namelist()]
            if missing:
                raise ConfigError(
                    f"model: {str(p)!r} is not a complete Stable-Baselines3 model (no "
                    f"{', '.join(missing)} in the archive: truncated or another file){hint}"
                )
            bad = archive.testzip()  # CRC of every member: a truncated or altered archive
    except (OSError, zipfile.BadZipFile, EOFError) as exc:
        raise ConfigError(f"model: {str(p)!r} cannot be read ({exc}){hint}") from None
    if bad is not None:
        raise ConfigError(f"model: {str(p)!r} is damaged (bad checksum of {bad!r}){hint}")
    return p


def _run_field(path: str | os.PathLike[str], key: str, default: str) -> str:
    """A text field of the ``config.json`` beside ``path`` (``default`` when there is none)."""
    config = Path(path).parent / "config.json"
    try:
        data = json.loads(config.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return default
    value = data.get(key, default) if isinstance(data, dict) else default
    return value if isinstance(value, str) else default


def run_algo(path: str | os.PathLike[str]) -> str:
    """The ``algo`` of the run whose ``model.zip`` is ``path`` (``ppo`` when none is saved)."""
    return _run_field(path, "algo", "ppo")


def run_mode(path: str | os.PathLike[str]) -> str:
    """The constraint ``mode`` of the run whose ``model.zip`` is ``path`` (``none`` if unsaved)."""
    return _run_field(path, "mode", "none")


def learner_class(algo: str, mode: str = "none") -> Any:
    """The class a run of ``algo`` in ``mode`` trains, saves and loads.

    The table's class (:func:`ltlsafe.learners.algorithm_class`), except in mode
    ``lagrangian`` for a learner with a cost critic: its class of
    :data:`ltlsafe.rollout.cost_critic.LAGRANGIAN_LEARNERS` (imported only then).

    Raises:
        ConfigError: An unknown ``algo``, or its package is missing.
    """
    if mode == "lagrangian" and get_algorithm(algo).cost_critic:
        from ltlsafe.rollout.cost_critic import LAGRANGIAN_LEARNERS

        return LAGRANGIAN_LEARNERS[algo]
    return algorithm_class(algo)


def load_model(
    path: str | os.PathLike[str],
    *,
    env: Any = None,
    algo: str | None = None,
    mode: str | None = None,
) -> Any:
    """Load a model of the run's learner on the CPU, checked first; with ``env``, check it fits.

    Only load models from a trusted source (:data:`TRUST_NOTE`).

    Args:
        path: The ``model.zip``.
        env: The environment the model will act in (anything with ``observation_space``
            and ``action_space``, e.g. the run's ``ConstrainedVecEnv``); the model's
            spaces must equal its spaces.
        algo: The learner (an ``algo`` value); default :func:`run_algo`.
        mode: The run's constraint mode; default :func:`run_mode` (it decides the class of
            a Lagrangian SAC or TD3 run, :func:`learner_class`).

    Returns:
        The loaded model (``stable_baselines3.PPO`` for a PPO run).

    Raises:
        ConfigError: The file is damaged or not a model of the learner (see
            :func:`check_model_file`), SB3 cannot load it, or it does not fit ``env``.
    """
    p = check_model_file(path)
    name = run_algo(p) if algo is None else algo
    cls = learner_class(get_algorithm(name).name, run_mode(p) if mode is None else mode)
    try:
        model = cls.load(p, device="cpu")
    except Exception as exc:  # SB3/torch/pickle raise anything on a malformed archive
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise ConfigError(
            f"model: {str(p)!r} cannot be loaded as a {cls.__name__} model "
            f"({type(exc).__name__}: {reason[:200]})"
        ) from None
    if env is not None:
        _check_fits(p, model, env)
    return model


def _check_fits(path: Path, model: Any, env: Any) -> None:
    """The model's observation and action spaces must be the environment's."""
    for what, ours, theirs in (
        ("observations", model.observation_space, env.observation_space),
        ("actions", model.action_space, env.action_space),
    ):
        if _describe(ours) != _describe(theirs):
            raise ConfigError(
                f"model: {str(path)!r} was trained on {what} {_describe(ours)}, but the run's "
                f"config.json gives {_describe(theirs)} (are model.zip and config.json from "
                f"the same run?)"
            )


def _describe(space: Any) -> str:
    """A space by its kind and size (what a model's input and output layers depend on)."""
    kind = type(space).__name__
    if hasattr(space, "nvec"):
        return f"{kind}{list(map(int, space.nvec.reshape(-1)))}"
    if kind == "Discrete":
        return f"{kind}({int(space.n)})"
    return f"{kind}{tuple(space.shape)}"
