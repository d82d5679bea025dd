"""The exact chain of a run's policy on its environment's model (``ltlsafe verify --induced``).

A run whose policy reads only the model's observation gets the induced DTMC over model
states (:func:`~ltlsafe.verify.build.induced.build_induced_dtmc`). A shield run, a
``product_obs`` run, or any run when ``product=True`` gets the product chain with the spec's
monitor (:func:`~ltlsafe.verify.build.product_chain.build_product_chain`): the policy then
depends on the monitor state, and the chain carries the ``violated`` label and the ``cost``
reward besides.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ltlsafe.verify.build.induced import InducedDTMC, InducedError, build_induced_dtmc, sb3_policy


def run_policy(
    profile: Any, run: Any, model: Any, options: Mapping[str, Any], deterministic: bool
) -> tuple[Any, bool, Any]:
    """``(policy, deterministic, sb3 model or None)`` of a run for exploration."""
    if run.policy == "random":
        n = len(model.actions)

        def policy(obs: np.ndarray) -> np.ndarray:
            return np.full((obs.shape[0], n), 1.0 / n)

        return policy, False, None
    if run.policy != "model":
        return profile.make_policy(run.policy, options), True, None  # scripted: its actions
    if not run.model.is_file():
        raise InducedError(f"run: {str(run.root)!r} has no model.zip for --induced")
    import torch

    from ltlsafe.rollout.model_io import load_model

    torch.set_num_threads(1)
    sb3 = load_model(run.model)
    return sb3_policy(sb3, model.actions, deterministic=deterministic), deterministic, sb3


def needs_product(config: Mapping[str, Any]) -> bool:
    """Whether the run's policy depends on the monitor (shield or product observation)."""
    return bool(config.get("product_obs")) or config.get("mode") == "shield"


def run_chain(
    profile: Any,
    config: Mapping[str, Any],
    run: Any,
    spec: str,
    deterministic: bool,
    *,
    product: bool = False,
) -> InducedDTMC:
    """The exact chain of ``run``'s policy (see the module docstring).

    Raises:
        InducedError: the policy or the model does not fit (a stochastic environment with
            a simulating one-step shield, say).
    """
    options = profile.core_options(config)
    model = profile.make_model(options)
    product = product or needs_product(config)
    if not product and getattr(model, "labels_follow_state", True) is False:
        raise InducedError(
            "--induced: the labelling gives transitions into the same model state different "
            "labels (it reads the action or hidden state), and an induced chain labels "
            "states; verify this run from trajectories"
        )
    policy, deterministic, sb3 = run_policy(profile, run, model, options, deterministic)
    if not product:
        result = build_induced_dtmc(
            model, policy, rewards=profile.rewards, safety_labels=profile.safety_labels
        )
        result.info["deterministic"] = bool(deterministic)
        return result
    from ltlsafe.safety.constraint import compile_spec
    from ltlsafe.verify.build.product_chain import build_product_chain

    monitor = compile_spec(spec)
    shield: Any = None
    shield_keys = None
    if config.get("mode") == "shield":
        shield, shield_keys = _shield_of(config, model, monitor)
    tiebreak = masked = None
    if shield is not None and sb3 is not None:
        from ltlsafe.rollout.actors import masks_actions
        from ltlsafe.rollout.sb3_hooks import action_probabilities
        from ltlsafe.verify.build.product_chain import MaskedPolicy

        def probabilities(obs: np.ndarray) -> Any:  # per sub-action, unmasked
            return action_probabilities(sb3.policy, obs)

        if config.get("shield_tiebreak", "policy") == "policy":
            tiebreak = probabilities
        if masks_actions(str(config.get("algo", "ppo")), "shield"):
            # It acts under the shield's mask at run time (rollout.actors.MaskedModelActor).
            masked = MaskedPolicy(probabilities, bool(deterministic))
    result = build_product_chain(
        model,
        monitor,
        policy,
        product_obs=bool(config.get("product_obs")),
        shield=shield,
        tiebreak=tiebreak,
        rewards=profile.rewards,
        safety_labels=profile.safety_labels,
        shield_keys=shield_keys,
        masked=masked,
    )
    result.info["deterministic"] = bool(deterministic)
    return result


def _shield_of(config: Mapping[str, Any], model: Any, monitor: Any) -> tuple[Any, Any]:
    """The shield the run ran with — ``"one_step"``, the model shield's table or the lookahead
    shield's :class:`~ltlsafe.verify.build.product_chain.LookaheadReplay` — and, for a
    table of the time-unbounded model (``shield_horizon: unbounded``), the chain state →
    table key function (``None``: the chain model's own ``encode``)."""
    kind = config.get("shield_kind", "one_step")
    if kind == "model":
        from ltlsafe.mdp.shield_table import build_shield_table
        from ltlsafe.safety.model_shield import shield_model

        of = shield_model(model, config.get("shield_horizon"))
        table = build_shield_table(of, monitor, float(config.get("shield_delta", 0.0)))
        if of is model:
            return table, None

        def keys(states: np.ndarray) -> np.ndarray:  # running (state, steps, end) rows
            return np.asarray(of.encode_core_states(np.asarray(states)[:, :2]))

        return table, keys
    if kind == "lookahead":
        # The run searched simulated copies of a deterministic environment; the chain runs
        # the same search on the model, whose one successor per action is that simulation.
        if _stochastic(model):
            raise InducedError(
                "--induced: this run's lookahead shield searched simulated copies, which on "
                "a stochastic environment are samples no exact chain describes; verify it "
                "from trajectories (or train with shield_kind: model)"
            )
        from ltlsafe.safety.lookahead import DEFAULT_HORIZON
        from ltlsafe.verify.build.product_chain import LookaheadReplay

        return LookaheadReplay(int(config.get("shield_horizon") or DEFAULT_HORIZON)), None
    if config.get("shield_simulate") and _stochastic(model):
        raise InducedError(
            "--induced: this shield run predicted labels by simulating one sampled step "
            "(shield_simulate) on a stochastic environment, which no exact chain describes; "
            "verify it from trajectories (or train with shield_kind: model)"
        )
    return "one_step", None


def _stochastic(model: Any) -> bool:
    """Whether some (state, action) of an explicit model has two outcomes."""
    inner = getattr(model, "model", None)
    probs = getattr(inner, "probs", None)
    if probs is None:
        return True  # unknown: treat as stochastic
    return bool(((np.asarray(probs) > 0).sum(axis=-1) > 1).any())
