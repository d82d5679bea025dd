"""The profile of a Gymnasium environment the registry does not know, built on first use.

A config's ``env: gym:MiniGrid-LavaGapS7-v0`` (or a bare Gymnasium id such as
``highway-fast-v0`` that no profile claims) resolves to a :class:`GymProfile`, registered
under that string: the generic layers read it like a built-in profile. It knows no more than
any Gymnasium environment tells: no default spec (the config gives one), no reward
structures beyond ``steps`` and ``cost`` (the generic property set: expected steps, expected
cost, P(done), P(done ≤ k) and P(spec)). Its exact model, where there is one, is read from
the environment (a toy-text ``P`` table, a transition matrix) or from the config's ``model``
hook (:mod:`ltlsafe.envs.generic.models`). The core is
:class:`~ltlsafe.envs.generic.core.GymCore`, built from the config fields listed in
:data:`CONFIG_OPTIONS`; the step limit is read from the environment (its ``TimeLimit``, a
``max_steps`` attribute, or ``duration × policy_frequency`` as highway-env configures it).
"""

from __future__ import annotations

import dataclasses
import json
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ltlsafe.envs.profile import EnvProfile
from ltlsafe.errors import ConfigError

#: A config's ``env`` prefix for a Gymnasium id.
GYM_PREFIX = "gym:"
#: The config fields a generic core takes as its options.
CONFIG_OPTIONS = ("env_kwargs", "wrappers", "labelling", "vec_env", "shield_simulate", "model")
#: The options that only the exact model reads (not the core, not the single env).
MODEL_OPTIONS = ("model",)
#: The core option derived from the config's spec: its atoms (see ``GymCore``'s ``atoms``).
ATOMS_OPTION = "atoms"
#: Step limit when the environment declares none.
FALLBACK_HORIZON = 1000
_HORIZONS: dict[str, int] = {}
_HAS_MODEL: dict[str, bool] = {}


@dataclass(frozen=True)
class GymProfile(EnvProfile):
    """An :class:`EnvProfile` whose core, step limit and single env come from Gymnasium."""

    def make_core(self, num_envs: int, options: Mapping[str, Any] | None = None) -> Any:
        """The :class:`~ltlsafe.envs.generic.core.GymCore` of ``num_envs`` copies."""
        from ltlsafe.envs.generic.core import GymCore

        opts = _core_kwargs(options, drop=MODEL_OPTIONS)
        return GymCore(int(num_envs), env_id=self.gym_id, **opts)

    def core_options(self, config: Mapping[str, Any]) -> dict[str, Any]:
        """The Gymnasium fields of ``config``, and the atoms of its spec."""
        out = super().core_options(config)
        atoms = spec_atoms(str(config.get("spec") or ""))
        if atoms:
            out[ATOMS_OPTION] = atoms
        return out

    def make_env(
        self, options: Mapping[str, Any] | None = None, render_mode: str | None = None
    ) -> Any:
        """One labelled, flattened copy (what a trained model acts in)."""
        from ltlsafe.envs.generic.single import make_env

        opts = _core_kwargs(options, drop=("vec_env", *MODEL_OPTIONS))
        return make_env(self.gym_id, render_mode=render_mode, **opts)

    @property
    def has_model(self) -> bool:
        """Whether the environment itself has an exact model (a ``P`` table or a transition
        matrix; a config's ``model`` hook is :meth:`model_available`)."""
        if self.gym_id not in _HAS_MODEL:
            from ltlsafe.envs.generic.models import model_kind
            from ltlsafe.envs.generic.single import gym_make

            try:
                env = gym_make(self.gym_id)
            except ConfigError:
                return False
            try:
                _HAS_MODEL[self.gym_id] = model_kind(env) is not None
            finally:
                env.close()
        return _HAS_MODEL[self.gym_id]

    def model_available(self, options: Mapping[str, Any] | None = None) -> bool:
        """Whether an exact model exists under ``options`` (the config's ``model`` hook, or
        the environment's own)."""
        return bool(str((options or {}).get("model") or "").strip()) or self.has_model

    def make_model(self, options: Mapping[str, Any] | None = None) -> Any:
        """The exact model under ``options``, with the step counter when there is a step
        limit (:class:`~ltlsafe.envs.explicit_model.ExplicitTransitionModel`).

        Raises:
            ConfigError: no model (the message says how to name one), or a malformed one.
        """
        from ltlsafe.envs.explicit_model import ExplicitTransitionModel
        from ltlsafe.envs.generic.models import gym_model

        return ExplicitTransitionModel(gym_model(self.gym_id, _core_kwargs(options)))

    def horizon(self, options: Mapping[str, Any] | None = None) -> int:
        """The environment's step limit under ``env_kwargs`` and ``wrappers``."""
        opts = _core_kwargs(options)
        key = json.dumps([self.gym_id, opts.get("env_kwargs"), opts.get("wrappers")], default=str)
        if key not in _HORIZONS:
            _HORIZONS[key] = probe_horizon(self.gym_id, opts)
        return _HORIZONS[key]


def spec_atoms(spec: str) -> tuple[str, ...]:
    """The Boolean atoms ``spec`` reads, sorted (none for an empty or malformed spec)."""
    from ltlsafe.errors import LtlsafeError
    from ltlsafe.logic import parse
    from ltlsafe.logic.syntax import Atom

    if not spec.strip():
        return ()
    try:
        formula = parse(spec)
    except LtlsafeError:  # the spec check reports it, naming the field
        return ()
    names: set[str] = set()
    stack: list[Any] = [formula]
    while stack:
        node = stack.pop()
        if isinstance(node, Atom):
            names.add(node.name)
        elif dataclasses.is_dataclass(node):
            stack.extend(getattr(node, f.name) for f in dataclasses.fields(node))
        elif isinstance(node, (tuple, list)):
            stack.extend(node)
    return tuple(sorted(names))


def _core_kwargs(options: Mapping[str, Any] | None, drop: tuple[str, ...] = ()) -> dict[str, Any]:
    opts = {k: v for k, v in (options or {}).items() if k not in drop}
    unknown = sorted(set(opts) - {*CONFIG_OPTIONS, ATOMS_OPTION})
    if unknown:
        raise ConfigError(
            f"env_options: a Gymnasium environment takes no env_options ({', '.join(unknown)}); "
            "its gymnasium.make arguments go in env_kwargs"
        )
    return opts


def probe_horizon(env_id: str, options: Mapping[str, Any]) -> int:
    """The step limit of one copy of ``env_id`` (see the module docstring)."""
    from ltlsafe.envs.generic.single import apply_wrappers, gym_make

    env = apply_wrappers(gym_make(env_id, options.get("env_kwargs")), options.get("wrappers") or ())
    try:
        if env.spec is not None and env.spec.max_episode_steps:
            return int(env.spec.max_episode_steps)
        unwrapped = env.unwrapped
        steps = getattr(unwrapped, "max_steps", None)
        if isinstance(steps, int) and steps > 0:
            return steps
        config = getattr(unwrapped, "config", None)  # highway-env: seconds × decisions/s
        if isinstance(config, Mapping) and "duration" in config:
            return int(round(float(config["duration"]) * float(config.get("policy_frequency", 1))))
        return FALLBACK_HORIZON
    finally:
        env.close()


_GYM_ID = re.compile(r"^(?:[\w.]+:)?[\w./-]+-v\d+$")


def gym_profile(env: str) -> GymProfile | None:
    """The profile of ``env`` when it names a Gymnasium environment, else ``None``.

    ``gym:ID`` always does (an id Gymnasium does not know is an error when the core is
    built); a bare ``ID`` does when Gymnasium knows it (after importing the packages of
    :data:`~ltlsafe.envs.generic.single.KNOWN_PACKAGES`).
    """
    text = str(env)
    if text.startswith(GYM_PREFIX):
        gym_id = text[len(GYM_PREFIX) :]
    elif _GYM_ID.match(text):
        from ltlsafe.envs.generic.single import ensure_registered

        try:
            ensure_registered(text)
        except ConfigError:
            return None
        gym_id = text
    else:
        return None
    if not gym_id:
        return None
    return GymProfile(
        name=text,
        gym_id=gym_id,
        core="ltlsafe.envs.generic.core:GymCore",
        default_spec="",
        config_options=CONFIG_OPTIONS,
        default_horizon=FALLBACK_HORIZON,
    )
