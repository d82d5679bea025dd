"""The shield sources of a training config: the model shield's table (built once per process), the lookahead search.

``shield_kind: model`` needs the environment's exact model (its profile's ``model``, a
Gymnasium toy-text table or the config's ``model`` hook) and a core that reports each copy's
model state (``core.model_states()``: ``(N, D)`` states, encoded by the model's
``encode_core_states`` when it has one, else by ``encode``). The table
(:class:`~ltlsafe.safety.model_shield.ShieldTable`) is computed by the MDP layer's registered
builder and cached per (environment, options, spec, δ), so training and the evaluations that
follow it in one process pay for it once.

``shield_kind: lookahead`` needs a core that can install a search in its copies
(``set_lookahead``, ``lookahead_values``: the generic Gymnasium core with
``shield_simulate: true``) and an action space with a finite set of joint actions.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import numpy as np

from ltlsafe.errors import ConfigError
from ltlsafe.safety.action_mask import joint_actions
from ltlsafe.safety.constraint import CostMonitor, MonitorLike
from ltlsafe.safety.lookahead import (
    DEFAULT_HORIZON,
    MAX_BRANCHING,
    LookaheadSearch,
    LookaheadShield,
)
from ltlsafe.safety.model_shield import ModelShield, ShieldTable, build_table, shield_model

_CACHE: dict[str, tuple[ShieldTable, Any]] = {}


def shield_table(config: Any, monitor: MonitorLike) -> tuple[ShieldTable, Any]:
    """The (cached) :class:`ShieldTable` of a config (``TrainConfig``) and the model it is of
    (the time-unbounded model with ``shield_horizon: unbounded``).

    Raises:
        ConfigError: the environment has no exact model.
    """
    profile, options = config.profile, config.core_options
    if not profile.model_available(options):
        raise ConfigError(
            f"shield_kind: 'model' needs an environment with an exact model (a profile model, "
            f"a Gymnasium P table or transition matrix, or a config model hook); {config.env!r} "
            "has none — use shield_kind: one_step"
        )
    key = json.dumps(
        [
            config.env,
            options,
            config.resolved_spec,
            float(config.shield_delta),
            config.shield_horizon,
        ],
        sort_keys=True,
        default=str,
    )
    if key not in _CACHE:
        model = shield_model(profile.make_model(options), config.shield_horizon)
        _CACHE[key] = (build_table(model, monitor, float(config.shield_delta)), model)
    return _CACHE[key]


def model_shield_source(
    config: Any, core: Any, monitor: MonitorLike
) -> Callable[[CostMonitor], ModelShield]:
    """The layer's ``shield_source`` for ``shield_kind: model`` on ``core``'s copies.

    Raises:
        ConfigError: no exact model, or the core has no ``model_states`` hook.
    """
    states = getattr(core, "model_states", None)
    if not callable(states):
        raise ConfigError(
            "shield_kind: 'model' needs the environment core to report its copies' model "
            "states (a model_states() method; Gymnasium environments: env.unwrapped.s or the "
            "environment's own model_state() hook); this core has none"
        )
    table, model = shield_table(config, monitor)
    encode = getattr(model, "encode_core_states", None) or model.encode

    def build(cost_monitor: CostMonitor) -> ModelShield:
        return ModelShield(table, cost_monitor, lambda: encode(states()))

    return build


def lookahead_shield_source(
    config: Any, core: Any, monitor: MonitorLike, nvec: np.ndarray
) -> Callable[[CostMonitor], LookaheadShield]:
    """The layer's ``shield_source`` for ``shield_kind: lookahead`` on ``core``'s copies.

    Raises:
        ConfigError: the core cannot simulate its copies, the actions are continuous, or
            there are more joint actions than :data:`~ltlsafe.safety.lookahead.MAX_BRANCHING`.
    """
    if not callable(getattr(core, "set_lookahead", None)):
        raise ConfigError(
            f"shield_kind: 'lookahead' simulates copies of a Gymnasium environment (env: "
            f"gym:<id>, shield_simulate: true); {config.env!r} cannot be simulated — use "
            "shield_kind: one_step or model"
        )
    nvec = np.asarray(nvec, dtype=np.int64).reshape(-1)
    total = int(np.prod(nvec)) if nvec.size else 0
    if not nvec.size or total > MAX_BRANCHING:
        what = "continuous (Box) actions" if not nvec.size else f"{total} joint actions"
        raise ConfigError(
            f"shield_kind: 'lookahead' branches over every joint action at each simulated "
            f"step (at most {MAX_BRANCHING}); this environment has {what} — use shield_kind: "
            "one_step"
        )
    horizon = int(config.shield_horizon or DEFAULT_HORIZON)
    core.set_lookahead(LookaheadSearch(monitor, horizon, joint_actions(nvec)))

    def build(cost_monitor: CostMonitor) -> LookaheadShield:
        return LookaheadShield(cost_monitor, nvec, horizon, core.lookahead_values)

    return build
