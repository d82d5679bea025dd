"""The start-state rewriting (PRISM's one initial state) keeps every property's value.

Checked with the builtin solver, per operator: the chain plus a start state and the
rewritten property give the value of the original property under the original initial
distribution. ``test_prism_real.py`` runs the same rewriting through the real PRISM.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings

from helpers.chains import PROPERTIES, agree, random_dtmcs
from ltlsafe.verify import DTMC, check
from ltlsafe.verify.check import resolve_all
from ltlsafe.verify.model.dtmc import DTMCError
from ltlsafe.verify.model.start_state import (
    INIT_LABEL,
    START_LABEL,
    add_start_state,
    from_start_state,
    needs_start_state,
)

#: One property per operator, several reading "init" (defect 1 of issue 12).
PER_OPERATOR = {
    "F": 'P=? [F "a"]',
    "G": 'P=? [G !"b"]',
    "U": 'P=? [!"b" U "a"]',
    "X": 'P=? [X "a"]',
    "XX": 'P=? [X X "b"]',
    "F<=k": 'P=? [F<=3 "a"]',
    "G<=k": 'P=? [G<=2 !"b"]',
    "U<=k": 'P=? [!"b" U<=3 "a"]',
    "R F": 'R{"r"}=? [F "done"]',
    "R C<=k": 'R{"r"}=? [C<=3]',
    "F init": 'P=? [F "init"]',
    "G !init": 'P=? [G !"init"]',
    "F<=3 init": 'P=? [F<=3 "init"]',
    "X init": 'P=? [X "init"]',
    "U init": 'P=? ["init" U "done"]',
    "R F init": 'R{"r"}=? [F !"init"]',
}


def _chain() -> DTMC:
    """Four states, a non-uniform initial distribution, a loop back into an initial state."""
    m = np.array(
        [
            [0.0, 0.5, 0.5, 0.0],
            [0.3, 0.0, 0.2, 0.5],
            [0.0, 0.6, 0.0, 0.4],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )
    return DTMC(
        m,
        [0.2, 0.8, 0.0, 0.0],
        {
            "a": np.array([False, False, True, False]),
            "b": np.array([False, True, False, False]),
            "done": np.array([False, False, False, True]),
        },
        {"r": np.array([1.0, 2.0, 0.5, 0.0])},
    )


@pytest.mark.parametrize("operator", sorted(PER_OPERATOR))
def test_rewriting_keeps_the_value_per_operator(operator):
    d = _chain()
    prop = PER_OPERATOR[operator]
    chain, rewritten = add_start_state(d, resolve_all(d, [prop]))
    want = check(d, [prop], "builtin")[0]
    got = check(chain, rewritten, "builtin")[0]
    assert got == pytest.approx(want, rel=1e-12, abs=1e-14), (operator, str(rewritten[0]))
    # The rewritten chain's own "init" is the start state alone: reading it unchanged
    # would give another value for every property that mentions it (what defect 1 was).
    if "init" in operator:
        plain = from_start_state(resolve_all(d, [prop])[0], START_LABEL, init=None)
        assert check(chain, [plain], "builtin")[0] != pytest.approx(want, abs=1e-6)


def test_the_rewritten_text_per_operator():
    d = _chain()
    texts = {
        name: str(add_start_state(d, resolve_all(d, [p]))[1][0]) for name, p in PER_OPERATOR.items()
    }
    assert texts["X"] == 'P=? [ X X "a" ]'  # PRISM's LTL form
    assert texts["G<=k"] == 'P=? [ G<=3 (!"b" | "ltlsafe_start") ]'
    assert texts["R C<=k"] == 'R{"r"}=? [ C<=4 ]'
    assert (
        texts["F init"] == 'P=? [ (true | "ltlsafe_start") U ("ltlsafe_init" & !"ltlsafe_start") ]'
    )


@settings(max_examples=30, deadline=None)
@given(random_dtmcs())
def test_start_state_rewrite_keeps_every_value(dtmc):
    props = [*PROPERTIES, 'P=? [F "init"]', 'P=? [G<=2 !"init"]', 'P=? [X "init"]']
    shifted, rewritten = add_start_state(dtmc, resolve_all(dtmc, props))
    for prop, a, b in zip(
        props, check(dtmc, props, "builtin"), check(shifted, rewritten, "builtin")
    ):
        assert agree(a, b, 1e-9), prop


def test_needs_start_state_and_reserved_names():
    d = _chain()
    assert needs_start_state(d)
    uniform = DTMC(np.eye(2), [0.5, 0.5])
    assert not needs_start_state(uniform)
    taken = DTMC(np.eye(2), [0.3, 0.7], {INIT_LABEL: np.array([True, False])})
    with pytest.raises(DTMCError, match="reserved"):
        add_start_state(taken, [])
