"""The generic batched core: ``N`` copies of any Gymnasium environment behind SB3's VecEnv.

:class:`GymCore` speaks the core contract of ``docs/contracts.md`` (``reset(seed)``,
``reset_where(mask)``, ``step(actions) -> obs, reward, terminated, truncated, labels,
extras``, ``label_names``, a flat ``float32`` Box observation space, ``Discrete`` or
``MultiDiscrete`` actions) over Stable-Baselines3's ``DummyVecEnv`` (one process) or
``SubprocVecEnv`` (one process per copy), so the constraint layer, training, evaluation and
verification run on it unchanged.

Autoreset: SB3's VecEnvs reset a finished copy inside ``step``. The core undoes that for its
caller: ``step`` returns the *final* observation of a finished episode (SB3's
``terminal_observation``) with that step's labels (computed inside the copy before the
reset, :class:`~ltlsafe.envs.generic.single.Labelled`), and ``reset_where`` hands out the
first observation of the next episode that SB3 already made. ``terminated`` and
``truncated`` come from SB3's ``TimeLimit.truncated``.

Seeds: ``reset(seed=s)`` gives copy ``i`` the seed ``s + i`` (a sequence: one per copy);
later episodes of a copy continue its own generator, so a run is reproducible.

The label names are those the labelling returns on a probe step (a separate copy, reset
with seed 0 and stepped once with action 0); every later step must return them all. With
``shield_simulate``, the probe also steps pairs of differently seeded copies from a few
states and warns when they disagree (:data:`STOCHASTIC_WARNING`).
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from gymnasium import spaces

from ltlsafe.envs.generic.hooks import missing_label
from ltlsafe.envs.generic.single import ERROR_KEY, LABELS_KEY, make_env
from ltlsafe.errors import ConfigError, LabelError

VEC_ENVS = ("dummy", "subproc")
#: Printed when ``shield_simulate`` meets an environment whose copies disagree.
STOCHASTIC_WARNING = (
    "shield_simulate: {env!r} is stochastic (two copies stepped with one action from one "
    "state disagreed), so each simulated prediction is one sampled outcome, not the future: "
    "the shield can let an unsafe outcome through, and zero violations in an evaluation are "
    "then no guarantee. A sound shield needs predict_labels(candidates) returning the worst "
    "case over a step's outcomes (or a shield computed from the environment's model)"
)


@dataclass(frozen=True)
class GymOptions:
    """The validated options of a :class:`GymCore` (the config fields of the same names)."""

    env_id: str
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    wrappers: tuple[Any, ...] = ()
    labelling: str = ""
    vec_env: str = "dummy"
    shield_simulate: bool = False
    atoms: tuple[str, ...] = ()

    def env_args(self) -> dict[str, Any]:
        """The keyword arguments of :func:`~ltlsafe.envs.generic.single.make_env`."""
        return {
            "env_id": self.env_id,
            "env_kwargs": dict(self.env_kwargs),
            "wrappers": list(self.wrappers),
            "labelling": self.labelling,
            "shield_simulate": self.shield_simulate,
            "atoms": self.atoms,
        }


def _raise_remote(error: Sequence[str]) -> None:
    kind, message = error
    raise (LabelError if kind == "LabelError" else ConfigError)(message)


class RowPredictor:
    """A ``predict_labels`` that also takes ``rows=``: the copies its rows are for.

    The shield then asks only for the copies whose proposal is unsafe (``predict_rows``):
    each candidate costs a simulated step here, not a numpy lookup.
    """

    predict_rows = True

    def __init__(self, function: Any) -> None:
        self.function = function

    def __call__(
        self, actions: np.ndarray, rows: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """The labels of the candidates (see :meth:`GymCore._predict_labels`)."""
        result: dict[str, np.ndarray] = self.function(actions, rows)
        return result


class GymCore:
    """``N`` copies of a Gymnasium environment as a batched core.

    Args:
        num_envs: Copies ``N``.
        env_id: The Gymnasium id (``MiniGrid-LavaGapS7-v0``).
        env_kwargs: Keyword arguments of ``gymnasium.make``.
        wrappers: ``module:Class`` entries (with keyword arguments) applied in order.
        labelling: ``module:function`` of the labelling hook; empty = the default.
        vec_env: ``dummy`` (SB3's ``DummyVecEnv``) or ``subproc`` (``SubprocVecEnv``).
        shield_simulate: Let the shield simulate candidate actions on copies
            (deterministic environments only).
        atoms: The spec's atoms, for a default labelling that finds the names of the atoms
            that hold in ``info["labels"]`` (a set, list or tuple).
    """

    extra_names: tuple[str, ...] = ()

    def __init__(
        self,
        num_envs: int,
        *,
        env_id: str,
        env_kwargs: Mapping[str, Any] | None = None,
        wrappers: Sequence[Any] = (),
        labelling: str = "",
        vec_env: str = "dummy",
        shield_simulate: bool = False,
        atoms: Sequence[str] = (),
    ) -> None:
        if vec_env not in VEC_ENVS:
            raise ConfigError(f"vec_env: unknown value {vec_env!r}; allowed: {', '.join(VEC_ENVS)}")
        self.options = GymOptions(
            env_id,
            dict(env_kwargs or {}),
            tuple(wrappers),
            labelling,
            vec_env,
            shield_simulate,
            tuple(atoms),
        )
        self.num_envs = n = int(num_envs)
        # Steps taken in each copy's episode: the step of a message, and model_states' count.
        self._t = np.zeros(n, dtype=np.int64)
        probe = make_env(**self.options.env_args())
        try:
            self._probe(probe)
        finally:
            probe.close()
        from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

        fns: list[Callable[[], Any]] = [
            functools.partial(make_env, **self.options.env_args()) for _ in range(n)
        ]
        self.venv = DummyVecEnv(fns) if vec_env == "dummy" else SubprocVecEnv(fns)
        self._obs = np.zeros((n, *self.single_observation_space.shape), np.float32)
        self._next = self._obs.copy()  # first observations SB3's autoreset already made
        self._autoreset = np.zeros(n, dtype=bool)
        if self.predictor is not None:
            self.predict_labels = RowPredictor(self._predict_labels)

    def _probe(self, env: Any) -> None:
        """Spaces, label names and kinds, and the shield's predictor, from one copy."""
        inner = env.env  # the Labelled layer
        action_space = env.action_space
        if isinstance(action_space, spaces.Discrete):
            self.nvec = np.asarray([int(action_space.n)], dtype=np.int64)
        elif isinstance(action_space, spaces.MultiDiscrete):
            self.nvec = np.asarray(action_space.nvec, dtype=np.int64).reshape(-1)
        elif isinstance(action_space, spaces.Box):
            self.nvec = np.zeros(0, dtype=np.int64)  # continuous: float rows, no counts
        else:
            raise ConfigError(
                f"env: {self.options.env_id!r} has actions {action_space}; the generic path "
                "trains Discrete, MultiDiscrete or Box actions (add a wrapper that maps them)"
            )
        self.single_action_space = action_space
        self._discrete = isinstance(action_space, spaces.Discrete)
        self._box = isinstance(action_space, spaces.Box)
        self.single_observation_space = env.observation_space
        self.label_source = inner.labeller.source
        self.predictor: str | None = inner.predictor
        env.reset(seed=0)
        zero = 0 if isinstance(action_space, spaces.Discrete) else np.zeros(len(self.nvec), int)
        if self._box:  # the action nearest the origin within the bounds
            zero = np.clip(np.zeros(action_space.shape), action_space.low, action_space.high)
            zero = zero.astype(action_space.dtype)
        _, _, _, _, info = env.step(zero)
        if ERROR_KEY in info:
            _raise_remote(info[ERROR_KEY])
        labels = info[LABELS_KEY]
        self.label_names: tuple[str, ...] = tuple(labels)
        self._boolean = {k: isinstance(v, (bool, np.bool_)) for k, v in labels.items()}
        #: Whether simulated copies were seen to disagree (``None``: not probed).
        self.stochastic: bool | None = None
        if self.predictor in ("clone", "deepcopy"):
            self.stochastic = inner.ltlsafe_looks_stochastic()
            if self.stochastic:
                warnings.warn(STOCHASTIC_WARNING.format(env=self.options.env_id), stacklevel=3)

    # --- the core contract -----------------------------------------------------------------

    def _reset_one(self, i: int, seed: int | None) -> None:
        obs, info = self.venv.env_method("reset", seed=seed, indices=[i])[0]
        if ERROR_KEY in info:
            _raise_remote(info[ERROR_KEY])
        self._check_finite(np.asarray(obs)[None], "the first observation", "reset", i)
        self._obs[i] = obs
        self._t[i] = 0

    def reset(self, seed: int | Sequence[int] | None = None) -> np.ndarray:
        """Reset every copy; an int seed ``s`` gives copy ``i`` the seed ``s + i``."""
        if seed is None or isinstance(seed, (int, np.integer)):
            seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = [int(s) for s in seed]
        for i, s in enumerate(seeds):
            self._reset_one(i, s)
        self._autoreset[:] = False
        return self._obs.copy()

    def reset_where(self, mask: np.ndarray) -> np.ndarray:
        """Start the next episode of the masked copies; returns every observation."""
        for i in np.flatnonzero(mask):
            if self._autoreset[i]:
                self._obs[i] = self._next[i]  # SB3 reset it at the end of the last step
            else:
                self._reset_one(int(i), None)
        self._autoreset[np.asarray(mask, dtype=bool)] = False
        self._t[np.asarray(mask, dtype=bool)] = 0
        return self._obs.copy()

    def step(self, actions: np.ndarray) -> tuple[Any, ...]:
        """Step every copy (no autoreset for the caller: see the module docstring)."""
        if self._box:
            space = self.single_action_space
            acts = np.asarray(actions, dtype=space.dtype).reshape(self.num_envs, *space.shape)
        else:
            acts = np.asarray(actions, dtype=np.int64).reshape(self.num_envs, -1)
        obs, reward, dones, infos = self.venv.step(acts[:, 0] if self._discrete else acts)
        self._t += 1
        n = self.num_envs
        labels = {
            k: np.zeros(n, dtype=bool if self._boolean[k] else np.float64) for k in self.label_names
        }
        truncated = np.zeros(n, dtype=bool)
        self._next = np.asarray(obs, dtype=np.float32)
        out = self._next.copy()
        for i, info in enumerate(infos):
            if ERROR_KEY in info:
                _raise_remote(info[ERROR_KEY])
            self._store_labels(i, info[LABELS_KEY], labels)
            if dones[i]:
                out[i] = info["terminal_observation"]
                truncated[i] = bool(info.get("TimeLimit.truncated", False))
                reset_info = self.venv.reset_infos[i] or {}
                if ERROR_KEY in reset_info:  # the autoreset SB3 made after the episode
                    _raise_remote(reset_info[ERROR_KEY])
        rewards = np.asarray(reward, np.float64)
        self._check_finite(out, "an observation", "step")
        self._check_finite(rewards, "a reward", "step")
        dones = np.asarray(dones, dtype=bool)
        self._autoreset = dones.copy()
        self._obs = out.copy()
        terminated = dones & ~truncated
        return out, rewards, terminated, truncated, labels, {}

    def _store_labels(
        self, i: int, step_labels: Mapping[str, Any], labels: dict[str, np.ndarray]
    ) -> None:
        """Copy ``i``'s labels into the columns; a label keeps the kind of the probe step."""
        for name, column in labels.items():
            if name not in step_labels:
                raise missing_label(self.label_source, name, list(step_labels))
            value = step_labels[name]
            boolean = isinstance(value, (bool, np.bool_))
            if self._boolean[name] and not boolean and value not in (0, 1):  # 0.3 → True
                raise LabelError(
                    f"{self.label_source} returned label {name!r} = {value!r} on step "
                    f"{int(self._t[i])} of copy {i}; it was Boolean on the first step, "
                    "and a label keeps its kind (return a bool on every step, or a "
                    "number on every step for a numeric signal)"
                )
            column[i] = value

    def _check_finite(self, values: np.ndarray, what: str, stage: str, first: int = 0) -> None:
        """Refuse NaN or infinite observations or rewards (row ``r`` is copy ``first + r``),
        naming the environment, the copy and the step."""
        finite = np.isfinite(values)
        if finite.all():
            return
        i = first + int(np.flatnonzero(~finite.reshape(len(values), -1).all(axis=1))[0])
        step = "its reset" if stage == "reset" else f"step {int(self._t[i])} of its episode"
        raise ConfigError(
            f"env: {self.options.env_id!r} returned {what} with NaN or infinite values "
            f"(copy {i}, {step}); the policy cannot learn from it: fix the environment or "
            "add a wrapper that keeps its values finite"
        )

    def _predict_labels(
        self, actions: np.ndarray, rows: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """The labels candidate actions would produce, state unchanged (the shield's hook).

        Args:
            actions: ``(R, m)`` or ``(R, K, m)`` candidates, one row per copy in ``rows``.
            rows: The copies the rows are for (default every copy, in order).
        """
        a = np.asarray(actions, dtype=np.float64 if self._box else np.int64)
        single = a.ndim == 2
        cand = a[:, None, :] if single else a
        idx = np.arange(self.num_envs) if rows is None else np.asarray(rows)
        out: dict[str, np.ndarray] = {}
        for j, i in enumerate(idx):
            got = self.venv.env_method("ltlsafe_predict", cand[j], indices=[int(i)])[0]
            if isinstance(got, tuple):
                _raise_remote(got)
            for name, values in got.items():
                if name not in out:
                    out[name] = np.zeros(cand.shape[:2], dtype=np.asarray(values).dtype)
                out[name][j] = values
        return {k: v[:, 0] for k, v in out.items()} if single else out

    def set_lookahead(self, search: Any) -> None:
        """Install the lookahead shield's search in every copy (``shield_kind: lookahead``).

        Raises:
            ConfigError: The copies may not be simulated (``shield_simulate`` is off).
        """
        if not self.options.shield_simulate:
            raise ConfigError(
                "shield_kind: 'lookahead' searches simulated copies of the environment; set "
                "shield_simulate: true (deterministic environments only)"
            )
        #: The installed search (the copies of one process share it: its memo, its counters).
        self.lookahead = search
        self.venv.env_method("ltlsafe_set_lookahead", search)

    def lookahead_values(self, i: int, q: tuple[int, ...], ids: np.ndarray) -> np.ndarray:
        """Copy ``i``'s safe steps (of the horizon) per root action id, monitor state ``q``."""
        ids_list = np.asarray(ids, dtype=np.int64).tolist()
        got = self.venv.env_method("ltlsafe_lookahead", q, ids_list, indices=[int(i)])[0]
        if isinstance(got, tuple):
            _raise_remote(got)
        return np.asarray(got, dtype=np.int64)

    def model_states(self) -> np.ndarray:
        """``(N, 2)`` int64 ``(model state, steps taken this episode)`` of every copy.

        The model state is the environment's ``model_state()`` or ``env.unwrapped.s``
        (:meth:`~ltlsafe.envs.generic.single.Labelled.ltlsafe_model_state`); the model
        shield encodes the pair with ``ExplicitTransitionModel.encode_core_states``.
        """
        got = self.venv.env_method("ltlsafe_model_state")
        out = np.zeros((self.num_envs, 2), dtype=np.int64)
        for i, value in enumerate(got):
            if isinstance(value, tuple):
                _raise_remote(value)
            out[i, 0] = value
        out[:, 1] = self._t
        return out

    def observe(self) -> np.ndarray:
        """The current observations (state unchanged)."""
        return self._obs.copy()

    def render_rgb(self, index: int = 0) -> np.ndarray:
        """Copy ``index`` drawn by the environment (needs ``render_mode: rgb_array``)."""
        return np.asarray(self.venv.env_method("render", indices=[int(index)])[0])

    def close(self) -> None:
        """Close the copies (and their processes, for ``subproc``)."""
        self.venv.close()

    @property
    def no_predictor_message(self) -> str:
        """Why mode ``shield`` cannot run here, and what to add."""
        return (
            f"mode: 'shield' needs the labels a candidate action would produce, and "
            f"{self.options.env_id!r} cannot predict them: add a method "
            "predict_labels(candidates) -> {label: (K,) array} to the environment or a "
            "wrapper (candidates (K,) for Discrete, (K, m) for MultiDiscrete actions), or, "
            "for a deterministic environment, set shield_simulate: true (each candidate is "
            "stepped on a copy: the environment's clone()/restore(), else copy.deepcopy)"
        )
