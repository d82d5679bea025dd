"""The run directory: where each file of a run lives, and how it is read back.

A run directory (``runs/<experiment>/<run-id>/``) is the contract between training,
evaluation, verification, sweeps and the report; every layer reaches its files through
:class:`RunDir`, never by spelling a path::

    config.json                  the validated training config      RunDir.config
    run.json                     versions, final λ, wall time       RunDir.run_info
    progress.csv                 one row per rollout                RunDir.progress
    model.zip                    the SB3 model                      RunDir.model
    eval/trajectories.parquet    one row per evaluation step        RunDir.trajectories
    eval/summary.json            evaluation metrics with CIs        RunDir.summary
    dtmc/                        PRISM files of the checked chains  RunDir.dtmc_dir
    verify.json                  model-checking results             RunDir.verify

Files are written through :mod:`ltlsafe.atomic`; JSON files keep non-finite floats as
strings (``"inf"``), which :func:`read_json_object` turns back into floats. The trajectory
schema is :mod:`ltlsafe.rundir.trajectories`.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ltlsafe.atomic import json_restore
from ltlsafe.errors import ConfigError

#: Columns of ``progress.csv``, one row per rollout.
PROGRESS_COLUMNS: tuple[str, ...] = (
    "timesteps",
    "episodes",
    "ep_reward_mean",
    "ep_shaped_reward_mean",
    "ep_length_mean",
    "ep_cost_mean",
    "ep_violation_rate",
    "lambda",
    "interventions",
    "shield_failures",
    "steps_per_s",
    "time_s",
)


@dataclass(frozen=True)
class RunDir:
    """The paths of one run directory (nothing is created or read on construction).

    Args:
        root: The run directory.
    """

    root: Path

    def __init__(self, root: str | os.PathLike[str]) -> None:
        object.__setattr__(self, "root", Path(root))

    @property
    def config(self) -> Path:
        """``config.json``: the validated training config."""
        return self.root / "config.json"

    @property
    def run_info(self) -> Path:
        """``run.json``: package versions, final λ, wall time, throughput."""
        return self.root / "run.json"

    @property
    def progress(self) -> Path:
        """``progress.csv``: one row per rollout (:data:`PROGRESS_COLUMNS`)."""
        return self.root / "progress.csv"

    @property
    def model(self) -> Path:
        """``model.zip``: the Stable-Baselines3 model."""
        return self.root / "model.zip"

    @property
    def eval_dir(self) -> Path:
        """``eval/``: what the last evaluation wrote."""
        return self.root / "eval"

    @property
    def trajectories(self) -> Path:
        """``eval/trajectories.parquet``: one row per evaluation step."""
        return self.eval_dir / "trajectories.parquet"

    @property
    def summary(self) -> Path:
        """``eval/summary.json``: evaluation metrics with confidence intervals."""
        return self.eval_dir / "summary.json"

    @property
    def dtmc_dir(self) -> Path:
        """``dtmc/``: PRISM explicit and language files of the checked chains."""
        return self.root / "dtmc"

    @property
    def verify(self) -> Path:
        """``verify.json``: model-checking results."""
        return self.root / "verify.json"

    def read_config(self) -> dict[str, Any]:
        """The saved training config as a mapping.

        Raises:
            ConfigError: The folder has no ``config.json`` or it is not a JSON object.
        """
        if not self.config.is_file():
            raise ConfigError(
                f"run: {str(self.root)!r} has no config.json (is it a run directory?)"
            )
        # A config holds user strings, not results: no "inf"/"nan" decoding here.
        return read_json_object(self.config, restore=False)

    def read_run_info(self) -> dict[str, Any] | None:
        """``run.json``, or ``None`` when the run has none (an untrained baseline)."""
        return read_json_object(self.run_info) if self.run_info.is_file() else None

    def require_trajectories(self) -> Path:
        """The trajectory file's path.

        Raises:
            ConfigError: The run was not evaluated yet (the message says what to run).
        """
        if not self.trajectories.is_file():
            raise ConfigError(
                f"run: {str(self.root)!r} has no eval/trajectories.parquet; run `ltlsafe "
                f"evaluate {self.root}` first"
            )
        return self.trajectories


def read_json_object(path: str | os.PathLike[str], *, restore: bool = True) -> dict[str, Any]:
    """A JSON object from ``path``; with ``restore``, ``"inf"``/``"nan"`` strings become floats.

    Raises:
        ConfigError: The file cannot be read, is not JSON, or holds no object (the message
            names the file).
    """
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"run: cannot read {str(p)!r}: {exc.strerror}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"run: {str(p)!r} is not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"run: {str(p)!r} must hold a JSON object")
    if not restore:
        return data
    restored: dict[str, Any] = json_restore(data)
    return restored


def progress_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    """The text of ``progress.csv`` for the given rows (:data:`PROGRESS_COLUMNS`)."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(PROGRESS_COLUMNS), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow(row)
    return buf.getvalue()


__all__ = ["PROGRESS_COLUMNS", "RunDir", "progress_csv", "read_json_object"]
