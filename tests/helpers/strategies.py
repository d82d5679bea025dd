"""Hypothesis strategies for random formulas and traces (shared by the logic tests).

Import as ``from helpers.strategies import formulas, traces``.
"""

from __future__ import annotations

from collections.abc import Sequence

from hypothesis import strategies as st

from ltlsafe.logic.syntax import (
    And,
    Arith,
    Atom,
    Const,
    Expr,
    Finally,
    Formula,
    Globally,
    Iff,
    Implies,
    Neg,
    Next,
    Not,
    Num,
    Or,
    Predicate,
    Release,
    Signal,
    StrongRelease,
    Until,
    WeakUntil,
    Xor,
)

DEFAULT_ATOMS = ("a", "b", "c")


def _bounds(max_bound: int) -> st.SearchStrategy[tuple[int, int | None]]:
    """``(lo, hi)`` with ``lo <= hi`` (or ``hi=None``), both small."""

    def finish(lo: int) -> st.SearchStrategy[tuple[int, int | None]]:
        his: st.SearchStrategy[int | None] = st.one_of(st.none(), st.integers(lo, lo + max_bound))
        return his.map(lambda hi: (lo, hi))

    return st.integers(0, max_bound).flatmap(finish)


def expressions(signals: Sequence[str] = ("x",)) -> st.SearchStrategy[Expr]:
    """Arithmetic expressions over ``signals`` and small literals (ints, halves, negatives)."""
    literals = st.one_of(
        st.integers(-5, 5).map(float),
        st.sampled_from([0.5, -0.25, 1e-3, 2.5, 1e20]),
    ).map(Num)
    leaves = st.one_of(st.sampled_from(list(signals)).map(Signal), literals)
    return st.recursive(
        leaves,
        lambda sub: st.one_of(
            sub.map(Neg),
            st.builds(Arith, st.sampled_from(Arith.OPS), sub, sub),
        ),
        max_leaves=4,
    )


def predicates(signals: Sequence[str] = ("x",)) -> st.SearchStrategy[Predicate]:
    """Comparisons of random expressions, e.g. ``x + 1 >= 0.5``."""
    return st.builds(
        Predicate, st.sampled_from(Predicate.OPS), expressions(signals), expressions(signals)
    )


def formulas(
    atoms: Sequence[str] = DEFAULT_ATOMS,
    *,
    signals: Sequence[str] = (),
    max_bound: int = 3,
    bounded: bool = True,
    strong_next: bool = True,
    max_leaves: int = 8,
) -> st.SearchStrategy[Formula]:
    """Random formulas over ``atoms`` (every operator of the AST).

    Args:
        atoms: Boolean atom names to draw from.
        signals: Numeric signal names; when non-empty, predicates over them appear as leaves.
        max_bound: Largest window length / bound of the bounded operators.
        bounded: Whether ``F[a:b]``, ``G[a:b]`` and ``U<=k`` appear.
        strong_next: Whether ``X[!]`` appears (set False for PRISM export).
        max_leaves: Size limit of the formula tree.
    """
    leaf_options: list[st.SearchStrategy[Formula]] = [
        st.sampled_from(list(atoms)).map(Atom),
        st.sampled_from([Const(True), Const(False)]),
    ]
    if signals:
        leaf_options.append(predicates(signals))
    leaves = st.one_of(*leaf_options)

    def extend(sub: st.SearchStrategy[Formula]) -> st.SearchStrategy[Formula]:
        options: list[st.SearchStrategy[Formula]] = [
            sub.map(Not),
            sub.map(Next),
            sub.map(Finally),
            sub.map(Globally),
        ]
        if strong_next:
            options.append(sub.map(lambda f: Next(f, strong=True)))
        for cls in (And, Or, Xor, Implies, Iff, Until, WeakUntil, Release, StrongRelease):
            options.append(st.builds(cls, sub, sub))
        if bounded:
            windows = _bounds(max_bound)
            options.append(st.builds(lambda f, w: Finally(f, w[0], w[1]), sub, windows))
            options.append(st.builds(lambda f, w: Globally(f, w[0], w[1]), sub, windows))
            options.append(
                st.builds(
                    lambda left, right, k: Until(left, right, k),
                    sub,
                    sub,
                    st.integers(0, max_bound),
                )
            )
        return st.one_of(*options)

    return st.recursive(leaves, extend, max_leaves=max_leaves)


def traces(
    atoms: Sequence[str] = DEFAULT_ATOMS,
    *,
    signals: Sequence[str] = (),
    min_size: int = 1,
    max_size: int = 6,
) -> st.SearchStrategy[list[dict[str, bool | float]]]:
    """Random complete traces: a list of steps, each a mapping name -> bool (atoms) or float."""
    step_fields: dict[str, st.SearchStrategy[bool | float]] = {a: st.booleans() for a in atoms}
    for s in signals:
        step_fields[s] = st.sampled_from([-1.0, 0.0, 0.25, 0.5, 1.0, 3.0])
    return st.lists(st.fixed_dictionaries(step_fields), min_size=min_size, max_size=max_size)
