"""Simulated copies of one environment, for the lookahead shield's search (``shield_kind: lookahead``).

:class:`CopySimulator` is the search's view of one copy (the ``Simulator`` of
:mod:`ltlsafe.safety.lookahead`): its current state is the copy's live wrapper chain below
:class:`~ltlsafe.envs.generic.single.Labelled`, and a simulated step deep-copies a state,
gives the copy a generator of its own (as ``shield_simulate`` does: on a stochastic
environment a simulated step is one sample) and steps it, labelling the outcome with the
config's labelling. ``clone()``/``restore()`` is not used here: a search holds many states at
once, and a deep copy is one.

The *state key* lets the search memoise (across decisions and copies): it must determine the
labels of every continuation. In order: the environment's own ``state_key()`` (any layer of
the chain; return something hashable), its model state (``model_state()``, or the toy-text
``env.unwrapped.s``), MiniGrid's ``hash()`` of the grid, agent position and direction (with
what the agent carries). Without one the search still prunes, but remembers nothing.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Hashable, Mapping
from typing import Any

import gymnasium
import numpy as np

#: Attributes of Gymnasium's toy-text cores that no step changes: their transition table
#: (``P``: for FrozenLake 8x8 a dict of 64 × 4 lists, most of a deep copy's work) and map.
_READ_ONLY_CORE = ("P", "desc")
#: Attributes of every layer of such a chain that no step changes (a space holds a
#: generator of its own, which a simulated step never draws from).
_READ_ONLY_LAYER = ("observation_space", "action_space", "spec", "metadata")


def simulation_copy(env: gymnasium.Env[Any, Any]) -> gymnasium.Env[Any, Any]:
    """``copy.deepcopy(env)``, sharing a toy-text chain's read-only parts with ``env``.

    Only Gymnasium's own toy-text environments are known never to change them in a step
    (their tables and map, each layer's spaces and spec); any other environment is copied
    whole.
    """
    core = env.unwrapped
    memo: dict[int, Any] = {}
    if type(core).__module__.startswith("gymnasium.envs.toy_text"):
        shared = [getattr(core, name, None) for name in _READ_ONLY_CORE]
        layer: Any = env
        while layer is not None:  # every wrapper down to the core; names public or cached
            own = vars(layer)
            shared += [own.get(key) for name in _READ_ONLY_LAYER for key in (name, f"_{name}")]
            layer = getattr(layer, "env", None)
        for value in shared:
            if value is not None:
                memo[id(value)] = value
    return copy.deepcopy(env, memo)


def set_generator(env: gymnasium.Env[Any, Any], generator: np.random.Generator) -> None:
    """Give the environment (its unwrapped core) ``generator`` as its random state."""
    env.unwrapped._np_random = generator  # type: ignore[attr-defined]


def _method(env: Any, name: str) -> Any:
    """A callable attribute of any layer of the chain, or ``None``."""
    try:
        value = env.get_wrapper_attr(name)
    except AttributeError:
        return None
    return value if callable(value) else None


def _hashable(value: Any) -> Hashable:
    """``value`` as a hashable key (arrays become tuples, numpy scalars Python ones)."""
    if isinstance(value, np.ndarray):
        return (value.shape, tuple(value.ravel().tolist()))
    if isinstance(value, np.generic):
        return value.item()  # type: ignore[no-any-return]
    if isinstance(value, (list, tuple)):
        return tuple(_hashable(v) for v in value)
    hash(value)  # an unhashable key is the hook's error, named by the caller
    return value  # type: ignore[no-any-return]


def _minigrid_key(env: Any) -> Hashable:
    core = env.unwrapped
    carrying = core.carrying.encode() if core.carrying is not None else None
    return (core.hash(), carrying)


def _own_key(name: str) -> Callable[[Any], Hashable]:
    """The key from the chain's own ``name()`` method, looked up on each simulated copy."""

    def key(state: Any) -> Hashable:
        return _hashable(state.get_wrapper_attr(name)())

    return key


def key_function(env: gymnasium.Env[Any, Any]) -> Callable[[Any], Hashable] | None:
    """How to key a copy of ``env``'s chain (module docstring), or ``None``."""
    for name in ("state_key", "model_state"):
        if _method(env, name) is not None:
            return _own_key(name)
    core = env.unwrapped
    if getattr(core, "s", None) is not None:
        return lambda state: _hashable(state.unwrapped.s)
    if type(core).__module__.startswith("minigrid") and callable(getattr(core, "hash", None)):
        return _minigrid_key
    return None


class CopySimulator:
    """One copy's states for the lookahead search (see the module docstring).

    Args:
        env: The copy's live chain (below the labelling layer); never stepped here.
        labeller: The config's labelling, called as ``(obs, action, info, unwrapped)``.
        action: Turns a candidate row ``(m,)`` into the environment's action.
        generator: Returns a fresh generator for each simulated copy.
    """

    def __init__(
        self,
        env: gymnasium.Env[Any, Any],
        labeller: Callable[..., Mapping[str, Any]],
        action: Callable[[np.ndarray], Any],
        generator: Callable[[], np.random.Generator],
    ) -> None:
        self.env = env
        self.labeller = labeller
        self.action = action
        self.generator = generator
        self._key = key_function(env)

    def root(self) -> Any:
        """The copy's current state: its live chain (only copies of it are stepped)."""
        return self.env

    def step(self, state: Any, candidate: np.ndarray) -> tuple[Any, Mapping[str, Any], bool, bool]:
        """``(copy after the step, its labels, terminated, truncated)``; ``state`` unchanged."""
        sim = simulation_copy(state)
        set_generator(sim, self.generator())
        action = self.action(candidate)
        obs, _, terminated, truncated, info = sim.step(action)
        labels = self.labeller(obs, action, dict(info), sim.unwrapped)
        return sim, labels, bool(terminated), bool(truncated)

    def key(self, state: Any) -> Hashable | None:
        """The state's key, or ``None`` when the environment offers none."""
        return None if self._key is None else self._key(state)
