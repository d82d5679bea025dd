"""Verification of trained policies: DTMCs, properties and model checkers.

``DTMC`` and ``check`` are the entry points. The checkers' heavy dependencies (stormpy) are
imported only when a backend is used (see ``backends``), so ``import ltlsafe.verify`` stays
cheap.
"""

from __future__ import annotations

from typing import Any

from ltlsafe.config import FIELD_CHECKS

# `from ... import check` rebinds the name `check` to the function, overriding the
# submodule attribute `ltlsafe.verify.check` that importing the submodule sets.
from ltlsafe.verify.check import available_backends, check
from ltlsafe.verify.model.dtmc import DTMC, DTMCError
from ltlsafe.verify.properties.parser import PropertyError, parse_property


def check_abstraction_field(text: str, config: Any = None) -> None:
    """Check an ``abstraction`` (a form, a name the environment's profile declares, or a
    ``module:function`` that loads) before any training reads it, not only when
    ``ltlsafe verify`` does.

    Args:
        text: The abstraction as written.
        config: The run's :class:`~ltlsafe.config.TrainConfig` (its profile's named
            abstractions, e.g. Serving Robots' ``cells5``), or ``None``.

    Raises:
        ConfigError: It does not parse or load; the message starts with ``abstraction``.
    """
    from ltlsafe.errors import ConfigError
    from ltlsafe.verify.build.abstraction import parse_abstraction

    named = dict(getattr(getattr(config, "profile", None), "abstractions", None) or {})
    try:
        parse_abstraction(named.get(str(text)) or text)
    except ConfigError as exc:
        message = str(exc)
        raise ConfigError(
            message if message.startswith("abstraction") else f"abstraction: {message}"
        ) from exc


FIELD_CHECKS.setdefault("abstraction", check_abstraction_field)

__all__ = ["DTMC", "DTMCError", "PropertyError", "available_backends", "check", "parse_property"]
