"""The one configuration of a training run: a validated dataclass, loadable from YAML.

A run is fully described by a :class:`TrainConfig`: the environment and its options, the LTL
spec, the constraint mode and its options, the PPO settings and the seed. It is read from a
YAML (or JSON) mapping, overridden by ``--set key=value`` (dotted keys reach into
``env_options``: ``--set env_options.max_steps=100``), validated *before* any training, and
saved into the run directory as ``config.json`` (from which it loads back unchanged).

Each field's docstring below is its documentation; ``ltlsafe train --help`` prints them.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import json
import math
import os
import typing
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pydantic
import yaml

from ltlsafe.envs.profile import EnvProfile, get_profile
from ltlsafe.errors import ConfigError, LtlsafeError
from ltlsafe.learners import ROLLOUT_FIELDS, check_fields, check_support, get_algorithm, space_kind
from ltlsafe.limits import check_copies, check_rollout
from ltlsafe.safety.constraint import MODES
from ltlsafe.safety.lagrangian import DEFAULT_COST_LIMIT, DEFAULT_INITIAL, DEFAULT_LR
from ltlsafe.safety.model_shield import check_shield_kind
from ltlsafe.yamlfile import load_yaml

#: The largest seed numpy's global generator (and so SB3's ``set_random_seed``) accepts.
MAX_SEED = 2**32 - 1
#: Checks of fields a higher layer reads (``abstraction``, read by ``ltlsafe verify``):
#: field → function(value, config) raising :class:`ConfigError`. That layer registers them on import
#: (``ltlsafe.verify``), and :meth:`TrainConfig.check_environment` runs them before training.
FIELD_CHECKS: dict[str, Callable[[Any, Any], Any]] = {}


@dataclass
class TrainConfig:
    """Everything that determines a training run (same config + seed → same results)."""

    env: str = "serving"
    """Environment: ``serving`` (Serving Robots, paper §3.3.1), ``nuclear`` (Nuclear Plant, §5), or another registered profile (a name or Gymnasium id)."""

    env_options: dict[str, Any] = field(default_factory=dict)
    """Options of the environment's core (e.g. ``max_steps``); validated by the environment."""

    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Gymnasium environments (``env: gym:ID``): keyword arguments of ``gymnasium.make`` (e.g. ``max_episode_steps``, ``render_mode``)."""

    wrappers: list[Any] = field(default_factory=list)
    """Gymnasium environments: wrappers applied in order, each ``module:Class`` or ``{module:Class: {kwargs}}`` (MiniGrid: ``minigrid.wrappers:ImgObsWrapper``)."""

    labelling: str = ""
    """Gymnasium environments: ``module:function`` called as ``(obs, action, info)`` (and ``env=`` the unwrapped env when it takes one) → ``{label: bool | number}``; empty = ``info["labels"]``, else info's Boolean and numeric entries."""

    abstraction: str = ""
    """Default state abstraction of ``ltlsafe verify`` for this run: a form (``exact``, ``labels``, ``grid:…``, ``bins:N`` for continuous observations) or ``module:function`` (trajectory table → one integer key per step); empty = ``exact``."""

    vec_env: str = "dummy"
    """Gymnasium environments: SB3's ``dummy`` (DummyVecEnv, one process) or ``subproc`` (SubprocVecEnv, a process per copy)."""

    shield_simulate: bool = False
    """Gymnasium environments in mode ``shield`` without ``predict_labels``: predict a candidate action's labels by stepping a copy (the env's clone/restore, else copy.deepcopy); only right for deterministic environments."""

    model: str = ""
    """Gymnasium environments: ``module:function`` called with the unwrapped environment, returning an ``ltlsafe.envs.explicit_model.ExplicitModel`` (the exact model ``verify --induced`` and ``ltlsafe optimal`` use); empty = the environment's own table ``P`` or transition matrix, when it has one."""

    spec: str = ""
    """LTL safety spec over the environment's labels; empty = the environment's default (the paper's ``G !collision`` / ``G !exceed``)."""

    mode: str = "none"
    """Constraint mode: ``none`` (monitor only), ``penalty``, ``lagrangian`` or ``shield``."""

    penalty_coef: float | None = None
    """Penalty per violation in mode ``penalty``; empty = the environment's default (serving 1.0, nuclear 0.01)."""

    lagrangian_init: float = DEFAULT_INITIAL
    """Initial Lagrange multiplier λ (≥ 0) in mode ``lagrangian`` (OmniSafe's default)."""

    lagrangian_lr: float = DEFAULT_LR
    """Learning rate of λ: λ ← max(0, λ + lr·(mean episode cost − cost_limit)) before each PPO update (SAC, TD3: after each train_freq rollout in which episodes finished)."""

    cost_limit: float = DEFAULT_COST_LIMIT
    """Budget d on the mean cost per episode in mode ``lagrangian`` (0 = the spec is a hard constraint)."""

    shield_tiebreak: str = "policy"
    """How the shield breaks ties between equally close safe actions: ``policy`` (most probable) or ``fixed`` (fixed order)."""

    shaping: float | None = None
    """Weight w of potential-based shaping: the learner gets r + w·(γ·Φ(s′) − Φ(s)) with PPO's γ, for environments whose core has potential() (Serving Robots); empty = the environment's default (serving 0.5, others 0). Reported rewards never include it."""

    product_obs: bool = False
    """Append the monitor's automaton state (one-hot) to the observation (product MDP)."""

    total_timesteps: int = 80_000
    """Environment steps to train for (summed over the parallel copies)."""

    learning_rate: float = 6e-4
    """PPO (Adam) learning rate (> 0); the paper's best serving run used 6e-4."""

    seed: int = 0
    """Seed of torch, numpy and the environment copies (copy i gets seed + i)."""

    n_envs: int = 32
    """Environment copies stepped together by the batched core (32 × 32: 78 PPO updates in 80k steps)."""

    n_steps: int = 32
    """Rollout length per copy; a rollout is n_envs × n_steps samples."""

    batch_size: int = 512
    """PPO minibatch size (≤ n_envs × n_steps)."""

    n_epochs: int = 5
    """PPO epochs over each rollout."""

    gamma: float = 0.95
    """Discount factor (0.95 learns Serving Robots at 80k steps better than SB3's 0.99; BENCHMARKS.md)."""

    gae_lambda: float = 0.95
    """GAE λ."""

    clip_range: float = 0.2
    """PPO clipping range."""

    ent_coef: float = 0.0
    """Entropy bonus coefficient."""

    vf_coef: float = 0.5
    """Value-loss coefficient."""

    max_grad_norm: float = 0.5
    """Gradient clipping norm."""

    net_arch: list[int] = field(default_factory=lambda: [64, 64])
    """Hidden layer sizes of the policy and value MLPs (``policy: MlpPolicy``)."""

    policy: str = ""
    """SB3 policy: ``MlpPolicy``, ``module:Class`` (an ``ActorCriticPolicy`` subclass), or empty = the environment's own (Serving Robots: ltlsafe.envs.serving.policy:ServingPolicy; others MlpPolicy)."""

    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    """Extra keyword arguments of the policy class (SB3's ``policy_kwargs``; saved with the model)."""

    progress_bar: bool = True
    """Show a progress bar while training."""

    tensorboard: bool = True
    """Write TensorBoard logs into the run's ``tb/`` folder (only when tensorboard is installed)."""

    algo: str = "ppo"
    """Learner: ``ppo``, ``a2c``, ``trpo``, ``maskable_ppo`` (on-policy), ``sac``, ``td3``, ``tqc``, ``dqn``, ``qrdqn`` (off-policy); the PPO fields above apply only where the learner has them (docs/own_env.md, Learners)."""

    algo_kwargs: dict[str, Any] = field(default_factory=dict)
    """The learner's own keyword arguments (e.g. ``buffer_size``, ``learning_starts``, ``train_freq`` for SAC), passed to its class and saved with the run."""

    shield_projection: str = ""
    """Box actions in mode ``shield``: ``module:function`` called as ``(obs (R, d), actions (R, m)) -> (R, m)`` repairing unsafe actions; its output is the shield's first candidate."""

    safe_action: str = ""
    """Box actions in mode ``shield``: ``module:function`` ``(obs, actions) -> actions`` giving a fallback action, checked with the other candidates."""

    shield_candidates: int = 32
    """Box actions in mode ``shield``: Gaussian candidates drawn around an unsafe action (seeded), the closest safe one executed."""

    shield_kind: str = "one_step"
    """Mode ``shield``: ``one_step`` (block actions whose next step would count a violation), ``model`` (block actions whose least probability of a violation within the episode exceeds ``shield_delta``, from the environment's exact model) or ``lookahead`` (block actions with no violation-free continuation of ``shield_horizon`` steps, searched on simulated copies: ``shield_simulate``)."""

    shield_delta: float = 0.0
    """``shield_kind: model``: the per-state risk bound δ in [0, 1]; 0 = the almost-sure safe region."""

    shield_horizon: int | str | None = None
    """How far the shield looks. ``shield_kind: model``: the risk counted within ``episode`` (the default: the model's step limit, when it carries one) or over an ``unbounded`` continuation (the step counter dropped, so waiting for the time limit does not count as safe). ``shield_kind: lookahead``: steps k searched per action, its own included (≥ 1; 1 = the one-step check; empty = 3)."""

    # --- construction -------------------------------------------------------------------

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Names of every config key, in declaration order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TrainConfig:
        """Build and validate a config from a mapping; unknown keys raise :class:`ConfigError`."""
        if not isinstance(data, Mapping):
            raise ConfigError(
                f"config: expected a mapping of keys to values, got {type(data).__name__}"
            )
        names = cls.field_names()
        for key in data:
            if key not in names:
                close = difflib.get_close_matches(str(key), names, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise ConfigError(
                    f"config: unknown key {key!r}{hint}; allowed keys: {', '.join(names)}"
                )
        values = {k: _coerce(k, v) for k, v in data.items()}
        config = cls(**values)
        config.validate()
        return config

    @classmethod
    def load(cls, path: str | Path, overrides: Iterable[str] = ()) -> TrainConfig:
        """Load a YAML/JSON config file and apply ``key=value`` overrides.

        A sweep file (it has ``base`` and ``grid``) gives its ``base`` block: one run of the
        experiment (``ltlsafe train --config configs/minigrid_lavagap.yaml``).
        """
        data = read_config_file(path)
        if isinstance(data.get("base"), dict) and "grid" in data:
            data = data["base"]
        return cls.from_dict(apply_overrides(data, overrides))

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready copy (the inverse of :meth:`from_dict`)."""
        return json.loads(json.dumps(dataclasses.asdict(self)))

    def replace(self, **changes: Any) -> TrainConfig:
        """A validated copy with some fields changed."""
        return type(self).from_dict({**self.to_dict(), **changes})

    # --- derived values -----------------------------------------------------------------

    @property
    def profile(self) -> EnvProfile:
        """The environment's profile (raises :class:`ConfigError` for an unknown ``env``)."""
        return get_profile(self.env)

    @property
    def resolved_spec(self) -> str:
        """The spec in use (the environment's default when ``spec`` is empty)."""
        return self.spec.strip() or self.profile.default_spec

    @property
    def env_id(self) -> str:
        """The Gymnasium id of the environment."""
        return self.profile.gym_id

    @property
    def resolved_penalty_coef(self) -> float:
        """The penalty coefficient in use (the environment's default when unset)."""
        return self.profile.penalty_coef if self.penalty_coef is None else self.penalty_coef

    @property
    def resolved_policy(self) -> str:
        """The policy in use: ``MlpPolicy`` or ``module:Class``."""
        return self.policy.strip() or self.profile.policy or "MlpPolicy"

    @property
    def resolved_shaping(self) -> float:
        """The shaping weight in use (the environment's default when unset)."""
        return self.profile.shaping if self.shaping is None else self.shaping

    @property
    def core_options(self) -> dict[str, Any]:
        """The options the environment's core is built with (``env_options``, and the
        Gymnasium fields for a ``gym:`` environment)."""
        return self.profile.core_options(self.to_dict())

    @property
    def horizon(self) -> int:
        """The environment's step limit under its options."""
        return self.profile.horizon(self.core_options)

    # --- validation ---------------------------------------------------------------------

    def validate(self) -> None:
        """Check every field's range; raises :class:`ConfigError` naming the field."""
        profile = get_profile(self.env)  # an unknown environment names the known ones
        self._validate_gym_fields(profile)
        if self.mode not in MODES:
            close = difflib.get_close_matches(self.mode, MODES, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(
                f"mode: unknown constraint mode {self.mode!r}{hint}; allowed: {', '.join(MODES)}"
            )
        if isinstance(self.shield_horizon, str) and self.shield_horizon.strip().isdigit():
            self.shield_horizon = int(self.shield_horizon)  # `--set shield_horizon=4` is text
        check_shield_kind(
            self.shield_kind, self.shield_delta, self.shield_horizon, self.shield_simulate
        )
        if self.shield_tiebreak not in ("policy", "fixed"):
            raise ConfigError(
                f"shield_tiebreak: unknown value {self.shield_tiebreak!r}; allowed: policy, fixed"
            )
        _positive("learning_rate", self.learning_rate)
        for name in ("lagrangian_init", "lagrangian_lr", "cost_limit", "ent_coef", "vf_coef"):
            _non_negative(name, getattr(self, name))
        if self.penalty_coef is not None:
            _non_negative("penalty_coef", self.penalty_coef)
        if self.shaping is not None:
            _non_negative("shaping", self.shaping)
        for name in ("total_timesteps", "n_envs", "n_steps", "batch_size", "n_epochs"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name}: must be an integer >= 1, got {getattr(self, name)!r}")
        check_copies("n_envs", self.n_envs)
        check_rollout(self.n_envs, self.n_steps)
        self._validate_algo()
        for name in ("shield_projection", "safe_action"):
            value = getattr(self, name).strip()
            if value and ":" not in value:
                raise ConfigError(f"{name}: expected module:function, got {value!r}")
        if self.shield_candidates < 0:
            raise ConfigError(f"shield_candidates: must be >= 0, got {self.shield_candidates!r}")
        if self.batch_size < 2:
            # PPO normalises advantages within a minibatch: one sample has no spread
            # (SB3 asserts batch_size > 1).
            raise ConfigError(f"batch_size: must be an integer >= 2, got {self.batch_size!r}")
        learner = get_algorithm(self.algo)
        if (
            learner.on_policy
            and "batch_size" in learner.fields
            and (self.batch_size > self.n_envs * self.n_steps)
        ):
            raise ConfigError(
                f"batch_size: {self.batch_size} is larger than a rollout "
                f"(n_envs × n_steps = {self.n_envs * self.n_steps})"
            )
        if learner.on_policy and self.n_envs * self.n_steps < 2:
            raise ConfigError("n_steps: a rollout needs at least 2 samples (n_envs × n_steps >= 2)")
        for name in ("gamma", "gae_lambda"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ConfigError(f"{name}: must lie in [0, 1], got {value!r}")
        _positive("clip_range", self.clip_range)
        _positive("max_grad_norm", self.max_grad_norm)
        if not self.net_arch or any(int(h) < 1 for h in self.net_arch):
            raise ConfigError(
                f"net_arch: must be a non-empty list of positive sizes, got {self.net_arch!r}"
            )
        if not 0 <= self.seed <= MAX_SEED:
            # numpy's and SB3's global seeding take 32-bit seeds only.
            raise ConfigError(f"seed: must lie in [0, {MAX_SEED}] (2**32 - 1), got {self.seed!r}")
        if not isinstance(self.env_options, dict):
            raise ConfigError("env_options: must be a mapping of option names to values")
        policy = self.policy.strip()
        if policy and policy != "MlpPolicy" and ":" not in policy:
            raise ConfigError(
                f"policy: expected MlpPolicy or module:Class (an SB3 ActorCriticPolicy), got "
                f"{policy!r}"
            )

    def _validate_algo(self) -> None:
        """The learner exists and takes every PPO field set away from its default."""
        if not isinstance(self.algo_kwargs, dict):
            raise ConfigError("algo_kwargs: must be a mapping of the learner's arguments")
        defaults = {f.name: f.default for f in dataclasses.fields(TrainConfig)}
        values = {name: getattr(self, name) for name in ROLLOUT_FIELDS}
        check_fields(self.algo, values, defaults, self.algo_kwargs)

    def _validate_gym_fields(self, profile: EnvProfile) -> None:
        """The Gymnasium fields: only for a ``gym:`` environment, each of the right form."""
        from ltlsafe.envs.generic.hooks import wrapper_specs

        given = {
            "env_kwargs": bool(self.env_kwargs),
            "wrappers": bool(self.wrappers),
            "labelling": bool(self.labelling.strip()),
            "vec_env": self.vec_env != "dummy",
            "shield_simulate": self.shield_simulate,
            "model": bool(self.model.strip()),
        }
        for name, used in given.items():
            if used and name not in profile.config_options:
                raise ConfigError(
                    f"{name}: only a Gymnasium environment (env: gym:<id>) takes {name}; "
                    f"{self.env!r} takes env_options"
                )
        if self.vec_env not in ("dummy", "subproc"):
            raise ConfigError(f"vec_env: unknown value {self.vec_env!r}; allowed: dummy, subproc")
        if not isinstance(self.env_kwargs, dict):
            raise ConfigError("env_kwargs: must be a mapping of gymnasium.make arguments")
        wrapper_specs("wrappers", self.wrappers)
        for name in ("labelling", "abstraction", "model"):
            value = getattr(self, name).strip()
            if name in ("labelling", "model") and value and ":" not in value:
                raise ConfigError(f"{name}: expected module:function, got {value!r}")
        if profile.config_options and self.env_options:
            raise ConfigError(
                "env_options: a Gymnasium environment takes no env_options; its "
                "gymnasium.make arguments go in env_kwargs"
            )
        if not self.resolved_spec:
            raise ConfigError(
                f"spec: environment {self.env!r} has no default spec; give one over its labels "
                "(e.g. spec: 'G !lava')"
            )

    def check_environment(self) -> tuple[str, ...]:
        """Build the environment once and compile the spec; returns the environment's labels.

        Raises:
            ConfigError: When the environment rejects an option, the spec does not parse,
                the spec names an atom the environment does not label, a field of
                :data:`FIELD_CHECKS` is malformed, or the environment would draw every step
                in a window (``render_mode: human``).
        """
        from ltlsafe.safety.constraint import compile_spec

        for name, check in FIELD_CHECKS.items():
            value = getattr(self, name)
            if value not in ("", None):
                check(value, self)
        if self.env_kwargs.get("render_mode") == "human":
            raise ConfigError(
                "env_kwargs: render_mode 'human' draws every step of every copy in a window "
                "(about 7 steps/s on FrozenLake): leave it out to train (the report draws "
                "its own rgb_array frames)"
            )
        core = make_core(self, num_envs=1)
        try:
            labels = tuple(core.label_names)
            source = getattr(core, "label_source", None)
            kind = space_kind(core.single_action_space)
            check_support(self.algo, action_space=kind, mode=self.mode)
            one_step = self.shield_kind == "one_step"
            if self.mode == "shield" and one_step and getattr(core, "predict_labels", None) is None:
                message = getattr(core, "no_predictor_message", None)
                if message:
                    raise ConfigError(message)
        finally:
            if callable(getattr(core, "close", None)):
                core.close()
        spec = self.resolved_spec
        try:
            monitor = compile_spec(spec)
        except LtlsafeError as exc:
            raise ConfigError(f"spec: {exc}") from exc
        missing = [a for a in monitor.atoms if a not in labels]
        if missing:
            by = source or f"environment {self.env!r}"
            raise ConfigError(
                f"spec: {spec!r} reads {', '.join(map(repr, missing))}, which {by} does not "
                f"label; labels available: {', '.join(labels) or 'none'}"
            )
        return labels


def load_run_config(run_dir: str | os.PathLike[str]) -> TrainConfig:
    """The :class:`TrainConfig` saved in ``run_dir/config.json``."""
    from ltlsafe.rundir import RunDir

    return TrainConfig.from_dict(RunDir(run_dir).read_config())


def make_core(config: TrainConfig, num_envs: int | None = None) -> Any:
    """Instantiate the batched core of ``config.env`` with its options."""
    n = config.n_envs if num_envs is None else num_envs
    return config.profile.make_core(n, config.core_options)


def read_config_file(path: str | Path, what: str = "config") -> dict[str, Any]:
    """The mapping in a YAML (or JSON) config file; an empty file is an empty mapping.

    Raises:
        ConfigError: The file cannot be read, is not text, is not YAML, or holds no mapping
            (the message starts with ``what`` and names the file).
    """
    p = Path(path)
    try:
        data = load_yaml(p.read_text(encoding="utf-8"), f"{what}: {p}") or {}
    except OSError as exc:
        raise ConfigError(f"{what}: cannot read {p}: {exc.strerror}") from exc
    except UnicodeDecodeError:
        raise ConfigError(f"{what}: {p} is not a text file (YAML or JSON)") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{what}: {p} is not valid YAML: {' '.join(str(exc).split())}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{what}: {p} must hold a mapping of keys to values")
    return data


def apply_overrides(data: Mapping[str, Any], overrides: Iterable[str]) -> dict[str, Any]:
    """Apply ``key=value`` strings (YAML values, dotted keys into nested mappings) to ``data``."""
    out: dict[str, Any] = json.loads(json.dumps(dict(data)))
    for item in overrides:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--set: expected key=value, got {item!r}")
        try:
            value = load_yaml(raw, f"--set {key}", field=key) if raw.strip() else ""
        except yaml.YAMLError as exc:
            raise ConfigError(f"--set {key}: cannot read value {raw!r}: {exc}") from exc
        set_dotted(out, key, value, where=f"--set {key}")
    return out


def set_dotted(target: dict[str, Any], key: str, value: Any, *, where: str = "") -> None:
    """Set ``target["a"]["b"] = value`` for ``key == "a.b"``, creating mappings as needed.

    An empty (``None``) intermediate becomes a mapping; any other non-mapping is an error.

    Raises:
        ConfigError: An intermediate key holds a value that is not a mapping.
    """
    parts = key.split(".")
    node = target
    for part in parts[:-1]:
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        if not isinstance(child, dict):
            raise ConfigError(f"{where or key}: {part!r} is not a mapping")
        node = child
    node[parts[-1]] = value


def field_help() -> dict[str, str]:
    """Each field's docstring (the text under the field in the source), for ``--help``.

    Read by pydantic (``use_attribute_docstrings``), which builds the config's schema.
    """
    properties = _schema_adapter().json_schema()["properties"]
    return {name: str(properties[name].get("description", "")).strip() for name in properties}


def describe_fields() -> str:
    """A text table of every key, its default and its docstring."""
    defaults = TrainConfig().to_dict()
    docs = field_help()
    lines = []
    for name in TrainConfig.field_names():
        lines.append(f"  {name} (default {defaults[name]!r})")
        lines.append(f"      {docs.get(name, '')}")
    return "\n".join(lines)


@functools.cache
def _schema_adapter() -> pydantic.TypeAdapter[TrainConfig]:
    """The config as pydantic sees it: its schema, with each field's docstring."""
    TrainConfig.__pydantic_config__ = pydantic.ConfigDict(  # type: ignore[attr-defined]
        use_attribute_docstrings=True
    )
    return pydantic.TypeAdapter(TrainConfig)


@functools.cache
def _field_adapters() -> dict[str, tuple[pydantic.TypeAdapter[Any], str]]:
    """Field name → (pydantic's validator of its type, the type as text)."""
    hints = typing.get_type_hints(TrainConfig)
    return {
        f.name: (pydantic.TypeAdapter(hints[f.name]), str(f.type))
        for f in dataclasses.fields(TrainConfig)
    }


def _coerce(name: str, value: Any) -> Any:
    """Convert a YAML/CLI value to the field's type (pydantic's lax mode: ``"6e-4"`` is a
    float, ``"yes"`` a bool, ``64.0`` an int, ``1.7`` is not), or raise ConfigError naming
    the field."""
    adapter, type_text = _field_adapters()[name]
    optional = "None" in type_text
    base = type_text.replace(" | None", "")
    if value is None and not optional:
        raise ConfigError(f"{name}: a value is required ({type_text})")
    if optional and value == "":
        return None  # an empty --set value or YAML field means "the default"
    if base in ("int", "float") and isinstance(value, bool):
        raise ConfigError(f"{name}: expected {base}, got {value!r}")
    if base == "int" and isinstance(value, str):
        value = _exponent_int(value)  # YAML 1.1 and --set give 1e5 as text
    try:
        result = adapter.validate_python(value)
    except pydantic.ValidationError as exc:
        what = f"{base} (whole numbers)" if base == "list[int]" else base
        raise ConfigError(f"{name}: expected {what}, got {value!r}") from exc
    if isinstance(result, float) and math.isnan(result):
        raise ConfigError(f"{name}: expected {base}, got {value!r}")
    return result


def _exponent_int(text: str) -> Any:
    """``"1e5"`` as the whole number 100000; any other text unchanged (pydantic judges it)."""
    try:
        number = float(text)
    except ValueError:
        return text
    return int(number) if number.is_integer() else text


def _positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{name}: must be a finite number > 0, got {value!r}")


def _non_negative(name: str, value: float) -> None:
    if not (math.isfinite(value) and value >= 0):
        raise ConfigError(f"{name}: must be a finite number >= 0, got {value!r}")
