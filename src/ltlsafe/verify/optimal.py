"""Exact optimal reference policies on an environment's transition model.

For an environment whose profile names an exact model (``EnvProfile.model``), two
references to measure trained agents by, both optimal for what PPO maximises — the
expected **discounted** environment return at the config's ``gamma``:

* **unconstrained** — the optimal policy of the model alone (mode ``none``: no safety
  signal reaches the learner);
* **safe** — the optimal policy among those that never violate the spec: value iteration
  on the product of the model with the spec's monitor (:mod:`ltlsafe.mdp.product`),
  restricted to the actions that keep the product, with probability 1, out of the states
  where a violation has happened (the largest such set, a greatest fixpoint). It earns no
  penalty (it never violates), so its return is the environment's. When the initial
  states are outside that set no policy avoids violations with certainty, and the row is
  ``None``; the **least-risk** row takes its place: the optimal policy among those with
  the least probability of a violation (actions within ``RISK_TIE`` of the least risk).

``least_p_violation`` is that least probability over every policy, whatever its reward
(0 when a safe policy exists). On a slippery grid where waiting anywhere eventually slips
into the hazard it is the least risk of a policy that reaches the goal
(:func:`ltlsafe.mdp.solve.reach_values` explains why it is not computed by iterating the
minimum from below).

**Which optimum.** The model is the time-unbounded chain (its state has no step counter)
and the solution is a stationary deterministic policy: optimal for the infinite-horizon
discounted return, which is what PPO optimises — it bootstraps the value at a truncation
(``TimeLimit.truncated``), so the step limit is not part of its objective. The limit would
change any policy's discounted return by at most ``gamma**horizon · max |V|``, reported as
``cap_bound``. Potential-based shaping does not change the optimum.

Solving: a few value-iteration sweeps, then policy iteration with exact (sparse direct)
policy evaluation, until no action improves by more than ``tol``; ties go to the action
listed first in ``model.actions``. Each policy is then checked exactly on the DTMC it
induces on the product (:func:`ltlsafe.verify.check`): undiscounted expected steps and
profile reward totals until the episode ends (infinite when it may never end),
P(violation), P(done) and P(done within the step limit). Because ties can hide a range,
``p_violation_range`` gives the least and the largest P(violation) over *every*
reward-optimal policy (all tied actions, history through the monitor included).

Speed (the 2-core machine): the default Nuclear Plant (56,221 model states, 25 joint
actions, 4 outcomes) explores, solves both policies and checks them in a few seconds;
``OptimalReport.timings`` records each part.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from ltlsafe.errors import ConfigError
from ltlsafe.mdp.product import ProductMDP, build_product
from ltlsafe.mdp.solve import TIE_TOL, reach_probability, reach_values, safe_actions, solve
from ltlsafe.verify.check import check
from ltlsafe.verify.model.dtmc import DTMC
from ltlsafe.verify.summary import table

__all__ = [
    "OptimalReport",
    "PolicyRow",
    "compute_optimal",
    "format_report",
    "load_config",
    "optimal_references",
]

#: Risks within this of the least count as the least (the least-risk row's actions).
RISK_TIE = 1e-12


def policy_chain(product: ProductMDP, policy: np.ndarray) -> DTMC:
    """The DTMC a product policy induces, restricted to the states it reaches.

    Labels ``done`` (terminal) and ``violated``; rewards ``steps`` (1 per step before the
    end) and each of the product's quantities (the profile's reward structures).
    """
    mdp = product.mdp
    n = mdp.n_states
    rows = np.arange(n)
    prob, nxt = mdp.prob[rows, policy], mdp.nxt[rows, policy]
    keep = prob > 0
    src = np.broadcast_to(rows[:, None], prob.shape)[keep]
    full = sp.csr_array((prob[keep], (src, nxt[keep])), shape=(n, n))
    seen = mdp.initial > 0
    frontier = seen.copy()
    while frontier.any():
        reached = (full.T @ frontier.astype(np.float64)) > 0
        frontier = reached & ~seen
        seen |= reached
    states = np.flatnonzero(seen)
    chain = full[states][:, states]
    chain.sum_duplicates()
    sums = np.asarray(chain.sum(axis=1)).reshape(-1)
    chain.data /= np.repeat(sums, np.diff(chain.indptr))  # rounding of the model's p's
    rewards = {"steps": (~mdp.terminal[states]).astype(np.float64)}
    for name, values in mdp.quantities.items():
        rewards[name] = np.maximum(values[states, policy[states]], 0.0)
    labels = {"done": mdp.terminal[states], "violated": product.violated[states]}
    return DTMC(chain, mdp.initial[states], labels, rewards, state_keys=product.states[states])


@dataclass
class PolicyRow:
    """One reference policy, checked exactly on the DTMC it induces.

    Attributes:
        steps: expected steps until the episode ends (undiscounted; inf if it may not end).
        totals: profile reward structure → expected total until the end (undiscounted).
        p_violation: probability that the spec is ever violated.
        p_done: probability that the episode ends; ``p_done_within_horizon`` within the
            step limit.
        discounted_return: the objective: expected discounted environment return.
        chain_states: states of the induced DTMC.
    """

    steps: float
    totals: dict[str, float]
    p_violation: float
    p_done: float
    p_done_within_horizon: float
    discounted_return: float
    chain_states: int

    def row(self) -> dict[str, float]:
        """``{"steps", <each reward structure>, "p_violation"}``: the reference-table row."""
        return {"steps": self.steps, **self.totals, "p_violation": self.p_violation}


def _check_policy(
    product: ProductMDP, policy: np.ndarray, value: float, horizon: int, backend: str
) -> PolicyRow:
    dtmc = policy_chain(product, policy)
    names = list(product.mdp.quantities)
    props = [
        'R{"steps"}=? [F "done"]',
        *(f'R{{"{name}"}}=? [F "done"]' for name in names),
        'P=? [F "violated"]',
        'P=? [F "done"]',
        f'P=? [F<={int(horizon)} "done"]',
    ]
    values = check(dtmc, props, backend=backend)
    k = len(names)
    return PolicyRow(
        steps=values[0],
        totals=dict(zip(names, values[1 : 1 + k])),
        p_violation=values[1 + k],
        p_done=values[2 + k],
        p_done_within_horizon=values[3 + k],
        discounted_return=value,
        chain_states=dtmc.n_states,
    )


# ------------------------------------------------------------------------- the report
@dataclass
class OptimalReport:
    """Both reference policies of one configuration, and how they were obtained.

    Attributes:
        env, env_options, spec: what was solved.
        gamma: the discount the policies are optimal for (the config's PPO ``gamma``).
        horizon: the step limit (for ``p_done_within_horizon``; not part of the objective).
        cap_bound: largest change of a discounted return the step limit could make.
        unconstrained, safe: the rows (``safe`` is ``None`` when no policy avoids
            violations with probability 1).
        least_risk: when ``safe`` is ``None``, the optimal policy among those of least
            P(violation); else ``None`` (it would be the safe row).
        least_p_violation: the least P(violation) of any policy from the start.
        penalised: the optimum of what mode ``penalty`` maximises — the environment reward
            minus ``penalty_coef`` per counted violation (a policy of the product, which
            sees the monitor state): whether the penalty alone makes the optimum safe.
        penalty_coef: the coefficient of ``penalised``.
        p_violation_range: ``(least, largest)`` P(violation) over every reward-optimal
            unconstrained policy (ties).
        sizes: model states, product states, joint actions.
        timings: seconds per part.
    """

    env: str
    env_options: dict[str, Any]
    spec: str
    gamma: float
    horizon: int
    cap_bound: float
    unconstrained: PolicyRow
    safe: PolicyRow | None
    least_risk: PolicyRow | None
    least_p_violation: float
    penalised: PolicyRow
    penalty_coef: float
    p_violation_range: tuple[float, float]
    sizes: dict[str, int] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)

    def rows(self) -> dict[str, dict[str, float] | None]:
        """``{"unconstrained": row, "safe": row or None}`` (what ``--json`` prints)."""
        return {
            "unconstrained": self.unconstrained.row(),
            "safe": None if self.safe is None else self.safe.row(),
        }

    def to_json(self) -> dict[str, Any]:
        """Every field, JSON-ready (inf stays a float: write with ``ltlsafe.atomic``)."""
        return asdict(self)


def _model_and_product(config: Any) -> tuple[Any, ProductMDP]:
    """The profile and the explored product of a config (one-line errors first)."""
    profile = config.profile
    options = config.core_options
    if not profile.model_available(options):
        raise ConfigError(
            f"env: environment {profile.name!r} has no exact transition model (its profile's "
            "`model` is empty; a Gymnasium environment needs a P table, a transition matrix "
            "or a config `model: module:function`), which optimal reference policies need"
        )
    if not 0.0 <= config.gamma < 1.0:
        raise ConfigError(
            f"gamma: optimal references need a discount in [0, 1), got {config.gamma}"
        )
    config.check_environment()  # options, spec and its labels
    from ltlsafe.logic import compile as compile_ltl

    model = profile.make_model(options)
    # The objective is the infinite-horizon discounted return (see the module docstring):
    # a model that can carry the step counter is solved without it.
    untimed = getattr(model, "untimed", None)
    model = untimed() if callable(untimed) else model
    return profile, build_product(model, compile_ltl(config.resolved_spec), profile.rewards)


def compute_optimal(config: Any, *, backend: str = "builtin") -> OptimalReport:
    """Both reference policies of a training config (``env``, ``env_options``, ``spec``, ``gamma``).

    Args:
        config: a :class:`~ltlsafe.config.TrainConfig`.
        backend: the model checker of the exact evaluation.

    Raises:
        ConfigError: the environment has no exact model, its model reports no rewards, the
            spec does not fit it, or ``gamma`` is 1.
    """
    t0 = time.perf_counter()
    profile, product = _model_and_product(config)
    model_mdp, model_ids = product.model_mdp()
    gamma, mdp = float(config.gamma), product.mdp
    timings = {"explore": time.perf_counter() - t0}
    t0 = time.perf_counter()
    free = solve(model_mdp, gamma)
    allowed = safe_actions(product)
    starts = mdp.initial > 0
    safe = solve(mdp, gamma, allowed=allowed) if allowed[starts].any(1).all() else None
    coef = float(config.resolved_penalty_coef)
    penalised = solve(mdp, gamma, reward=mdp.reward - coef * mdp.cost)
    everything = np.ones((mdp.n_states, mdp.n_actions), dtype=bool)
    risk_values = reach_values(mdp, product.violated, everything, maximise=False)
    least = float(mdp.initial @ risk_values)
    least_risk = None
    if safe is None:  # no certainty: the best policy among the least risky
        risk = (mdp.matrix() @ risk_values).reshape(mdp.n_states, mdp.n_actions)
        lowest = risk <= risk.min(axis=1, keepdims=True) + RISK_TIE
        least_risk = solve(mdp, gamma, allowed=lowest)
    timings["solve"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    horizon = profile.horizon(config.core_options)

    def row(policy: np.ndarray, values: np.ndarray) -> PolicyRow:
        value = float(mdp.initial[starts] @ values[starts])  # the objective at the start
        return _check_policy(product, policy, value, horizon, backend)

    rows = (
        row(free.policy[model_ids], free.values[model_ids]),
        row(penalised.policy, penalised.values),
    )
    safe_row = None if safe is None else row(safe.policy, safe.values)
    risk_row = None if least_risk is None else row(least_risk.policy, least_risk.values)
    timings["check"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    tied = (free.q >= free.values[:, None] - TIE_TOL)[model_ids]
    bounds = [reach_probability(mdp, product.violated, tied, maximise=m) for m in (False, True)]
    timings["ties"] = time.perf_counter() - t0
    return OptimalReport(
        env=profile.name,
        env_options=dict(config.env_options),
        spec=config.resolved_spec,
        gamma=gamma,
        horizon=horizon,
        cap_bound=gamma**horizon * float(np.max(np.abs(free.values), initial=0.0)),
        unconstrained=rows[0],
        safe=safe_row,
        least_risk=risk_row,
        least_p_violation=least,
        penalised=rows[1],
        penalty_coef=coef,
        p_violation_range=(bounds[0], bounds[1]),
        sizes={
            "model_states": model_mdp.n_states,
            "product_states": mdp.n_states,
            "actions": mdp.n_actions,
        },
        timings=timings,
    )


# -------------------------------------------------------------------- configs and text
def load_config(path: str | Path, overrides: Iterable[str] = (), spec: str | None = None) -> Any:
    """The training config of a config file or of a sweep file's ``base`` block.

    Args:
        path: a training config (YAML/JSON) or a sweep file (its ``base`` is used; the
            grid's axes are not).
        overrides: ``key=value`` strings (dotted keys reach ``env_options``).
        spec: replaces the config's spec when given.

    Raises:
        ConfigError: unreadable file, not a mapping, or a bad key/value (named).
    """
    from ltlsafe.config import read_config_file

    return _config_from(read_config_file(path), overrides, spec, where=str(path))


def _config_from(data: Any, overrides: Iterable[str], spec: str | None, where: str) -> Any:
    from ltlsafe.config import TrainConfig, apply_overrides

    if not isinstance(data, Mapping):
        raise ConfigError(f"config: {where} must hold a mapping of keys to values")
    if "base" in data or "grid" in data:  # a sweep file: its base training config
        data = data.get("base") or {}
        if not isinstance(data, Mapping):
            raise ConfigError(f"config: {where}: 'base' must be a mapping of training keys")
    merged = apply_overrides(data, overrides)
    if spec is not None:
        merged["spec"] = spec
    return TrainConfig.from_dict(merged)


def optimal_references(config: Mapping[str, Any], *, backend: str = "builtin") -> dict[str, Any]:
    """The two reference rows of a training config or sweep mapping (for report tables).

    Returns:
        ``{"unconstrained": {"steps", <reward structures>, "p_violation"}, "safe": {...} or
        None}`` — exactly what ``ltlsafe optimal --json`` prints.
    """
    return compute_optimal(_config_from(config, (), None, "config"), backend=backend).rows()


def _fmt(value: float) -> str:
    return "inf" if math.isinf(value) else f"{value:.6g}"


def format_report(report: OptimalReport) -> str:
    """A human-readable table of both policies."""
    names = list(report.unconstrained.totals)
    head = ["policy", "steps", *names, "P(violation)", "P(done)", "P(done<=H)", "return"]
    lines = [
        f"optimal reference policies: env {report.env}, spec {report.spec!r}, "
        f"gamma {report.gamma:g} (discounted return, no step cap; the cap "
        f"H={report.horizon} changes a return by <= {report.cap_bound:.2g})",
        f"model states {report.sizes['model_states']}, product states "
        f"{report.sizes['product_states']}; expected totals below are undiscounted, until the "
        "episode ends",
    ]
    rows = [head]
    none: list[str] = []
    named = [("unconstrained", report.unconstrained), ("safe", report.safe)]
    if report.least_risk is not None:  # only when no safe policy exists
        named.append(("least risk", report.least_risk))
    named.append((f"penalty {report.penalty_coef:g}", report.penalised))
    for name, row in named:
        if row is None:
            none.append(f"{name}: no policy avoids a violation with probability 1 from the start")
            continue
        cells = [row.steps, *row.totals.values(), row.p_violation, row.p_done]
        cells += [row.p_done_within_horizon, row.discounted_return]
        rows.append([name, *(_fmt(c) for c in cells)])
    lines += table(rows, right=range(1, len(head)))
    lines += none
    lines.append(f"least P(violation) of any policy: {report.least_p_violation:.6g}")
    lo, hi = report.p_violation_range
    lines.append(f"P(violation) over every reward-optimal policy (ties): {lo:.6g} .. {hi:.6g}")
    if report.safe is not None and 0 < report.unconstrained.steps < math.inf:
        cost = report.safe.steps / report.unconstrained.steps - 1.0
        lines.append(f"safety costs {cost:+.1%} expected steps")
    lines.append("seconds: " + ", ".join(f"{k} {v:.2f}" for k, v in report.timings.items()))
    return "\n".join(lines)
