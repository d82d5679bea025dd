"""Reading a saved SB3 ``model.zip`` for tests that compare two trainings (``from model_files
import model_parts``; ``tests/`` is on the path through its conftest)."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path
from typing import Any

import torch


def model_parts(run: Path) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """``model.zip``'s saved attributes (without the start time), policy and optimizer state."""
    with zipfile.ZipFile(run / "model.zip") as archive:
        data = json.loads(archive.read("data"))
        policy = torch.load(io.BytesIO(archive.read("policy.pth")))
        optimizer = torch.load(io.BytesIO(archive.read("policy.optimizer.pth")))
    data.pop("start_time")  # when learn() began: differs between any two runs
    # SB3 stores a class as its pickle plus a repr of each member, with memory addresses
    # that differ between processes: the pickle is the saved value.
    for key, value in data.items():
        if isinstance(value, dict) and ":serialized:" in value:
            data[key] = {k: value[k] for k in (":type:", ":serialized:")}
    return data, policy, optimizer
