"""The default properties of a run: its environment's set, or a generic one, plus its spec.

Every default property has a name (the key in ``verify.json``) and the PRISM-syntax text
the checkers take. Its Monte Carlo estimate is the same text evaluated on each recorded
episode (:mod:`ltlsafe.verify.properties.trace_check`). An environment declares its set in its
profile (``EnvProfile.properties``); any other environment gets :func:`generic_properties`.

``"done" | "cut"`` is the end of an episode in both kinds of DTMC (trajectory-built chains
have an absorbing ``cut`` state for truncated episodes; induced chains have an empty
``cut`` label), so the expected totals are "until the episode ends". Over a trajectory
DTMC they equal the sample means exactly (flow conservation, see
:func:`ltlsafe.verify.build.from_trajectories.build_dtmc_from_trajectories`).

The run's LTL spec is added as ``P=? [ to_prism(spec) ]`` (name ``spec``) when it can be
exported and uses only Boolean atoms (the DTMC labels). A DTMC path starts in the state
before the first step, while the monitor reads the labels from the first step on, so where
the two readings can differ (a step bound, ``X``, or a formula the label-free start state
decides) the text is rewritten to be read from the first step on: ``"init"`` (the initial
states, which no step re-enters) satisfies every ``G`` and no target, and bounds grow by one
(:func:`ltlsafe.verify.model.start_state.from_start_state`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ltlsafe.envs.profile import EPISODE_END as END
from ltlsafe.envs.profile import EnvProfile
from ltlsafe.errors import ConfigError, LtlsafeError
from ltlsafe.verify.model.start_state import from_start_state
from ltlsafe.verify.properties.parser import (
    ProbQuery,
    evaluate_state_formula,
    labels_of,
    parse_property,
)


@dataclass(frozen=True)
class NamedProperty:
    """A property with a name.

    Attributes:
        name: key in results (``steps``, ``no_collision``, …).
        text: PRISM property syntax.
    """

    name: str
    text: str


def generic_properties(horizon: int = 200) -> list[NamedProperty]:
    """Any environment: expected steps and cost, P(done), P(done ≤ k)."""
    return [
        NamedProperty("steps", f'R{{"steps"}}=? [F {END}]'),
        NamedProperty("cost", f'R{{"cost"}}=? [F {END}]'),
        NamedProperty("done", 'P=? [F "done"]'),
        NamedProperty("done_within_k", f'P=? [F<={int(horizon)} "done"]'),
    ]


def label_properties(atoms: tuple[str, ...]) -> list[NamedProperty]:
    """An environment without its own set (a Gymnasium one): ``P=? [F "a"]`` per Boolean
    atom ``a`` of the spec (Monte Carlo: the fraction of episodes in which it ever held),
    and ``P=? [G !"violated"]``, the chance the monitor never reports a violation, which
    the checkers answer whatever the spec's shape."""
    props = [NamedProperty(f"ever_{a}", f'P=? [F "{a}"]') for a in atoms]
    return [*props, NamedProperty("no_violation", 'P=? [G !"violated"]')]


def spec_label_atoms(profile: EnvProfile | None, spec: str | None, columns: Any) -> tuple[str, ...]:
    """The spec's Boolean atoms recorded in the trajectories (``columns``: their dtypes),
    for an environment whose profile declares no property set; ``()`` otherwise."""
    if (profile is not None and profile.properties) or not spec:
        return ()
    from ltlsafe.logic import compile as compile_spec

    try:
        atoms = compile_spec(spec).atoms
    except LtlsafeError:
        return ()
    return tuple(a for a in atoms if getattr(columns.get(f"label:{a}"), "kind", "") == "b")


def spec_property(spec: str | None) -> NamedProperty | None:
    """``P=? [ to_prism(spec) ]`` for the run's spec, or ``None`` when it cannot be exported.

    A spec with numeric predicates (``min_dist >= 0.5``) exports, but its signals are not
    DTMC labels: ``ltlsafe verify`` skips a property that does not resolve, with a note.
    """
    if not spec:
        return None
    from ltlsafe.logic import parse
    from ltlsafe.logic.export import to_prism

    try:
        formula = parse(spec)
        text = f"P=? [{_strip_outer_parens(to_prism(formula))}]"
    except LtlsafeError:
        return None
    return NamedProperty("spec", read_from_first_step(text))


def read_from_first_step(text: str) -> str:
    """``text`` (a ``P=?`` property) rewritten so that a path is read from its first step
    on, where that can change the value (see the module docstring); ``text`` otherwise,
    and when it is outside the checkers' subset (it is then skipped as it is)."""
    try:
        prop = parse_property(text)
    except LtlsafeError:
        return text
    if not isinstance(prop, ProbQuery):
        return text

    def at_start(formula: Any) -> bool:  # the formula in a label-free initial state
        if formula is None:
            return True
        names = {n: np.zeros(1, dtype=bool) for n in labels_of(formula)}
        return bool(evaluate_state_formula(formula, names, np.ones(1))[0])

    decided_at_start = (
        (prop.op == "G" and not at_start(prop.right))
        or (prop.op in ("F", "U") and at_start(prop.right))
        or (prop.op == "U" and not at_start(prop.left))
    )
    if prop.bound is None and prop.op != "X" and not decided_at_start:
        return text
    return str(from_start_state(prop, start="init", init=None))


def _strip_outer_parens(text: str) -> str:
    """``(G (!"a"))`` → ``G (!"a")``: the path formula of ``P=? [...]`` needs no parentheses."""
    while text.startswith("(") and text.endswith(")"):
        depth = 0
        for i, ch in enumerate(text):
            depth += (ch == "(") - (ch == ")")
            if depth == 0 and i < len(text) - 1:
                return text  # the first "(" closes before the end: not one outer pair
        text = text[1:-1].strip()
    return text


def default_properties(
    profile: EnvProfile | None,
    *,
    spec: str | None = None,
    horizon: int = 200,
    atoms: tuple[str, ...] = (),
) -> list[NamedProperty]:
    """The default property set of an environment, plus the spec's property.

    Args:
        profile: the environment's profile; ``None`` gets :func:`generic_properties`.
        spec: the run's LTL spec (added as property ``spec`` when exportable).
        horizon: the ``k`` of ``P=? [F<=k "done"]`` (usually the step limit).
        atoms: the spec's Boolean atoms, for the generic set's label properties
            (:func:`spec_label_atoms`; ignored when the profile has its own set).
    """
    if horizon < 0:
        raise ConfigError(f"horizon must be >= 0, got {horizon}")
    if profile is None or not profile.properties:
        props = generic_properties(horizon) + (label_properties(atoms) if atoms else [])
    else:
        props = [NamedProperty(*p) for p in profile.default_properties(horizon)]
    extra = spec_property(spec)
    if extra is not None:
        props.append(extra)
    return props
