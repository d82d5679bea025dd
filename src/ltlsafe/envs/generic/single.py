"""One copy of a Gymnasium environment as the generic core steps it.

:func:`make_env` builds, in this order: ``gymnasium.make(env_id, **env_kwargs)``, the
config's ``wrappers`` (each ``module:Class`` with its keyword arguments), :class:`Labelled`
(runs the labelling hook on every step, inside the copy, so that an episode's *last* step
is labelled before any autoreset, also in a subprocess) and :class:`FlatFloat` (the
observation flattened by :func:`gymnasium.spaces.flatten` into a ``float32`` vector, what
the trajectory schema records as ``obs_0 … obs_{d-1}``).

:meth:`Labelled.ltlsafe_predict` answers the shield: the labels each candidate action
would produce, from the environment's own ``predict_labels`` (any layer of the chain), or,
when the config allows it for a deterministic environment (``shield_simulate``), by
stepping a copy: the environment's ``clone()``/``restore(state)`` where it has both (the
wrappers' own attributes are saved and put back too), otherwise ``copy.deepcopy`` of the
chain below :class:`Labelled`. Errors inside a copy travel back as strings in ``info`` (a
subprocess cannot raise into the trainer), and the core raises them.
"""

from __future__ import annotations

import contextlib
import copy
import importlib
import importlib.util
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from ltlsafe.envs.generic.hooks import (
    Labeller,
    describe_exception,
    hook_error,
    load_target,
    wrapper_specs,
)
from ltlsafe.envs.generic.simulate import CopySimulator, set_generator, simulation_copy
from ltlsafe.errors import ConfigError, LtlsafeError

#: ``info`` key of the step's labels (set by :class:`Labelled`).
LABELS_KEY = "ltlsafe_labels"
#: ``info`` key of a hook error raised inside the copy: ``(error class name, message)``.
ERROR_KEY = "ltlsafe_error"
#: Packages that register Gymnasium ids on import, tried when an id is unknown.
KNOWN_PACKAGES = ("minigrid", "highway_env")
#: Attribute naming the config entry a user wrapper came from (``wrappers[0] mod:Class``).
SOURCE_ATTR = "_ltlsafe_source"


def ensure_registered(env_id: str) -> None:
    """Make ``env_id`` known to Gymnasium, importing a known package if needed.

    ``module:Id`` (Gymnasium's own form) imports ``module`` first.

    Raises:
        ConfigError: No package registers it; the message says how to name the package.
    """
    registry = gymnasium.envs.registry
    module, sep, name = env_id.partition(":")
    if sep:
        try:
            importlib.import_module(module)
        except ImportError as exc:
            raise ConfigError(f"env: cannot import {module!r} for {env_id!r}: {exc}") from None
        env_id = name
    if env_id in registry:
        return
    for package in KNOWN_PACKAGES:
        if importlib.util.find_spec(package) is not None:
            importlib.import_module(package)
            if env_id in registry:
                return
    close = [k for k in registry if k.lower() == env_id.lower()]
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    try:  # Gymnasium's own suggestion ("Did you mean: `FrozenLake`?") for a near miss
        gymnasium.spec(env_id)
    except gymnasium.error.Error as exc:
        hint = hint or f" ({' '.join(str(exc).split())})"
    except Exception:  # noqa: BLE001 - a malformed id: our own message says enough
        pass
    raise ConfigError(
        f"env: Gymnasium has no environment {env_id!r}{hint}; install its package "
        "(pip install 'ltlsafe[envs]' brings minigrid and highway-env) or write env: "
        "gym:module:Id so that the module registering it is imported first"
    )


def _route_mujoco_warnings(env_id: str) -> None:
    """Send MuJoCo's warnings through Python's :mod:`warnings` (once per message) before a
    MuJoCo environment is built.

    MuJoCo prints its warnings to stdout; Gymnasium's HalfCheetah-v5 model uses a compiler
    attribute MuJoCo 3.3+ deprecates, so every copy of every run printed the same notice
    (a sweep thousands of times). A user's own handler is kept.
    """
    spec = gymnasium.spec(env_id) if env_id in gymnasium.registry else None
    if spec is None or "mujoco" not in str(spec.entry_point):
        return
    try:
        import mujoco
    except ImportError:  # gymnasium.make says what is missing
        return
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(lambda text: warnings.warn(f"MuJoCo: {text}", stacklevel=2))


def gym_make(env_id: str, env_kwargs: Mapping[str, Any] | None = None) -> gymnasium.Env[Any, Any]:
    """``gymnasium.make(env_id, **env_kwargs)`` with one-line errors naming the field."""
    ensure_registered(env_id)
    kwargs = dict(env_kwargs or {})
    _route_mujoco_warnings(env_id)
    try:
        return gymnasium.make(env_id, **kwargs)
    except LtlsafeError:
        raise
    except TypeError as exc:
        raise ConfigError(f"env_kwargs: {env_id!r} refused them: {exc}") from exc
    except gymnasium.error.Error as exc:
        raise ConfigError(f"env: {exc}") from exc
    except Exception as exc:  # the environment's own constructor (a bad map name, …)
        field = f"env_kwargs {kwargs}" if kwargs else "env"
        raise ConfigError(
            f"{field}: gymnasium.make({env_id!r}) raised {describe_exception(exc)}"
        ) from exc


def apply_wrappers(
    env: gymnasium.Env[Any, Any], wrappers: Sequence[Any]
) -> gymnasium.Env[Any, Any]:
    """``env`` inside each of the config's ``wrappers``, in order."""
    for i, (target, kwargs) in enumerate(wrapper_specs("wrappers", list(wrappers))):
        cls = load_target(f"wrappers[{i}]", target, kind="class")
        try:
            env = cls(env, **kwargs)
        except LtlsafeError:
            raise
        except TypeError as exc:
            raise ConfigError(f"wrappers[{i}]: {target} refused its arguments: {exc}") from exc
        except Exception as exc:  # the wrapper's own __init__ (a bad argument value, …)
            raise hook_error(f"wrappers[{i}]", f"{target}({_kwargs_text(kwargs)})", exc) from exc
        with contextlib.suppress(AttributeError, TypeError):  # its faults name this entry
            setattr(env, SOURCE_ATTR, f"wrappers[{i}] {target}")
    return env


def _kwargs_text(kwargs: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in kwargs.items())


def make_env(
    env_id: str,
    env_kwargs: Mapping[str, Any] | None = None,
    wrappers: Sequence[Any] = (),
    labelling: str = "",
    shield_simulate: bool = False,
    render_mode: str | None = None,
    atoms: Sequence[str] = (),
) -> gymnasium.Env[Any, Any]:
    """One labelled, flattened copy (see the module docstring).

    ``atoms`` are the spec's atoms (the default labelling reads ``info["labels"]`` given as a
    set of names through them).
    """
    kwargs = dict(env_kwargs or {})
    if render_mode is not None:
        kwargs["render_mode"] = render_mode
    labeller = Labeller(labelling, atoms)
    env = apply_wrappers(gym_make(env_id, kwargs), wrappers)
    return FlatFloat(Labelled(env, labeller, shield_simulate), env_id)


class FlatFloat(gymnasium.ObservationWrapper):  # type: ignore[type-arg]
    """The observation as a flat ``float32`` vector (:func:`gymnasium.spaces.flatten`).

    As the outermost layer it also catches what the environment, a wrapper or the
    labelling raises in ``step`` or ``reset``: the step returns a zero observation with the
    one-line error in ``info[ERROR_KEY]`` (naming the layer that raised), which the core
    raises. A subprocess copy that raised itself would leave its parent an ``EOFError``.
    """

    def __init__(self, env: gymnasium.Env[Any, Any], env_id: str = "") -> None:
        super().__init__(env)
        self.env_id = env_id
        self.failure: tuple[str, str] | None = None
        self.base_space = env.observation_space
        try:
            flat = spaces.flatten_space(self.base_space)
        except (NotImplementedError, TypeError, ValueError):
            flat = None
        if not isinstance(flat, spaces.Box):
            raise ConfigError(
                f"wrappers: the observation space {self.base_space} cannot be flattened into "
                "numbers; add a wrapper that keeps the numeric part (MiniGrid: "
                "minigrid.wrappers:ImgObsWrapper)"
            )
        self.observation_space = spaces.Box(
            flat.low.astype(np.float32), flat.high.astype(np.float32), flat.shape, np.float32
        )
        self.flat_shape: tuple[int, ...] = tuple(flat.shape)

    def observation(self, observation: Any) -> np.ndarray:
        """The flattened ``float32`` observation."""
        return np.asarray(spaces.flatten(self.base_space, observation), dtype=np.float32)

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """One step, or the error of the layer that raised (in ``info[ERROR_KEY]``)."""
        if self.failure is None:
            try:
                return super().step(action)
            except Exception as exc:  # noqa: BLE001 - reported to the core, which raises
                self.failure = self._fault(exc, "step")
        zero = np.zeros(self.flat_shape, np.float32)
        return zero, 0.0, False, False, {ERROR_KEY: self.failure, LABELS_KEY: {}}

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """A reset, or the error of the layer that raised (in ``info[ERROR_KEY]``)."""
        self.failure = None
        try:
            return super().reset(**kwargs)
        except Exception as exc:  # noqa: BLE001 - reported to the core, which raises
            self.failure = self._fault(exc, "reset")
        return np.zeros(self.flat_shape, np.float32), {ERROR_KEY: self.failure}

    def _fault(self, exc: Exception, stage: str) -> tuple[str, str]:
        """``(error class, message)`` for ``exc``, naming the deepest layer that raised it."""
        if isinstance(exc, LtlsafeError):
            return type(exc).__name__, str(exc)
        layers: list[Any] = []
        layer: Any = self.env
        layer = layer.env  # below Labelled: the user's chain
        while True:
            layers.append(layer)
            if not isinstance(layer, gymnasium.Wrapper):
                break
            layer = layer.env
        culprit: Any = None
        tb = exc.__traceback__
        while tb is not None:
            owner = tb.tb_frame.f_locals.get("self")
            if any(owner is candidate for candidate in layers):
                culprit = owner
            tb = tb.tb_next
        who = getattr(culprit, SOURCE_ATTR, None) if culprit is not None else None
        if who is None and isinstance(culprit, gymnasium.Wrapper):
            cls = type(culprit)
            who = f"wrapper {cls.__module__}:{cls.__qualname__} of env {self.env_id!r}"
        who = who or f"env {self.env_id!r}"
        error = hook_error(who, stage, exc)
        return type(error).__name__, str(error)


class Labelled(gymnasium.Wrapper):  # type: ignore[type-arg]
    """Puts the step's labels into ``info[LABELS_KEY]`` and predicts them for the shield.

    Args:
        env: The user-wrapped environment.
        labeller: The checked labelling hook.
        simulate: Whether candidate actions may be simulated on a copy (deterministic
            environments only: a copy of a stochastic one predicts one possible outcome).
    """

    def __init__(self, env: gymnasium.Env[Any, Any], labeller: Labeller, simulate: bool) -> None:
        super().__init__(env)
        self.labeller = labeller
        self.own_predict = _find(env, "predict_labels")
        unwrapped = env.unwrapped
        self.can_clone = callable(getattr(unwrapped, "clone", None)) and callable(
            getattr(unwrapped, "restore", None)
        )
        #: How the shield's labels are predicted: ``own``, ``clone``, ``deepcopy`` or ``None``.
        self.predictor = (
            "own"
            if self.own_predict is not None
            else ("clone" if self.can_clone else "deepcopy")
            if simulate
            else None
        )
        self.discrete = isinstance(env.action_space, spaces.Discrete)
        self.box = isinstance(env.action_space, spaces.Box)  # continuous candidates stay float
        # Simulated copies get their own random state from this generator (reseeded with
        # each seeded reset): a deepcopy would otherwise carry the environment's generator,
        # and the "prediction" of a stochastic step would be its real outcome.
        self._sim_rng = np.random.default_rng(SIMULATION_SALT)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the environment; a seed also reseeds the simulated copies' randomness."""
        if seed is not None:
            self._sim_rng = np.random.default_rng([int(seed), SIMULATION_SALT])
        return self.env.reset(seed=seed, options=options)

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """Step and label (a hook error is reported in ``info[ERROR_KEY]``)."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = dict(info)
        try:
            info[LABELS_KEY] = self.labeller(obs, action, info, self.env.unwrapped)
        except LtlsafeError as exc:
            info[ERROR_KEY] = (type(exc).__name__, str(exc))
        return obs, reward, terminated, truncated, info

    def ltlsafe_model_state(self) -> Any:
        """The environment's state in its exact model (the model shield reads it).

        An environment's own ``model_state()`` (any layer of the chain) gives it; else the
        toy-text convention ``env.unwrapped.s``. Returns ``(error class, message)`` when
        neither exists.
        """
        own = _find(self.env, "model_state")
        if own is not None:
            return int(own())
        state = getattr(self.env.unwrapped, "s", None)
        if state is None:
            return (
                "ConfigError",
                "shield_kind: 'model' reads the environment's model state from "
                "env.unwrapped.s or a model_state() method; this environment has neither",
            )
        return int(state)

    def _action(self, candidate: np.ndarray) -> Any:
        if self.box:
            space = self.env.action_space
            return np.asarray(candidate, dtype=space.dtype).reshape(space.shape)
        return int(candidate[0]) if self.discrete else np.asarray(candidate, dtype=np.int64)

    def ltlsafe_predict(self, candidates: np.ndarray) -> Any:
        """``{label: (K,) array}`` for candidates ``(K, m)``, or ``(error class, message)``."""
        kind = np.float64 if self.box else np.int64
        cand = np.asarray(candidates, dtype=kind).reshape(len(candidates), -1)
        try:
            if self.predictor == "own":
                assert self.own_predict is not None
                out = self.own_predict(cand[:, 0] if self.discrete else cand)
                return {str(k): np.asarray(v).reshape(len(cand)) for k, v in out.items()}
            rows = [self._simulate(self._action(c)) for c in cand]
        except LtlsafeError as exc:
            return (type(exc).__name__, str(exc))
        except Exception as exc:  # noqa: BLE001 - the user's predict_labels or env step
            what = (
                "predict_labels"
                if self.predictor == "own"
                else f"a simulated step ({self.predictor})"
            )
            error = hook_error("shield", what, exc)
            return (type(error).__name__, str(error))
        names = list(rows[0]) if rows else []
        return {name: np.asarray([row[name] for row in rows]) for name in names}

    def ltlsafe_set_lookahead(self, search: Any) -> None:
        """Install the lookahead shield's search (``ltlsafe.safety.lookahead``) in this copy.

        In one process every copy gets the same search, so its memo is shared; a subprocess
        copy keeps its own.
        """
        self._lookahead = search
        self._simulator = CopySimulator(
            self.env, self.labeller, self._action, self._fresh_generator
        )

    def ltlsafe_lookahead(self, q: Any, ids: Any) -> Any:
        """Safe steps (of the horizon) of each root action id, or ``(error class, message)``."""
        try:
            return list(self._lookahead.values(self._simulator, tuple(q), [int(a) for a in ids]))
        except LtlsafeError as exc:
            return (type(exc).__name__, str(exc))
        except Exception as exc:  # noqa: BLE001 - the user's environment, labelling or key
            error = hook_error("shield", "a simulated step (lookahead)", exc)
            return (type(error).__name__, str(error))

    def _fresh_generator(self) -> np.random.Generator:
        return np.random.default_rng(int(self._sim_rng.integers(2**63)))

    def _simulate(self, action: Any) -> dict[str, Any]:
        """The labels of ``action`` from a copy; the environment itself is unchanged.

        The copy draws its randomness from a fresh generator: on a stochastic environment
        the prediction is one sample of the step's outcome, not the outcome itself.
        """
        if self.predictor == "clone":
            return self._simulate_clone(action)
        sim = simulation_copy(self.env)
        set_generator(sim, self._fresh_generator())
        obs, _, _, _, info = sim.step(action)
        return self.labeller(obs, action, dict(info), sim.unwrapped)

    def _simulate_clone(self, action: Any) -> dict[str, Any]:
        unwrapped = self.env.unwrapped
        state = unwrapped.clone()  # type: ignore[attr-defined]
        saved = []
        layer: Any = self.env
        while isinstance(layer, gymnasium.Wrapper):  # step counters of TimeLimit & co.
            saved.append(
                (layer, {k: copy.deepcopy(v) for k, v in vars(layer).items() if k != "env"})
            )
            layer = layer.env
        generator = copy.deepcopy(getattr(unwrapped, "_np_random", None))
        set_generator(self.env, self._fresh_generator())
        try:
            obs, _, _, _, info = self.env.step(action)
            return self.labeller(obs, action, dict(info), unwrapped)
        finally:
            unwrapped.restore(state)  # type: ignore[attr-defined]
            unwrapped._np_random = generator  # type: ignore[attr-defined]
            for layer, attrs in saved:
                vars(layer).update(attrs)

    def ltlsafe_looks_stochastic(self, states: int = 8, seed: int = 0) -> bool | None:
        """Whether two copies stepped with one action from one state can disagree.

        Walks ``states`` states of a copy (seeded random actions); from each, every action
        (at most 8) is stepped on two copies with differently seeded generators and their
        observations, rewards, ends and labels compared. ``True`` proves the environment
        stochastic; ``False`` only says no disagreement was seen; ``None``: the environment
        cannot be deep-copied. Randomness outside Gymnasium's ``np_random`` is not varied.
        """
        rng = np.random.default_rng(seed)
        try:
            walker = copy.deepcopy(self.env)
        except Exception:  # noqa: BLE001 - an environment that cannot be copied is not probed
            return None
        walker.reset(seed=seed)
        space = self.env.action_space
        for _ in range(states):
            for action in _probe_actions(space, rng):
                a, b = (self._outcome(walker, action, int(s)) for s in rng.integers(2**63, size=2))
                if not _same_outcome(a, b):
                    return True
            _, _, terminated, truncated, _ = walker.step(next(iter(_probe_actions(space, rng))))
            if terminated or truncated:
                walker.reset(seed=int(rng.integers(2**31)))
        return False

    def _outcome(self, env: Any, action: Any, seed: int) -> tuple[Any, ...]:
        sim = simulation_copy(env)
        set_generator(sim, np.random.default_rng(seed))
        obs, reward, terminated, _, info = sim.step(action)
        labels = self.labeller(obs, action, dict(info), sim.unwrapped)
        return obs, float(reward), bool(terminated), labels


#: Mixed into the seeds of the shield's simulated copies (their randomness is their own).
SIMULATION_SALT = 0x51A1


def _probe_actions(space: Any, rng: np.random.Generator) -> list[Any]:
    """Every Discrete action (at most 8, else 8 of them), or 8 MultiDiscrete or Box vectors."""
    if isinstance(space, spaces.Discrete):
        n = int(space.n)
        chosen = range(n) if n <= 8 else rng.choice(n, size=8, replace=False)
        return [int(space.start) + int(a) for a in chosen]
    if isinstance(space, spaces.Box):  # 8 points drawn within the (finite) bounds
        low = np.where(np.isfinite(space.low), space.low, -1.0)
        high = np.where(np.isfinite(space.high), space.high, 1.0)
        return [rng.uniform(low, high).astype(space.dtype) for _ in range(8)]
    nvec = np.asarray(space.nvec).reshape(-1)
    return [rng.integers(0, nvec).astype(np.int64) for _ in range(8)]


def _same_outcome(a: tuple[Any, ...], b: tuple[Any, ...]) -> bool:
    """Whether two simulated outcomes ``(obs, reward, terminated, labels)`` agree."""
    obs_a, *rest_a = a
    obs_b, *rest_b = b
    try:
        same_obs = all(
            np.array_equal(np.asarray(x), np.asarray(y))
            for x, y in zip(_leaves(obs_a), _leaves(obs_b), strict=True)
        )
    except ValueError:  # different structure
        return False
    labels_a, labels_b = rest_a.pop(), rest_b.pop()
    same_labels = labels_a.keys() == labels_b.keys() and all(
        np.array_equal(np.asarray(labels_a[k]), np.asarray(labels_b[k])) for k in labels_a
    )
    return same_obs and rest_a == rest_b and same_labels


def _leaves(obs: Any) -> list[Any]:
    """The arrays of a (possibly nested dict/tuple) observation, in a fixed order."""
    if isinstance(obs, Mapping):
        return [leaf for k in sorted(obs) for leaf in _leaves(obs[k])]
    if isinstance(obs, tuple):
        return [leaf for item in obs for leaf in _leaves(item)]
    return [obs]


def _find(env: gymnasium.Env[Any, Any], name: str) -> Any:
    """A callable attribute of any layer of the chain, or ``None``."""
    try:
        value = env.get_wrapper_attr(name)
    except AttributeError:
        return None
    return value if callable(value) else None
