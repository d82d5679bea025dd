"""The default properties of a run: its environment's set, or a generic one, plus its spec.

Every default property has a name (the key in ``verify.json``), the PRISM-syntax text the
checkers take, and the key of the Monte Carlo estimate that measures the same quantity
from the recorded episodes (:func:`ltlsafe.verify.monte_carlo.monte_carlo_estimates`), if any.
An environment declares its set in its profile (``EnvProfile.properties``); any other
environment gets :func:`generic_properties`.

``"done" | "cut"`` is the end of an episode in both kinds of DTMC (trajectory-built chains
have an absorbing ``cut`` state for truncated episodes; induced chains have an empty
``cut`` label), so the expected totals are "until the episode ends". Over a trajectory
DTMC they equal the sample means exactly (flow conservation, see
:func:`ltlsafe.verify.from_trajectories.build_dtmc_from_trajectories`).

The run's LTL spec is added as ``P=? [ to_prism(spec) ]`` (name ``spec``) when it can be
exported and uses only Boolean atoms (the DTMC labels); its Monte Carlo counterpart is the
fraction of episodes that the monitor never declared violated.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ltlsafe.envs.profile import EPISODE_END as END
from ltlsafe.envs.profile import EnvProfile
from ltlsafe.errors import ConfigError


@dataclass(frozen=True)
class NamedProperty:
    """A property with a name and its Monte Carlo counterpart.

    Attributes:
        name: key in results (``steps``, ``no_collision``, …).
        text: PRISM property syntax.
        mc: key of the matching Monte Carlo estimate, or ``None``.
    """

    name: str
    text: str
    mc: str | None = None


def generic_properties(horizon: int = 200) -> list[NamedProperty]:
    """Any environment: expected steps and cost, P(done), P(done ≤ k)."""
    return [
        NamedProperty("steps", f'R{{"steps"}}=? [F {END}]', "steps"),
        NamedProperty("cost", f'R{{"cost"}}=? [F {END}]', "cost"),
        NamedProperty("done", 'P=? [F "done"]', "done"),
        NamedProperty("done_within_k", f'P=? [F<={int(horizon)} "done"]', "done_within_k"),
    ]


def label_properties(atoms: tuple[str, ...]) -> list[NamedProperty]:
    """An environment without its own set (a Gymnasium one): ``P=? [F "a"]`` per Boolean
    atom ``a`` of the spec (Monte Carlo: the fraction of episodes in which it ever held),
    and ``P=? [G !"violated"]``, the chance the monitor never reports a violation (Monte
    Carlo ``satisfied``), which the checkers answer whatever the spec's shape."""
    props = [NamedProperty(f"ever_{a}", f'P=? [F "{a}"]', f"ever_{a}") for a in atoms]
    return [*props, NamedProperty("no_violation", 'P=? [G !"violated"]', "satisfied")]


def label_events(atoms: tuple[str, ...]) -> dict[str, tuple[str, str]]:
    """The Monte Carlo events of :func:`label_properties`: ``ever_a`` ↔ column ``label:a``."""
    return {f"ever_{a}": ("ever", f"label:{a}") for a in atoms}


def spec_label_atoms(profile: EnvProfile | None, spec: str | None, columns: Any) -> tuple[str, ...]:
    """The spec's Boolean atoms recorded in the trajectories (``columns``: their dtypes),
    for an environment whose profile declares no property set; ``()`` otherwise."""
    if (profile is not None and profile.properties) or not spec:
        return ()
    from ltlsafe.errors import LtlsafeError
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
    from ltlsafe.errors import LtlsafeError
    from ltlsafe.logic import parse
    from ltlsafe.logic.export import to_prism

    try:
        formula = parse(spec)
        text = to_prism(formula)
    except LtlsafeError:
        return None
    return NamedProperty("spec", f"P=? [{_strip_outer_parens(text)}]", "satisfied")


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
