"""One initial state for PRISM: a fresh start state, and properties rewritten to match.

PRISM's files (the explicit ``.lab`` and the PRISM language) hold a *set* of initial states,
and PRISM averages over that set only when asked (``filter(avg, φ, "init")``). A DTMC whose
initial distribution is not uniform on its support therefore gets a fresh state 0 that
moves to each state with its initial probability (:meth:`DTMC.with_start_state`), and every
property is rewritten so that its value *in the start state* is exactly its value under the
original distribution (:func:`from_start_state`):

* step bounds grow by one (``F<=k``, ``G<=k``, ``U<=k``, ``C<=k``) and ``X`` becomes
  ``X X`` (PRISM's LTL form) — the start state costs one step;
* the start state satisfies the left side of every until and every ``G``, and never a
  target (``F``, ``U``, the target of ``R=? [F φ]``); its rewards are zero;
* ``"init"`` — PRISM's label of the initial states, which after the rewrite is the start
  state alone — is replaced by :data:`INIT_LABEL`, a label on the original initial states.

Used by the prism backend and by the exported ``.pm``/``.props`` files alike, so what a user
runs through PRISM by hand gives the toolkit's numbers.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from ltlsafe.verify.model.dtmc import DTMC, DTMCError
from ltlsafe.verify.properties.parser import (
    BinOp,
    Const,
    Label,
    Not,
    ProbQuery,
    Property,
    RewardQuery,
    StateFormula,
)

START_LABEL = "ltlsafe_start"
"""Label of the added start state."""

INIT_LABEL = "ltlsafe_init"
"""Label of the original initial states (what ``"init"`` meant before the rewrite)."""


def needs_start_state(dtmc: DTMC) -> bool:
    """Whether the initial distribution is not uniform on its support (PRISM cannot say it)."""
    support = dtmc.initial[dtmc.initial_states]
    return not np.allclose(support, 1.0 / support.size, rtol=0, atol=1e-12)


def rename_label(formula: StateFormula | None, old: str, new: str) -> StateFormula | None:
    """``formula`` with every ``"old"`` replaced by ``"new"``."""
    if formula is None or isinstance(formula, Const):
        return formula
    if isinstance(formula, Label):
        return Label(new) if formula.name == old else formula
    if isinstance(formula, Not):
        arg = rename_label(formula.arg, old, new)
        assert arg is not None  # internal: a non-None formula maps to one
        return Not(arg)
    left, right = rename_label(formula.left, old, new), rename_label(formula.right, old, new)
    assert left is not None and right is not None  # internal: as above
    return BinOp(formula.op, left, right)


def from_start_state(
    prop: Property, start: str = START_LABEL, init: str | None = INIT_LABEL
) -> Property:
    """Rewrite a resolved property for a chain given a fresh start state labelled ``start``.

    Evaluated in the start state, the result has exactly the value of ``prop`` under the
    original initial distribution (see the module docstring).

    Args:
        prop: a resolved property of the original chain.
        start: the start state's label.
        init: the label of the original initial states that ``"init"`` becomes (``None``
            keeps ``"init"`` as written).
    """
    if init is not None:
        prop = _rename_in_property(prop, "init", init)
    s = Label(start)
    if isinstance(prop, RewardQuery):
        if prop.op == "C":
            return replace(prop, bound=(prop.bound or 0) + 1)
        assert prop.target is not None  # internal: F always has a target
        return replace(prop, target=BinOp("&", prop.target, Not(s)))
    if prop.op == "X":
        # The start state has no incoming transitions: after >= 1 step it is never there.
        return replace(prop, nexts=prop.nexts + 1)
    bound = None if prop.bound is None else prop.bound + 1
    if prop.op == "G":
        return ProbQuery("G", BinOp("|", prop.right, s), bound=bound)
    left = prop.left if prop.op == "U" else Const(True)
    assert left is not None  # internal: U always has a left side
    return ProbQuery("U", BinOp("&", prop.right, Not(s)), left=BinOp("|", left, s), bound=bound)


def _rename_in_property(prop: Property, old: str, new: str) -> Property:
    if isinstance(prop, RewardQuery):
        return replace(prop, target=rename_label(prop.target, old, new))
    right = rename_label(prop.right, old, new)
    assert right is not None  # internal: every probability query has a right side
    return replace(prop, right=right, left=rename_label(prop.left, old, new))


def add_start_state(dtmc: DTMC, properties: Sequence[Property]) -> tuple[DTMC, list[Property]]:
    """The chain with a start state labelled :data:`START_LABEL`, the original initial states
    labelled :data:`INIT_LABEL`, and the properties rewritten (:func:`from_start_state`).

    Raises:
        DTMCError: the chain already uses one of the two label names.
    """
    for name in (START_LABEL, INIT_LABEL):
        if name in dtmc.labels:
            raise DTMCError(f"label {name!r} is reserved for PRISM's start-state rewriting")
    original_init = dtmc.initial > 0
    chain = dtmc.with_start_state()
    chain.labels[START_LABEL] = np.arange(chain.n_states) == 0
    chain.labels[INIT_LABEL] = np.concatenate([[False], original_init])
    return chain, [from_start_state(p) for p in properties]
