"""The model-based shield's table: per product state, the risk of each action and the allowed set.

:func:`build_shield_table` explores the product of the environment's model with the spec's
monitor (:func:`~ltlsafe.mdp.product.build_product`), computes per state the least
probability of reaching a violated product state (value iteration,
:func:`~ltlsafe.mdp.solve.reach_values`, minimising over every action), and from it each
action's risk ``r(x, a) = Σ P(x' | x, a) · v(x')``. With ``δ = 0`` the allowed actions are
exactly the almost-sure safe ones (:func:`~ltlsafe.mdp.solve.safe_actions`, a greatest
fixpoint, so no floating-point threshold decides membership); with ``δ > 0`` those with
``r ≤ δ``. Where no action qualifies the least risky are allowed and the state is marked
hopeless (the runtime records a shield failure there). Importing this module registers the
builder with :mod:`ltlsafe.safety.model_shield`, which the constraint layer uses.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ltlsafe.errors import ConfigError
from ltlsafe.mdp.model import joint_action_index
from ltlsafe.mdp.product import DEFAULT_MAX_STATES, ProductKeys, ProductMDP, build_product
from ltlsafe.mdp.solve import reach_values, safe_actions
from ltlsafe.safety.model_shield import RISK_TIE, ShieldTable, register_table_builder

__all__ = ["build_shield_table", "table_from_product"]

#: Slack on ``r ≤ δ`` for ``δ > 0`` (value iteration stops at a residual of 1e-13).
DELTA_TOL = 1e-10


def table_from_product(product: ProductMDP, monitor: Any, delta: float) -> ShieldTable:
    """The :class:`ShieldTable` of an explored product (see the module docstring)."""
    t0 = time.perf_counter()
    mdp = product.mdp
    everything = np.ones((mdp.n_states, mdp.n_actions), dtype=bool)
    value = reach_values(mdp, product.violated, everything, maximise=False)
    risk = (mdp.matrix() @ value).reshape(mdp.n_states, mdp.n_actions)
    # A violated state has risk 1 whatever the action (the violation already happened).
    risk[product.violated] = 1.0
    least = risk.min(axis=1)
    if delta == 0.0:
        allowed = safe_actions(product)
    else:
        allowed = risk <= delta + DELTA_TOL
    hopeless: np.ndarray = np.asarray(~allowed.any(axis=1))
    allowed[hopeless] = risk[hopeless] <= least[hopeless, None] + RISK_TIE
    packer = ProductKeys(monitor)
    keys = packer.pack(product.model_keys, product.monitor, product.violated.astype(np.int64))
    mult, lookup = joint_action_index(product.actions)
    live = ~mdp.terminal & ~product.violated
    info = {
        "delta": float(delta),
        "product_states": int(mdp.n_states),
        "actions": int(mdp.n_actions),
        "explore_seconds": float(product.seconds),
        "solve_seconds": time.perf_counter() - t0,
        "hopeless_states": int((hopeless & live).sum()),
        "initial_risk": float(mdp.initial @ least),
    }
    return ShieldTable(
        keys=keys,
        q_mult=packer.mult,
        span=packer.span,
        risk=risk,
        least=least,
        allowed=allowed,
        hopeless=hopeless,
        action_mult=mult,
        action_lookup=lookup,
        delta=float(delta),
        info=info,
    )


def build_shield_table(
    model: Any, monitor: Any, delta: float, *, max_states: int = DEFAULT_MAX_STATES
) -> ShieldTable:
    """Explore the product of ``model`` with ``monitor`` and compute the shield's table.

    Args:
        model: the environment's exact transition model (``TransitionModel``).
        monitor: the compiled spec.
        delta: the per-state risk bound in ``[0, 1]``.
        max_states: stop with an error beyond this many product states.

    Raises:
        ConfigError: ``delta`` is off ``[0, 1]``, or the product is too large.
    """
    if not 0.0 <= float(delta) <= 1.0:
        raise ConfigError(f"shield_delta: must lie in [0, 1], got {delta!r}")
    t0 = time.perf_counter()
    product = build_product(model, monitor, max_states=max_states)
    table = table_from_product(product, monitor, float(delta))
    table.info["seconds"] = time.perf_counter() - t0
    return table


register_table_builder(build_shield_table)
