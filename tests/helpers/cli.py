"""Command-line arguments for tests that drive ``ltlsafe`` through its ``main``."""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any


def set_args(config: Mapping[str, Any]) -> list[str]:
    """``--set KEY=VALUE`` for every key of ``config`` (values as JSON, as the CLI reads them)."""
    return [a for k, v in config.items() for a in ("--set", f"{k}={json.dumps(v)}")]
