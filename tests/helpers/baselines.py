"""Evaluated random-policy baseline runs, built once per session and copied per test.

Several test files need "a Serving (or Nuclear) run folder with a random policy's evaluation
of N episodes from seed s". Training is not involved, but each evaluation costs seconds;
:class:`BaselineRuns` builds each distinct one once and hands every test its own copy (tests
write ``verify.json`` and ``dtmc/`` into the run).
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ltlsafe.train import TrainConfig
from ltlsafe.train.evaluate import evaluate, write_baseline_config


class BaselineRuns:
    """A session cache of evaluated random baselines (see the module docstring)."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.built: dict[str, Path] = {}

    def __call__(
        self,
        dest: Path,
        config: Mapping[str, Any],
        *,
        episodes: int,
        seed: int,
        deterministic: bool = False,
    ) -> Path:
        """A copy at ``dest`` of the run of ``config`` with ``episodes`` random episodes."""
        key = json.dumps([config, episodes, seed, deterministic], sort_keys=True)
        if key not in self.built:
            folder = self.root / f"b{len(self.built)}" / "run"
            run = write_baseline_config(TrainConfig.from_dict(dict(config)), folder)
            evaluate(
                run, episodes=episodes, deterministic=deterministic, seed=seed, policy="random"
            )
            self.built[key] = run
        shutil.copytree(self.built[key], dest, ignore=shutil.ignore_patterns("run.lock"))
        return dest
