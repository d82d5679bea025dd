"""Verification of trained policies: DTMCs, properties and model checkers.

``DTMC`` and ``check`` are the entry points. The checkers' heavy dependencies (stormpy) are
imported only when a backend is used (see ``backends``), so ``import ltlsafe.verify`` stays
cheap.
"""

from __future__ import annotations

# `from ... import check` rebinds the name `check` to the function, overriding the
# submodule attribute `ltlsafe.verify.check` that importing the submodule sets.
from ltlsafe.verify.check import available_backends, check
from ltlsafe.verify.model.dtmc import DTMC, DTMCError
from ltlsafe.verify.properties.parser import PropertyError, parse_property

__all__ = ["DTMC", "DTMCError", "PropertyError", "available_backends", "check", "parse_property"]
