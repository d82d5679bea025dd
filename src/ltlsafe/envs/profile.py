"""Environment profiles: what the generic layers need to know about an environment.

The safety layer, training and verification are generic: they name no environment. Each
environment instead registers one frozen :class:`EnvProfile` next to its code (for the
built-ins, ``envs/serving/profile.py`` and ``envs/nuclear/profile.py``), which declares

* its names (the config name, ``serving``, and the Gymnasium id) and its batched core;
* its safety labels and which recorded columns become DTMC reward structures;
* its default spec and penalty coefficient;
* its default property set (each property's Monte Carlo estimate comes from its text);
* the names of its evaluation summary metrics;
* whether an exact transition model exists, and which option is the step limit.

A new environment is one profile and one :func:`register_profile` call; no library module
changes (``tests/test_third_environment.py`` does exactly that).

Columns are named as in the trajectory schema (:mod:`ltlsafe.rundir.trajectories`): an
extra by its own name (``battery_used``), a label as ``label:<name>``.
"""

from __future__ import annotations

import difflib
import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from string import Template
from typing import Any

from ltlsafe.errors import ConfigError

#: The end of an episode in every DTMC the toolkit builds: trajectory chains have an
#: absorbing ``cut`` state for truncated episodes, induced chains an empty ``cut`` label.
EPISODE_END = '("done" | "cut")'


@dataclass(frozen=True)
class DefaultProperty:
    """One property of an environment's default set.

    Attributes:
        name: Key in ``verify.json`` (``steps``, ``no_collision``, …).
        template: PRISM property text; ``$end`` stands for :data:`EPISODE_END` and ``$horizon``
            for the step limit (``P=? [F<=$horizon "done"]``).
    """

    name: str
    template: str

    def text(self, horizon: int) -> str:
        """The property text for step limit ``horizon``."""
        return Template(self.template).substitute(end=EPISODE_END, horizon=int(horizon))


@dataclass(frozen=True)
class EnvProfile:
    """The facts about one environment that the generic layers read.

    Attributes:
        name: The config name (``env: serving``).
        gym_id: The registered Gymnasium id (``ltlsafe/ServingRobots-v0``); configs accept it too.
        core: ``module:Class`` of the batched core, constructed as ``Class(num_envs, **options)``.
        default_spec: The LTL safety spec used when a config leaves ``spec`` empty.
        penalty_coef: Reward subtracted per violation in mode ``penalty`` when unset.
        shaping: Default weight of potential-based shaping during training (the core's
            ``potential()``; 0 = none).
        safety_labels: Labels that mark unsafe steps. A DTMC state built from several visits
            carries such a label when *any* visit had it (conservative), and the label exists
            in every DTMC of the environment (all false when never seen).
        rewards: DTMC reward structure name → recorded column (``battery`` → ``battery_used``,
            ``collisions`` → ``label:collision``), in addition to ``steps`` and ``cost``.
        properties: The default property set (the run's spec is added by the verifier).
        summary_metrics: ``eval/summary.json`` metric name → column summed per episode.
        model: ``module:Class`` of the exact transition model (constructed with the
            environment options), or ``module:function`` returning an
            :class:`~ltlsafe.envs.explicit_model.ExplicitModel`, or ``None`` when the
            environment has none.
        policy: ``module:Class`` of the environment's own SB3 policy (an
            ``ActorCriticPolicy`` subclass taking ``env_options``), used when a config
            names none; ``None`` = SB3's ``MlpPolicy``.
        reference_policies: Policy name → ``module:Class`` of a scripted policy, built as
            ``Class(**options)`` and called as ``policy(obs (N, d)) -> actions (N, m)``
            (``ltlsafe evaluate --policy NAME``): what the environment allows, to measure
            agents by.
        steps_lower_bound: ``module:function`` called as ``f(seeds, **options)``, giving per
            seed a number of steps no policy can complete that episode in fewer than.
        horizon_option: The option that is the step limit.
        default_horizon: Its default value.
        abstractions: Named state abstractions of the environment's trajectories: name →
            form of :mod:`ltlsafe.verify.build.abstraction` (``grid:2@0-5:obs+labels:collision``).
            ``verify --validate`` scores them beside the generic ones, and
            ``verify --abstraction NAME`` accepts the name.
        step_bounds: ``module:function`` called as ``f(**options)``, giving recorded column →
            the largest value it takes in one step (e.g. ``battery_used``): the range that
            makes an expected total a *bounded* expectation for statistical model checking
            (``verify --smc``); ``None`` = none known (Boolean labels and ``steps`` need none).
    """

    name: str
    gym_id: str
    core: str
    default_spec: str
    penalty_coef: float = 1.0
    shaping: float = 0.0
    safety_labels: tuple[str, ...] = ()
    rewards: Mapping[str, str] = field(default_factory=dict)
    properties: tuple[DefaultProperty, ...] = ()
    summary_metrics: Mapping[str, str] = field(default_factory=dict)
    model: str | None = None
    policy: str | None = None
    reference_policies: Mapping[str, str] = field(default_factory=dict)
    steps_lower_bound: str | None = None
    horizon_option: str = "max_steps"
    default_horizon: int = 200
    abstractions: Mapping[str, str] = field(default_factory=dict)
    step_bounds: str | None = None
    config_options: tuple[str, ...] = ()

    @property
    def has_model(self) -> bool:
        """Whether an exact transition model exists (``verify --induced`` needs one)."""
        return self.model is not None

    def make_core(self, num_envs: int, options: Mapping[str, Any] | None = None) -> Any:
        """The batched core with ``num_envs`` copies and the given options.

        Raises:
            ConfigError: An option the environment does not know (the message names it).
        """
        cls = _load(self.core)
        try:
            return cls(int(num_envs), **dict(options or {}))
        except TypeError as exc:  # an unknown keyword reaches the constructor
            raise ConfigError(f"env_options: {exc}") from exc

    def core_options(self, config: Mapping[str, Any]) -> dict[str, Any]:
        """The core's options in a training config (mapping): ``env_options`` and the
        :attr:`config_options` fields it sets."""
        out = dict(config.get("env_options") or {})
        for name in self.config_options:
            if name in config:
                out[name] = config[name]
        return out

    def make_env(
        self, options: Mapping[str, Any] | None = None, render_mode: str | None = None
    ) -> Any:
        """One Gymnasium environment under the given options (pictures, an episode GIF)."""
        import gymnasium

        return gymnasium.make(self.gym_id, render_mode=render_mode, **dict(options or {}))

    def model_available(self, options: Mapping[str, Any] | None = None) -> bool:
        """Whether an exact model exists under the given options (a Gymnasium profile also
        reads the config's ``model`` hook)."""
        return self.has_model

    def make_model(self, options: Mapping[str, Any] | None = None) -> Any:
        """The exact transition model under the given options.

        ``model`` may also name a function returning an
        :class:`~ltlsafe.envs.explicit_model.ExplicitModel`; it is then wrapped as an
        :class:`~ltlsafe.envs.explicit_model.ExplicitTransitionModel` (with the step counter
        when the model has a step limit).

        Raises:
            ConfigError: The environment has no model.
        """
        if self.model is None:
            raise ConfigError(f"environment {self.name!r} has no exact transition model")
        from ltlsafe.envs.explicit_model import as_transition_model

        return as_transition_model(_load(self.model)(**dict(options or {})))

    def make_policy(self, name: str, options: Mapping[str, Any] | None = None) -> Any:
        """The reference policy ``name`` under the given environment options.

        Raises:
            ConfigError: The environment has no such policy (the message lists them).
        """
        if name not in self.reference_policies:
            known = ", ".join(self.reference_policies) or "none"
            raise ConfigError(
                f"policy: environment {self.name!r} has no reference policy {name!r}; it has: "
                f"{known}"
            )
        return _load(self.reference_policies[name])(**dict(options or {}))

    def lower_bound(self, seeds: Any, options: Mapping[str, Any] | None = None) -> Any:
        """Per seed, the steps no policy can complete the episode in fewer than (or ``None``)."""
        if self.steps_lower_bound is None:
            return None
        return _load(self.steps_lower_bound)(seeds, **dict(options or {}))

    def step_bound_values(self, options: Mapping[str, Any] | None = None) -> dict[str, float]:
        """Recorded column → its largest value in one step, under the given options."""
        if self.step_bounds is None:
            return {}
        return {str(k): float(v) for k, v in _load(self.step_bounds)(**dict(options or {})).items()}

    def horizon(self, options: Mapping[str, Any] | None = None) -> int:
        """The step limit under the given options."""
        return int((options or {}).get(self.horizon_option, self.default_horizon))

    def default_properties(self, horizon: int) -> list[tuple[str, str]]:
        """``(name, text)`` of each default property for step limit ``horizon``."""
        return [(p.name, p.text(horizon)) for p in self.properties]


def _load(target: str) -> Any:
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


_PROFILES: dict[str, EnvProfile] = {}
#: Functions ``env -> EnvProfile | None`` asked, in order, about a name no profile has.
_RESOLVERS: list[Callable[[str], EnvProfile | None]] = []


def register_resolver(resolver: Callable[[str], EnvProfile | None]) -> None:
    """Let ``resolver`` build the profile of a name no profile is registered under (the
    generic Gymnasium profile, ``gym:ID``); what it returns is registered."""
    if resolver not in _RESOLVERS:
        _RESOLVERS.append(resolver)


def register_profile(profile: EnvProfile) -> EnvProfile:
    """Make ``profile`` known under its name and its Gymnasium id (re-registering replaces)."""
    _PROFILES[profile.name] = profile
    _PROFILES[profile.gym_id] = profile
    return profile


def profile_names() -> tuple[str, ...]:
    """The config names of every registered environment, in registration order."""
    return tuple(dict.fromkeys(p.name for p in _PROFILES.values()))


def find_profile(env: str) -> EnvProfile | None:
    """The profile registered under a config name or Gymnasium id, or ``None``.

    A name no profile has is offered to the resolvers (:func:`register_resolver`).
    """
    found = _PROFILES.get(str(env))
    if found is None:
        for resolver in _RESOLVERS:
            made = resolver(str(env))
            if made is not None:
                _PROFILES[str(env)] = made
                _PROFILES.setdefault(made.gym_id, made)
                return made
    return found


def get_profile(env: str) -> EnvProfile:
    """The profile registered under a config name or Gymnasium id.

    Raises:
        ConfigError: No such environment; the message lists the known ones.
    """
    profile = find_profile(env)
    if profile is None:
        names = profile_names()
        close = difflib.get_close_matches(str(env), list(_PROFILES), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ConfigError(
            f"env: unknown environment {env!r}{hint}; allowed: {', '.join(names)}, or "
            "gym:<Gymnasium id> (any registered Gymnasium environment)"
        )
    return profile
