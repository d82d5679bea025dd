"""The LTL cost monitor shared by every constraint mode, on batched labels.

One :class:`CostMonitor` holds the compiled :class:`ltlsafe.logic` monitor and the automaton
state of ``N`` environment copies. Each environment step feeds it the labels the step
produced (``(N,)`` arrays per atom) and gets back the cost (the monitor's newly counted
violations, the Safety-Gymnasium ``info["cost"]`` convention) and the three-valued verdict.
The modes ``none``, ``penalty``, ``lagrangian`` and ``shield`` all read this one monitor, so a
cost means the same thing whichever mode trained the agent.

Autoreset pitfall (docs/design.md, "Finite traces"): the monitor must be stepped on the *last* step of an
episode before its state is reset; callers therefore call :meth:`CostMonitor.step` first
and :meth:`CostMonitor.reset_where` with the done mask afterwards.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import numpy as np

from ltlsafe.errors import ConfigError, LabelError

#: The constraint modes, in the order the docs list them.
MODES: tuple[str, ...] = ("none", "penalty", "lagrangian", "shield")


class MonitorLike(Protocol):
    """The part of :class:`ltlsafe.logic.Monitor` the safety layer uses (docs/contracts.md)."""

    atoms: tuple[str, ...]
    n_states: tuple[int, ...]

    def reset(self, n: int) -> np.ndarray: ...

    def step(
        self, state: np.ndarray, labels: Mapping[str, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...

    def final(self, state: np.ndarray, *, truncated: Any) -> np.ndarray: ...


def compile_spec(spec: str) -> MonitorLike:
    """Compile ``spec`` with :func:`ltlsafe.logic.compile` (imported lazily)."""
    from ltlsafe.logic import compile as compile_ltl

    monitor: MonitorLike = compile_ltl(spec)
    return monitor


def check_mode(mode: str) -> str:
    """Return ``mode`` if it is a known constraint mode, else raise :class:`ConfigError`."""
    if mode not in MODES:
        raise ConfigError(f"mode: unknown constraint mode {mode!r}; allowed: {', '.join(MODES)}")
    return mode


def check_atoms(monitor: MonitorLike, label_names: Sequence[str], spec: str = "") -> None:
    """Raise :class:`LabelError` if the monitor reads an atom the environment does not label.

    Args:
        monitor: The compiled spec.
        label_names: The labels the environment produces.
        spec: The spec text, for the message.
    """
    missing = [a for a in monitor.atoms if a not in set(label_names)]
    if missing:
        raise LabelError(
            f"spec {spec!r} reads {', '.join(map(repr, missing))}, which the environment does "
            f"not label; labels available: {', '.join(label_names)}"
        )


class CostMonitor:
    """The monitor state of ``num_envs`` copies, stepped on batched labels.

    With one copy and a monitor that has the plain-Python single-environment step
    (:meth:`ltlsafe.logic.Monitor.step_one`), :meth:`step_one` advances it without numpy;
    the state then lives in a tuple, and :attr:`state` builds the ``(1, n_automata)`` array
    only when someone reads it.

    Args:
        monitor: A compiled spec (:func:`ltlsafe.logic.compile`).
        num_envs: Number of environment copies ``N``.
    """

    def __init__(self, monitor: MonitorLike, num_envs: int) -> None:
        self.monitor = monitor
        self.num_envs = int(num_envs)
        self._bind_step_one()
        self._array: np.ndarray | None = None
        self._one: tuple[int, ...] | None = None
        self.reset()

    def _bind_step_one(self) -> None:
        monitor = self.monitor
        self._step_one = getattr(monitor, "step_one", None) if self.num_envs == 1 else None
        direct = getattr(monitor, "one_step_function", None)
        if self._step_one is not None and callable(direct):
            self._step_one = direct()  # the generated function itself: one call less per step
        #: Whether :meth:`step_one` takes the plain-Python path (one copy, a capable monitor).
        self.scalar = all(
            callable(getattr(monitor, name, None))
            for name in ("step_one", "reset_one", "final_one")
        ) and callable(self._step_one)

    def __getstate__(self) -> dict[str, Any]:
        """The state to pickle: without the monitor's generated step (bound again on load)."""
        state = dict(self.__dict__)
        state.pop("_step_one", None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        scalar = state.get("scalar")
        self.__dict__.update(state)
        self._bind_step_one()
        self.scalar = bool(scalar) and self.scalar  # a path forced off stays off

    @property
    def state(self) -> np.ndarray:
        """``(N, n_automata)`` int32 automaton states."""
        if self._array is None:
            self._array = np.array([self._one], dtype=np.int32)
        return self._array

    @state.setter
    def state(self, value: np.ndarray) -> None:
        self._array = value
        self._one = None

    @property
    def atoms(self) -> tuple[str, ...]:
        """The label names the spec reads."""
        return tuple(self.monitor.atoms)

    @property
    def n_states(self) -> tuple[int, ...]:
        """States per automaton (for one-hot observation augmentation)."""
        return tuple(self.monitor.n_states)

    def reset(self) -> None:
        """Reset every copy to the monitor's initial state."""
        if self.scalar:
            self._one = self.monitor.reset_one()  # type: ignore[attr-defined]
            self._array = None
        else:
            self.state = self.monitor.reset(self.num_envs)

    def reset_where(self, mask: np.ndarray) -> None:
        """Reset the copies where ``mask`` is true (their episodes ended)."""
        if mask.any():
            if self.scalar:  # one copy, and it is masked
                self.reset()
                return
            fresh = self.monitor.reset(self.num_envs)
            self.state = np.where(mask[:, None], fresh, self.state)

    def step(self, labels: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Advance every copy on the labels of one step.

        Args:
            labels: Name → ``(N,)`` array; extra names are ignored.

        Returns:
            ``(cost, verdict)``: float32 ``(N,)`` newly counted violations, and int8 ``(N,)``
            verdicts after the step.
        """
        self.state, verdict, violations = self.monitor.step(self.state, labels)
        return violations.astype(np.float32), verdict

    def step_one(self, labels: Mapping[str, Any]) -> tuple[int, int]:
        """Advance the one copy on one step's labels (Python scalars); needs :attr:`scalar`.

        Returns:
            ``(violations, verdict)`` as ints — the same numbers :meth:`step` gives.
        """
        one = self._one
        if one is None:
            one = tuple(self.state[0].tolist())
        self._one, verdict, violations = self._step_one(one, labels)  # type: ignore[misc]
        self._array = None
        return violations, verdict

    def final_one(self, *, truncated: bool) -> int:
        """The one copy's end-of-episode verdict (``Monitor.final_one``)."""
        one = self._one if self._one is not None else tuple(self.state[0].tolist())
        verdict: int = self.monitor.final_one(one, truncated=truncated)  # type: ignore[attr-defined]
        return verdict

    def peek(self, labels: Mapping[str, np.ndarray], state: np.ndarray | None = None) -> np.ndarray:
        """The violations a step on ``labels`` would count, without changing the state.

        ``labels`` may have shape ``(N, K)`` (K candidate actions per copy); the state is
        repeated per candidate, so the monitor runs on a copy (it is pure by contract).

        Returns:
            int32 violations of shape ``(N,)`` or ``(N, K)``.
        """
        base = self.state if state is None else state
        # Only the labels the spec reads are reshaped (the cores predict every label).
        read = [name for name in self.monitor.atoms if name in labels]
        first = labels[read[0]] if read else next(iter(labels.values()), None)
        if first is None or np.ndim(first) == 1:
            _, _, violations = self.monitor.step(base, labels)
            return np.asarray(violations)
        n, k = np.shape(first)
        flat = {name: np.asarray(labels[name]).reshape(n * k) for name in read}
        rep = base if k == 1 else np.repeat(base, k, axis=0)
        _, _, violations = self.monitor.step(rep, flat)
        return np.asarray(violations).reshape(n, k)
