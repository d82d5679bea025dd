"""Exact models of Gymnasium environments, as :class:`~ltlsafe.envs.explicit_model.ExplicitModel`.

Chosen in this order for a ``gym:`` environment (:func:`gym_model`):

1. the config's ``model: module:function`` hook, called with the unwrapped environment and
   returning an :class:`ExplicitModel` (any environment; its author vouches for it);
2. a toy-text table: ``env.unwrapped.P[s][a] = [(prob, next_s, reward, terminated), ...]``
   with ``Discrete`` observation and action spaces (FrozenLake, CliffWalking, Taxi);
3. a transition matrix as MASA-Safe-RL's tabular environments expose it: a true
   ``has_transition_matrix`` and ``get_transition_matrix()`` (see :func:`matrix_model`).

**Observations** are what the generic core feeds the policy: a ``Discrete`` observation
flattened by :func:`gymnasium.spaces.flatten` into a float32 one-hot. Configured
``wrappers`` could change it, so a table or matrix model refuses them (a hook may not).

**Labels** of a transition come from the run's labelling hook called on the *next*
observation, with the action, ``info={"prob": p}`` and the unwrapped environment (not in
the state the transition leaves: the model's copy stays where ``reset`` put it). That is
the label the sampled step gets whenever the hook reads only the observation, the action
and ``info["prob"]`` — not hidden environment state (``env.s``, ``env.lastaction``) nor
other ``info`` keys. A hook that fails on a model state is refused with the state named.

**Step limit**: the ``TimeLimit`` of the made environment (``max_episode_steps``) becomes the
model's ``step_limit``, which induced chains carry as a step counter.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from ltlsafe.envs.explicit_model import ExplicitModel, padded
from ltlsafe.envs.generic.hooks import Labeller, load_target
from ltlsafe.errors import ConfigError, LtlsafeError


def model_kind(env: Any) -> str | None:
    """``table`` (toy-text ``P``), ``matrix`` (a transition matrix) or ``None``."""
    unwrapped = env.unwrapped
    if isinstance(getattr(unwrapped, "P", None), Mapping):
        return "table"
    if _true(getattr(unwrapped, "has_transition_matrix", False)) and callable(
        getattr(unwrapped, "get_transition_matrix", None)
    ):
        return "matrix"
    return None


def _true(value: Any) -> bool:
    return bool(value() if callable(value) else value)


def gym_model(env_id: str, options: Mapping[str, Any]) -> ExplicitModel:
    """The exact model of ``env_id`` under the generic core's options (module docstring).

    Args:
        env_id: the Gymnasium id.
        options: ``env_kwargs``, ``wrappers``, ``labelling`` and ``model`` (the hook).

    Raises:
        ConfigError: the environment has no model the toolkit can read, the hook fails or
            returns something else, or the model is malformed (state and action named).
    """
    from ltlsafe.envs.generic.single import apply_wrappers, gym_make

    wrappers = list(options.get("wrappers") or ())
    env = apply_wrappers(gym_make(env_id, options.get("env_kwargs")), wrappers)
    try:
        limit = env.spec.max_episode_steps if env.spec is not None else None
        hook = str(options.get("model") or "").strip()
        if hook:
            made = _from_hook(hook, env.unwrapped)
        else:
            kind = model_kind(env)
            if kind is None:
                raise ConfigError(
                    f"env: {env_id!r} has no exact transition model: its unwrapped environment "
                    "has no table P[s][a] (Gymnasium toy-text) and no get_transition_matrix(); "
                    "name one with model: module:function (returning "
                    "ltlsafe.envs.explicit_model.ExplicitModel)"
                )
            if wrappers:
                raise ConfigError(
                    f"wrappers: the exact model of {env_id!r} is read from its unwrapped table, "
                    "and wrappers may change what the policy sees; drop them or name a "
                    "model: module:function hook"
                )
            labeller = Labeller(str(options.get("labelling") or ""))
            build = table_model if kind == "table" else matrix_model
            made = build(env.unwrapped, labeller, source=env_id)
        if made.step_limit is None and limit:
            made = made.with_step_limit(int(limit))
        return made
    finally:
        env.close()


def _from_hook(target: str, unwrapped: Any) -> ExplicitModel:
    function = load_target("model", target)
    try:
        made = function(unwrapped)
    except LtlsafeError:
        raise
    except Exception as exc:  # a user hook: any failure is the hook's, reported in one line
        raise ConfigError(f"model: {target} failed: {type(exc).__name__}: {exc}") from None
    if not isinstance(made, ExplicitModel):
        raise ConfigError(
            f"model: {target} returned {type(made).__name__}; expected "
            "ltlsafe.envs.explicit_model.ExplicitModel"
        )
    return made


def _discrete(unwrapped: Any, source: str) -> tuple[int, int]:
    obs, act = unwrapped.observation_space, unwrapped.action_space
    if not isinstance(obs, spaces.Discrete) or not isinstance(act, spaces.Discrete):
        raise ConfigError(
            f"env: the exact model of {source!r} needs Discrete observations and actions, "
            f"got {obs} and {act}"
        )
    return int(obs.n), int(act.n)


def one_hot_observations(space: spaces.Discrete) -> np.ndarray:
    """``(n, n)`` float32: each state's observation as the generic core flattens it."""
    values = int(space.start) + np.arange(int(space.n))
    rows = [np.asarray(spaces.flatten(space, v), dtype=np.float32) for v in values]
    return np.stack(rows)


def table_model(unwrapped: Any, labeller: Labeller, *, source: str = "env") -> ExplicitModel:
    """The model of a toy-text environment's ``P`` table (see the module docstring).

    Raises:
        ConfigError: spaces that are not ``Discrete``, a missing state or action in ``P``,
            a malformed outcome, bad probabilities or successors, or a labelling failure.
    """
    n, n_actions = _discrete(unwrapped, source)
    if getattr(unwrapped, "fickle_passenger", False):  # Taxi: the step redraws the goal
        raise ConfigError(
            f"env_kwargs: {source!r} with fickle_passenger changes the destination outside "
            "its P table, so P is not its model; drop the option or name a model hook"
        )
    where = f"{source} P"
    table = unwrapped.P
    rows = []
    for s in range(n):
        if s not in table or any(a not in table[s] for a in range(n_actions)):
            raise ConfigError(
                f"model ({where}): state {s} lacks an entry for some action 0..{n_actions - 1}"
            )
        rows.append([list(table[s][a]) for a in range(n_actions)])
    nxt, prob, rew, term = padded(rows, where)
    initial = _initial(unwrapped, n, where)
    obs = one_hot_observations(unwrapped.observation_space)
    labels = transition_labels(labeller, unwrapped, nxt, prob, obs_of=_index_obs(unwrapped))
    return ExplicitModel(nxt, prob, rew, term, initial, obs, labels, source=where)


def _index_obs(unwrapped: Any) -> Callable[[int], Any]:
    start = int(unwrapped.observation_space.start)
    return lambda s: int(start + s)


def _initial(unwrapped: Any, n: int, where: str) -> np.ndarray:
    init = getattr(unwrapped, "initial_state_distrib", None)
    if init is None:
        raise ConfigError(
            f"model ({where}): the environment has no initial_state_distrib; name a model hook "
            "that gives the initial distribution"
        )
    return np.asarray(init, dtype=np.float64).reshape(n)


def transition_labels(
    labeller: Labeller,
    unwrapped: Any,
    nxt: np.ndarray,
    prob: np.ndarray,
    *,
    obs_of: Callable[[int], Any],
) -> dict[str, np.ndarray]:
    """The labelling hook on the next observation of every positive-probability outcome.

    Returns:
        label → ``(S, A, K)`` array (bool for atoms, float for signals; padding False/0).

    Raises:
        ConfigError: the hook fails on a model state, or returns other label names there.
    """
    out: dict[str, np.ndarray] = {}
    names: tuple[str, ...] | None = None
    for s, a, k in np.argwhere(prob > 0):
        s2 = int(nxt[s, a, k])
        try:
            got = labeller(obs_of(s2), int(a), {"prob": float(prob[s, a, k])}, unwrapped)
        except Exception as exc:  # the user's hook, on a state it may never have seen
            raise ConfigError(
                f"{labeller.source} failed on model state {s2} (the successor of state {s}, "
                f"action {a}): {type(exc).__name__}: {exc}"
            ) from None
        if names is None:
            names = tuple(got)
            for name, value in got.items():
                boolean = isinstance(value, (bool, np.bool_))
                out[name] = np.zeros(prob.shape, dtype=bool if boolean else np.float64)
        if tuple(got) != names:
            raise ConfigError(
                f"{labeller.source} returned labels {sorted(got)} on model state {s2} but "
                f"{sorted(names)} elsewhere; every state must get the same labels"
            )
        for name, value in got.items():
            out[name][s, a, k] = value
    return out


# ------------------------------------------------------------------ transition matrices
def matrix_model(unwrapped: Any, labeller: Labeller, *, source: str = "env") -> ExplicitModel:
    """The model of an environment exposing a transition matrix (MASA-Safe-RL's tabular form).

    Assumptions (MASA's matrices carry probabilities only):

    * ``get_transition_matrix()`` is an array of ``T[s, a, s']`` (shape ``(S, A, S)``) or, as
      MASA's own tabular environments store it, ``T[s', s, a]`` (shape ``(S, S, A)``); the
      shape decides, and when ``S == A`` the axis whose sums are 1. A mapping
      ``{(s, a): {s': p}}`` is accepted too.
    * Terminal states: the environment's ``terminal_states`` when it has them, else the
      absorbing states (every action a self-loop with probability 1); entering one terminates.
    * Rewards: ``reward_fn(s, a, s')`` when the environment has one, else 0 (then
      ``ltlsafe optimal`` has nothing to optimise; name a model hook instead).
    * Labels: the run's labelling hook when it names one; else the environment's
      ``label_fn(obs)``, a set of label names (MASA's), each name an atom that holds when listed.
    * The initial distribution: ``initial_state_distrib`` when present, else the observation
      of ``reset(seed=0)`` with probability 1.
    """
    n, n_actions = _discrete(unwrapped, source)
    where = f"{source} transition matrix"
    dense = _dense_matrix(unwrapped.get_transition_matrix(), n, n_actions, where)
    if np.isnan(dense).any():
        s, a = np.argwhere(np.isnan(dense))[0][:2]
        raise ConfigError(f"model ({where}): state {s}, action {a}: a probability is NaN")
    k = max(int((dense != 0).sum(axis=2).max()), 1)
    order = np.argsort(dense == 0, axis=2, kind="stable")[:, :, :k]  # nonzeros first
    prob = np.take_along_axis(dense, order, axis=2)
    nxt = np.where(prob != 0, order, np.arange(n)[:, None, None]).astype(np.int64)
    terminal = _terminal_states(unwrapped, dense, n)
    term = terminal[nxt] & ~terminal[:, None, None] & (prob > 0)
    rew = _matrix_rewards(unwrapped, nxt, prob)
    obs = one_hot_observations(unwrapped.observation_space)
    initial = (
        _initial(unwrapped, n, where)
        if getattr(unwrapped, "initial_state_distrib", None) is not None
        else _reset_initial(unwrapped, n)
    )
    labeller = labeller if labeller.target else _SetLabels(unwrapped, n, where)
    labels = transition_labels(labeller, unwrapped, nxt, prob, obs_of=_index_obs(unwrapped))
    return ExplicitModel(nxt, prob, rew, term, initial, obs, labels, source=where)


def _dense_matrix(raw: Any, n: int, n_actions: int, where: str) -> np.ndarray:
    """``(S, A, S)`` probabilities from any of the accepted forms."""
    if isinstance(raw, Mapping):
        dense = np.zeros((n, n_actions, n))
        for key, row in raw.items():
            try:
                s, a = (int(v) for v in key)
                items = row.items() if isinstance(row, Mapping) else enumerate(row)
                for s2, p in items:
                    if not 0 <= int(s2) < n:
                        raise ConfigError(
                            f"model ({where}): state {s}, action {a}: successor {s2} is "
                            f"outside the states 0..{n - 1}"
                        )
                    dense[s, a, int(s2)] += float(p)
            except (TypeError, ValueError, IndexError):
                raise ConfigError(
                    f"model ({where}): entry {key!r} is not (state, action) -> {{next: prob}}"
                ) from None
        return dense
    arr = np.asarray(raw, dtype=np.float64)
    if arr.shape == (n, n_actions, n) and arr.shape != (n, n, n_actions):
        return arr
    if arr.shape == (n, n, n_actions) and arr.shape != (n, n_actions, n):
        return np.transpose(arr, (1, 2, 0))  # T[s', s, a] -> T[s, a, s']
    if arr.shape == (n, n, n):  # S == A: the axis that sums to one
        if np.allclose(arr.sum(axis=2), 1.0):
            return arr
        return np.transpose(arr, (1, 2, 0))
    raise ConfigError(
        f"model ({where}): expected shape ({n}, {n_actions}, {n}) or ({n}, {n}, {n_actions}), "
        f"got {arr.shape}"
    )


def _terminal_states(unwrapped: Any, dense: np.ndarray, n: int) -> np.ndarray:
    given = getattr(unwrapped, "terminal_states", None)
    out = np.zeros(n, dtype=bool)
    if given is not None:
        out[np.asarray(list(given), dtype=np.int64)] = True
        return out
    idx = np.arange(n)
    return np.asarray((dense[idx, :, idx] == 1.0).all(axis=1))


def _matrix_rewards(unwrapped: Any, nxt: np.ndarray, prob: np.ndarray) -> np.ndarray:
    rew = np.zeros(prob.shape)
    reward_fn = getattr(unwrapped, "reward_fn", None)
    if callable(reward_fn):
        for s, a, k in np.argwhere(prob > 0):
            rew[s, a, k] = float(reward_fn(int(s), int(a), int(nxt[s, a, k])))
    return rew


def _reset_initial(unwrapped: Any, n: int) -> np.ndarray:
    obs, _ = unwrapped.reset(seed=0)
    init = np.zeros(n)
    init[int(obs) - int(unwrapped.observation_space.start)] = 1.0
    return init


class _SetLabels(Labeller):
    """MASA's ``label_fn(obs) -> set of names`` as a labelling: every name an atom."""

    def __init__(self, unwrapped: Any, n: int, where: str) -> None:
        label_fn = getattr(unwrapped, "label_fn", None)
        super().__init__("")
        if not callable(label_fn):
            self.names: Sequence[str] = ()
            return
        self.label_fn = label_fn
        self.source = "label_fn"
        start = int(unwrapped.observation_space.start)
        try:
            seen = set().union(*(set(label_fn(start + s)) for s in range(n)))
        except Exception as exc:
            raise ConfigError(f"model ({where}): label_fn failed: {exc}") from None
        self.names = sorted(str(x) for x in seen)

    def __call__(self, obs: Any, action: Any, info: Mapping[str, Any], env: Any) -> dict[str, Any]:
        if not self.names:
            return {}
        held = {str(x) for x in self.label_fn(obs)}
        return {name: name in held for name in self.names}
