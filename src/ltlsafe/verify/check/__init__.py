"""``check(dtmc, properties, backend)``: the one entry point to every model checker.

Properties are parsed and resolved against the DTMC (unknown labels and rewards are
reported before any backend runs), then handed to the backend as AST values.
"""

from __future__ import annotations

from collections.abc import Sequence

from ltlsafe.verify.check.backends import BACKENDS, load_backend
from ltlsafe.verify.model.dtmc import DTMC
from ltlsafe.verify.properties.parser import Property, resolve


def resolve_all(dtmc: DTMC, properties: Sequence[str | Property]) -> list[Property]:
    """Parse and resolve properties against ``dtmc``'s labels and reward structures."""
    if isinstance(properties, str):  # a lone string would iterate character by character
        properties = [properties]
    return [resolve(p, list(dtmc.labels), list(dtmc.rewards)) for p in properties]


def check(dtmc: DTMC, properties: Sequence[str | Property], backend: str = "storm") -> list[float]:
    """Model-check properties on a DTMC.

    Args:
        dtmc: the chain.
        properties: PRISM-syntax strings (see :mod:`ltlsafe.verify.properties.parser`) or
            parsed properties; a single string is accepted too.
        backend: ``"storm"``, ``"prism"`` or ``"builtin"``.

    Returns:
        One value per property, in order: the value at the initial distribution (the
        per-state values weighted by the initial probabilities); ``float('inf')`` for an
        infinite expected reward.

    Raises:
        PropertyError: a property is unparsable or unsupported.
        LabelError: a property names a label the DTMC does not have.
        ConfigError: unknown backend.
        LtlsafeError: the backend is unavailable (e.g. no ``prism`` on PATH).
    """
    module = load_backend(backend)
    resolved = resolve_all(dtmc, properties)
    values = module.check(dtmc, resolved)
    return [float(v) for v in values]


def available_backends() -> list[str]:
    """The backends usable on this machine, in :data:`BACKENDS` order."""
    return [name for name in BACKENDS if load_backend(name).is_available()]
