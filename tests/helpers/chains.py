"""Random DTMCs and the property list every backend comparison uses.

Import as ``from helpers.chains import PROPERTIES, agree, random_dtmcs``.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
from hypothesis import strategies as st

from ltlsafe.verify import DTMC

PROPERTIES = [
    'P=? [F "done"]',
    'P=? [F "a"]',
    'P=? [G !"b"]',
    'P=? [G "a" | "done"]',
    'P=? ["a" U "done"]',
    'P=? [!"b" U "done" | "a"]',
    'P=? [F<=0 "done"]',
    'P=? [F<=4 "done"]',
    'P=? [G<=3 "a"]',
    'P=? ["a" U<=5 "b"]',
    'P=? [X "b"]',
    'P=? [X X !"a"]',
    'R{"steps"}=? [F "done"]',
    'R{"r"}=? [F "done" | "a"]',
    'R{"r"}=? [F "b"]',
    'R{"r"}=? [C<=0]',
    'R{"r"}=? [C<=6]',
    'R{"steps"}=? [C<=3]',
]


def agree(a: float, b: float, rel: float = 1e-6) -> bool:
    if math.isinf(a) or math.isinf(b):
        return a == b
    # Both solvers stop at ~1e-10 (Storm: relative; builtin: residual), so values near 0
    # (a probability of 2.5e-6 was seen) need an absolute floor of that size.
    return abs(a - b) <= rel * max(abs(a), abs(b)) + 1e-10


def random_dtmc(
    seed: int,
    n: int,
    *,
    n_absorbing: int = 1,
    density: float = 0.3,
    n_initial: int = 2,
    uniform_initial: bool = False,
    drop_done: int = 0,
) -> DTMC:
    """A random sparse chain: ``n_absorbing`` absorbing targets, random labels and rewards."""
    rng = np.random.default_rng(seed)
    matrix = rng.random((n, n)) * (rng.random((n, n)) < density)
    absorbing = rng.choice(n, size=n_absorbing, replace=False)
    matrix[absorbing] = 0.0
    matrix[absorbing, absorbing] = 1.0
    empty = matrix.sum(axis=1) == 0
    matrix[empty, rng.integers(0, n, size=int(empty.sum()))] = 1.0
    matrix /= matrix.sum(axis=1, keepdims=True)
    done = np.zeros(n, bool)
    done[absorbing[: max(1, n_absorbing - drop_done)]] = True
    initial = np.zeros(n)
    weights = np.ones(n_initial) if uniform_initial else rng.random(n_initial) + 0.1
    initial[rng.choice(n, size=n_initial, replace=False)] = weights
    initial /= initial.sum()
    steps = np.where(done, 0.0, 1.0)
    r = rng.random(n) * (rng.random(n) < 0.7) * 10
    return DTMC(
        sp.csr_array(matrix),
        initial,
        {"done": done, "a": rng.random(n) < 0.4, "b": rng.random(n) < 0.3},
        {"steps": steps, "r": r},
    )


@st.composite
def random_dtmcs(draw) -> DTMC:
    """Random sparse chains (:func:`random_dtmc`) drawn by hypothesis."""
    n = draw(st.integers(2, 25))
    return random_dtmc(
        draw(st.integers(0, 2**32 - 1)),
        n,
        n_absorbing=draw(st.integers(1, max(1, n // 4))),
        density=draw(st.floats(0.05, 0.5)),
        n_initial=draw(st.integers(1, min(3, n))),
        drop_done=draw(st.integers(0, 1)),
    )
