"""The model-based shield: allowed actions from the product of an exact model with the spec.

The one-step shield (:mod:`ltlsafe.safety.shield`) blocks an action only when that very step
would count a violation. Where the environment has an exact model, the shield can look
further: on the product MDP of the model with the spec's monitor, every product state ``x``
(model state, monitor state, "a violation already happened") and joint action ``a`` get the
*risk* ``r(x, a)``: the least probability of a violation within the episode when ``a`` is
taken in ``x`` and the best actions afterwards. The shield allows the actions with
``r(x, a) ≤ δ`` (``shield_delta``); with ``δ = 0`` these are the actions that keep the
product, with probability 1, in the states from which a violation can still be avoided for
ever (the almost-sure safe region, a greatest fixpoint). Where no action meets ``δ`` the
shield allows the least risky actions instead (every action whose risk is within ``1e-12``
of the least) and records a *shield failure*, together with that least risk.

This module holds the runtime half: :class:`ShieldTable` (the arrays computed once, at
build time, by the MDP layer: :mod:`ltlsafe.mdp.shield_table`, which registers itself with
:func:`register_table_builder`), and :class:`ModelShield`, the source of the allowed set that
the :class:`~ltlsafe.safety.shield.Shield` asks instead of predicting labels. Candidate order
and tie-break are the shield's own (fewest changed sub-actions, then the policy's most
probable, then a fixed order), so both kinds differ only in which actions are allowed.

The bound is per state: with ``δ > 0`` each decision keeps the risk of *its* next steps at
most ``δ``, but the episode can take several such risks, so the probability of a violation
over the whole episode can exceed ``δ``. ``ltlsafe verify --induced`` reports that
episode-level value exactly (the product chain of the shielded policy).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ltlsafe.errors import ConfigError
from ltlsafe.logic.monitor import Verdict
from ltlsafe.safety.constraint import CostMonitor, MonitorLike

#: Shield kinds (config ``shield_kind``), the default first.
SHIELD_KINDS = ("one_step", "model", "lookahead")
#: What the model shield's risk counts (config ``shield_horizon``), the default first.
SHIELD_HORIZONS = ("episode", "unbounded")
#: Risks within this of the least count as the least (the fallback's "least risky actions").
RISK_TIE = 1e-12


@dataclass(frozen=True)
class ShieldTable:
    """The model shield's allowed actions per product state, as arrays.

    Attributes:
        keys: ``(n,)`` sorted int64 product keys ``model_key · span + q_code · 2 + violated``.
        q_mult: ``(n_automata,)`` mixed-radix multipliers of the monitor state (``q_code``).
        span: ``2 · Π n_states`` (the monitor part of a key).
        risk: ``(n, A)`` least probability of a violation within the episode after each
            joint action (then the best play).
        least: ``(n,)`` the least risk of each state (``min_a risk``).
        allowed: ``(n, A)`` bool, the actions the shield allows (never empty per state).
        hopeless: ``(n,)`` bool, no action meets ``delta`` (the least risky are allowed).
        action_mult: mixed-radix multipliers of joint actions; ``action_lookup`` maps the
            mixed-radix code to the column of ``risk``.
        delta: the per-state risk bound.
        info: JSON-ready facts (states, seconds, the safe region's size).
    """

    keys: np.ndarray
    q_mult: np.ndarray
    span: int
    risk: np.ndarray
    least: np.ndarray
    allowed: np.ndarray
    hopeless: np.ndarray
    action_mult: np.ndarray
    action_lookup: np.ndarray
    delta: float
    info: dict[str, Any]

    def ids(self, model_keys: np.ndarray, q: np.ndarray, violated: np.ndarray) -> np.ndarray:
        """Row of each ``(model key, monitor state, violated)`` triple.

        Raises:
            ConfigError: a triple that is not a state of the product (the environment's
                state is not one its model reaches from the initial states).
        """
        key = (
            np.asarray(model_keys, dtype=np.int64) * self.span
            + (np.asarray(q, dtype=np.int64) @ self.q_mult) * 2
            + np.asarray(violated, dtype=np.int64)
        )
        pos = np.minimum(np.searchsorted(self.keys, key), len(self.keys) - 1)
        bad = self.keys[pos] != key
        if bad.any():
            raise ConfigError(
                f"shield_kind 'model': the environment is in a state its model does not reach "
                f"(model key {int(np.asarray(model_keys).reshape(-1)[np.flatnonzero(bad)[0]])}); "
                "the model (the profile's model or the config's model hook) must describe the "
                "environment the shield runs on"
            )
        return pos

    def columns(self, actions: np.ndarray) -> np.ndarray:
        """Column of each joint action ``(..., m)`` in :attr:`risk`."""
        code = np.asarray(actions, dtype=np.int64) @ self.action_mult
        return self.action_lookup[code]


class ModelShield:
    """The allowed-set source of a :class:`~ltlsafe.safety.shield.Shield` from a table.

    Args:
        table: The precomputed :class:`ShieldTable`.
        monitor: The layer's cost monitor (its state is read, never changed).
        model_keys: Returns ``(N,)`` ``model.encode`` of each copy's current model state
            (the environment core's ``model_states`` hook, encoded).
    """

    def __init__(
        self, table: ShieldTable, monitor: CostMonitor, model_keys: Callable[[], np.ndarray]
    ) -> None:
        self.table = table
        self.monitor = monitor
        self.model_keys = model_keys
        #: ``(N,)`` a violation happened in the copy's current episode (part of the state).
        self.violated = np.zeros(monitor.num_envs, dtype=bool)
        self._current: np.ndarray | None = None  # table rows of this step (one lookup)

    def _ids(self) -> np.ndarray:
        if self._current is None:
            self._current = self.table.ids(self.model_keys(), self.monitor.state, self.violated)
        return self._current

    def unsafe(self, candidates: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """``(N, K)`` 1 where candidate ``(N, K, m)`` is not allowed, else 0."""
        allowed = self.table.allowed[self._ids()[:, None], self.table.columns(candidates)]
        return (~allowed).astype(np.int64)

    def status(self) -> tuple[np.ndarray, np.ndarray]:
        """``(hopeless (N,), least risk (N,))`` of the copies' current states."""
        ids = self._ids()
        return self.table.hopeless[ids], self.table.least[ids]

    def observe(self, cost: np.ndarray, verdict: np.ndarray) -> None:
        """Record the step's violations (after the monitor stepped)."""
        self.violated |= (np.asarray(cost) > 0) | (np.asarray(verdict) == Verdict.VIOLATED)
        self._current = None  # the environment and the monitor have moved on

    def reset_where(self, mask: np.ndarray) -> None:
        """New episodes in the masked copies."""
        self.violated[np.asarray(mask, dtype=bool)] = False
        self._current = None


#: ``builder(model, monitor, delta) -> ShieldTable`` (registered by the MDP layer).
TableBuilder = Callable[[Any, MonitorLike, float], ShieldTable]
_BUILDERS: list[TableBuilder] = []


def register_table_builder(builder: TableBuilder) -> None:
    """Register the function that computes a :class:`ShieldTable` from a model and a spec.

    The computation needs the product MDP, which lives in a layer above this one; that
    layer registers its builder when it is imported (``import ltlsafe.mdp``).
    """
    if builder not in _BUILDERS:
        _BUILDERS.append(builder)


def build_table(model: Any, monitor: MonitorLike, delta: float) -> ShieldTable:
    """The :class:`ShieldTable` of ``model`` under ``monitor`` (the registered builder).

    Raises:
        ConfigError: no builder is registered (``ltlsafe.mdp`` was never imported).
    """
    if not _BUILDERS:
        raise ConfigError(
            "shield_kind 'model': no shield-table builder is registered; import ltlsafe.mdp "
            "first (the ltlsafe command line and ltlsafe.verify do)"
        )
    return _BUILDERS[-1](model, monitor, delta)


def check_shield_kind(
    kind: str, delta: float, horizon: int | str | None = None, simulate: bool = False
) -> None:
    """Raise :class:`ConfigError` for an unknown ``shield_kind``, a ``shield_delta`` off
    [0, 1], or a ``shield_horizon`` the kind does not take: ``episode``/``unbounded`` for
    the model shield, a whole number >= 1 for a lookahead shield on simulated copies, none
    for the one-step shield."""
    if kind not in SHIELD_KINDS:
        raise ConfigError(
            f"shield_kind: unknown value {kind!r}; allowed: {', '.join(SHIELD_KINDS)}"
        )
    if not 0.0 <= float(delta) <= 1.0:
        raise ConfigError(f"shield_delta: must lie in [0, 1], got {delta!r}")
    if horizon is not None:
        _check_horizon(kind, horizon)
    if kind == "lookahead" and not simulate:
        raise ConfigError(
            "shield_kind: 'lookahead' searches simulated copies of the environment: a "
            "deterministic Gymnasium environment (env: gym:<id>) with shield_simulate: true"
        )


def _check_horizon(kind: str, horizon: int | str) -> None:
    if kind == "model":
        if horizon not in SHIELD_HORIZONS:
            raise ConfigError(
                f"shield_horizon: shield_kind 'model' counts its risk within one of "
                f"{', '.join(SHIELD_HORIZONS)}, got {horizon!r}"
            )
    elif kind == "lookahead":
        if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
            raise ConfigError(
                f"shield_horizon: shield_kind 'lookahead' needs a whole number >= 1, got "
                f"{horizon!r}"
            )
    else:
        raise ConfigError(
            f"shield_horizon: shield_kind {kind!r} takes no horizon (leave shield_horizon "
            "empty); 'model' takes episode or unbounded, 'lookahead' a number of steps"
        )


def shield_model(model: Any, horizon: int | str | None) -> Any:
    """The model whose risks the shield uses: ``model`` itself for ``episode`` (the
    default, ``None``); for ``unbounded`` its time-unbounded version (``model.untimed()``,
    when it carries a step counter; a model without one is already unbounded)."""
    untimed = getattr(model, "untimed", None)
    if horizon == "unbounded" and callable(untimed):
        return untimed()
    return model
