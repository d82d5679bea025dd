"""Model-checking backends: ``storm`` (stormpy), ``prism`` (a ``prism`` executable) and
``builtin`` (scipy.sparse). Each module has ``check(dtmc, properties) -> list[float]`` taking
resolved properties and ``is_available() -> bool``; they are imported only when used, so
that stormpy is not loaded by ``import ltlsafe.verify``.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from ltlsafe.errors import ConfigError

BACKENDS = ("storm", "prism", "builtin")
"""Every backend name, in the order `--backend all` runs them."""
BACKEND_CHOICES = (*BACKENDS, "all")
"""What ``ltlsafe verify --backend`` accepts: a backend, or ``all`` (every one available)."""


def load_backend(name: str) -> ModuleType:
    """The backend module called ``name``.

    Raises:
        ConfigError: for an unknown name (listing the known ones).
    """
    if name not in BACKENDS:
        raise ConfigError(f"unknown backend {name!r}; choose one of: {', '.join(BACKENDS)}")
    return importlib.import_module(f"ltlsafe.verify.check.backends.{name}")
