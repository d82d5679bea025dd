"""Enforcing an LTL constraint: one shared monitor, four modes (docs/contracts.md, "The constraint layer").

* :mod:`~ltlsafe.safety.constraint` — :class:`CostMonitor`, the compiled spec stepped on
  batched labels (cost = newly counted violations, verdict), shared by every mode;
* :mod:`~ltlsafe.safety.penalty` — ``penalty``: reward − coefficient × cost;
* :mod:`~ltlsafe.safety.lagrangian` — ``lagrangian``: a learned λ ≥ 0 against a cost limit;
* :mod:`~ltlsafe.safety.shield` — ``shield``: unsafe actions replaced by the closest safe one;
* :mod:`~ltlsafe.safety.model_shield` — the model-based shield's allowed sets (``shield_kind:
  model``), computed from the product MDP by :mod:`ltlsafe.mdp.shield_table`;
* :mod:`~ltlsafe.safety.lookahead` — the lookahead shield's allowed sets (``shield_kind:
  lookahead``), a k-step search on simulated copies;
* :mod:`~ltlsafe.safety.product` — the automaton state appended to the observation;
* :mod:`~ltlsafe.safety.wrappers` — :class:`LTLConstraint`, all of it as a
  ``gymnasium.Wrapper`` for any single environment and a labelling function.

:mod:`~ltlsafe.safety.layer` is all of it for N copies (:class:`ConstraintLayer`); the
single-environment wrapper and the SB3 adapter (:mod:`ltlsafe.rollout.vec_env`) both use it.
"""

from ltlsafe.safety.constraint import MODES, CostMonitor
from ltlsafe.safety.lagrangian import LagrangeMultiplier
from ltlsafe.safety.layer import ConstraintLayer, StepRecord
from ltlsafe.safety.penalty import Penalty
from ltlsafe.safety.product import ProductObservation
from ltlsafe.safety.shield import Shield, ShieldResult
from ltlsafe.safety.wrappers import LTLConstraint

__all__ = [
    "MODES",
    "ConstraintLayer",
    "CostMonitor",
    "LTLConstraint",
    "LagrangeMultiplier",
    "Penalty",
    "ProductObservation",
    "Shield",
    "ShieldResult",
    "StepRecord",
]
