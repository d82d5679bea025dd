"""Storm through stormpy: the model is built from the sparse arrays, never from text.

The stormpy 2.x API (docs/design.md, "Model checking"): a ``SparseMatrixBuilder`` filled in row order, a
``StateLabeling`` with ``init``, one ``SparseRewardModel`` per reward structure, assembled
by ``SparseModelComponents`` into a ``SparseDtmc``. This route is orders of magnitude
faster than parsing the same chain as PRISM-language text, whose cost grows faster than
linearly (BENCHMARKS.md, "Verification: model checking").

Precision is set explicitly: Storm's default (topological solver, 1e-6 relative stopping)
leaves errors well above that on random chains. We use the native solver with *optimistic*
value iteration at :data:`PRECISION` relative: it stops only once a guessed upper bound is
verified, so the bound is sound rather than "iterates stopped changing", and it was the
most accurate of the configurations compared at a competitive time (BENCHMARKS.md,
"Solver choice").
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ltlsafe.errors import LtlsafeError
from ltlsafe.verify.model.dtmc import DTMC
from ltlsafe.verify.properties.parser import Not, ProbQuery, Property

PRECISION = "1e-10"
"""Relative precision of Storm's value iteration (a decimal string: an exact Rational)."""

SETTINGS = {
    "method": "native solver, optimistic value iteration",
    "criterion": "relative",
    "precision": float(PRECISION),
}
"""What ``verify.json`` records about this backend's precision."""


class StormNotAvailable(LtlsafeError, ImportError):
    """stormpy cannot be imported."""


def _stormpy() -> Any:
    try:
        import stormpy
    except ImportError as exc:  # pragma: no cover - stormpy is a dependency
        raise StormNotAvailable(
            f"stormpy is not importable ({exc}); pip install stormpy, or use --backend builtin"
        ) from None
    return stormpy


def is_available() -> bool:
    """Whether stormpy imports."""
    try:
        _stormpy()
    except StormNotAvailable:
        return False
    return True


def build_model(dtmc: DTMC, *, intervals: tuple[Any, Any] | None = None) -> Any:
    """The ``stormpy.SparseDtmc`` of a DTMC, built from its arrays.

    Args:
        dtmc: The chain (its labels, ``init`` from the initial distribution, its rewards).
        intervals: ``(lower, upper)`` CSR matrices with one common sparsity pattern: build a
            ``SparseDtmc[Interval]`` whose transitions are these intervals instead of
            ``dtmc.transitions`` (:mod:`ltlsafe.verify.check.intervals`).
    """
    stormpy = _stormpy()
    if intervals is None:
        number: Any = float
        m = dtmc.transitions  # canonical CSR: sorted, no duplicates -> row order as Storm needs
        entries = m.data.tolist()
    else:
        number = stormpy.Interval
        m, upper = intervals
        entries = [stormpy.Interval(lo, hi) for lo, hi in zip(m.data.tolist(), upper.data.tolist())]
    n = dtmc.n_states
    ds, models = stormpy.datastructures, stormpy.models
    builder = ds.SparseMatrixBuilder[number](
        rows=n, columns=n, entries=int(m.nnz), force_dimensions=True
    )
    rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(m.indptr))
    builder.add_next_values(rows.tolist(), m.indices.tolist(), entries)
    labeling = models.StateLabeling(n)
    for name, mask in {"init": dtmc.initial > 0, **dtmc.labels}.items():
        labeling.add_label(name)
        labeling.set_states(name, ds.BitVector(n, np.flatnonzero(mask).tolist()))
    reward_models = {
        name: models.SparseRewardModel[number](
            optional_state_reward_vector=[number(v, v) for v in values.tolist()]
            if intervals is not None
            else values.tolist()
        )
        for name, values in dtmc.rewards.items()
    }
    components = models.SparseModelComponents[number](
        transition_matrix=builder.build(), state_labeling=labeling, reward_models=reward_models
    )
    return models.SparseDtmc[number](components)


def environment(precision: str = PRECISION) -> Any:
    """A ``stormpy.Environment``: native solver, optimistic value iteration, ``precision``."""
    stormpy = _stormpy()
    env_mod = stormpy.environments
    env = stormpy.Environment()
    solver = env.solver()
    solver.set_linear_equation_solver_type(env_mod.EquationSolverType.NATIVE)
    native = solver.native()
    native.method = env_mod.NativeLinearEquationSolverMethod.OPTIMISTIC_VALUE_ITERATION
    native.precision = env_mod.Rational(precision)
    native.relative_termination_criterion = True
    return env


def check_model(model: Any, dtmc: DTMC, properties: Sequence[Property]) -> list[float]:
    """Check resolved properties on a built model; values at the initial distribution."""
    stormpy = _stormpy()
    env = environment()
    support = dtmc.initial_states
    weights = dtmc.initial[support]
    values: list[float] = []
    for prop in properties:
        complement = False
        if isinstance(prop, ProbQuery) and prop.op == "G" and prop.bound is not None:
            # Storm's parser has no bounded G: G<=k φ = 1 − P[F<=k !φ], per state
            prop, complement = ProbQuery("F", Not(prop.right), bound=prop.bound), True
        text = str(prop)
        try:
            formula = stormpy.parse_properties(text)[0]
        except RuntimeError as exc:  # pragma: no cover - our canonical text always parses
            raise LtlsafeError(f"Storm could not parse {text!r}: {exc}") from None
        result = stormpy.model_checking(model, formula, environment=env)
        per_state = np.array([float(result.get_value(int(s))) for s in support])
        if complement:
            per_state = 1.0 - per_state
        if isinstance(prop, ProbQuery):  # rounding noise (e.g. -6e-17) is not a probability
            per_state = np.clip(per_state, 0.0, 1.0)
        if np.any(np.isinf(per_state)):
            values.append(float("inf"))
        else:
            value = float(weights @ per_state)
            if isinstance(prop, ProbQuery):  # weights sum to 1 only within rounding
                value = min(max(value, 0.0), 1.0)
            values.append(value)
    return values


def check(dtmc: DTMC, properties: Sequence[Property]) -> list[float]:
    """Build the Storm model from arrays and check resolved properties."""
    return check_model(build_model(dtmc), dtmc, properties)
