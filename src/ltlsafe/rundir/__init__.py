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
    run.lock                     held by the process writing it     RunDir.lock()

An evaluation of any other policy than the run's model (``ltlsafe evaluate RUN --policy
heuristic``, a random baseline) never touches the model's files: it lives, with its own
``summary.json``, ``verify.json`` and ``dtmc/``, in ``eval/<policy>/`` —
``RunDir(path, policy="random")``.

One process writes a run folder at a time: ``train``, ``evaluate``, ``verify`` and a sweep's
cell worker hold ``run.lock`` (:mod:`ltlsafe.rundir.lock`), and a second writer is refused,
naming the holder. Folders inside a run are real folders: a symbolic link to a folder
(``eval/``, ``dtmc/``, ``tb/`` …) is refused before anything is written.

Files are written through :mod:`ltlsafe.atomic`; JSON files keep non-finite floats as
strings (``"inf"``), which :func:`read_json_object` turns back into floats. The trajectory
schema is :mod:`ltlsafe.rundir.trajectories`.
"""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ltlsafe.atomic import json_restore
from ltlsafe.errors import ConfigError, output_error
from ltlsafe.rundir.lock import RUN_LOCK, FolderLock, run_lock

#: The files and folders that belong to one trained model: a new training run into a folder
#: that holds any of them would mix two models' results, so it is refused unless forced,
#: and forcing removes them all first. (A sweep's ``cell.json`` describes the cell, not the
#: model, and stays.)
MODEL_FILES: tuple[str, ...] = (
    "config.json",
    "run.json",
    "progress.csv",
    "model.zip",
    "tb",
    "eval",
    "dtmc",
    "verify.json",
    "result.json",
    "error.txt",
    "DONE",
)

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


#: The policy a run directory's own files belong to.
MODEL = "model"


@dataclass(frozen=True)
class RunDir:
    """The paths of one run directory (nothing is created or read on construction).

    Args:
        root: The run directory.
        policy: Whose evaluation and verification the paths name: ``"model"`` (the run's
            trained model: ``eval/``, ``verify.json``, ``dtmc/``) or another policy's name
            (``eval/<policy>/`` holds all of them).
    """

    root: Path
    policy: str = MODEL

    def __init__(self, root: str | os.PathLike[str], policy: str = MODEL) -> None:
        if not policy or "/" in policy or policy in (".", ".."):
            raise ConfigError(f"policy: {policy!r} is not a name (one path component)")
        object.__setattr__(self, "root", Path(root))
        object.__setattr__(self, "policy", policy)

    def for_policy(self, policy: str) -> RunDir:
        """The same run directory, with the paths of ``policy``'s evaluation."""
        return RunDir(self.root, policy)

    @property
    def _results(self) -> Path:
        """Where this policy's verification lives: the run itself for the model."""
        return self.root if self.policy == MODEL else self.eval_dir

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
        """``eval/`` (the model's evaluation) or ``eval/<policy>/``."""
        base = self.root / "eval"
        return base if self.policy == MODEL else base / self.policy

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
        return self._results / "dtmc"

    @property
    def verify(self) -> Path:
        """``verify.json``: model-checking results."""
        return self._results / "verify.json"

    def model_files(self) -> list[Path]:
        """The :data:`MODEL_FILES` that exist in the folder (an earlier run's results)."""
        return [self.root / name for name in MODEL_FILES if os.path.lexists(self.root / name)]

    def prepare(self, *, force: bool = False) -> bool:
        """Make the folder ready for a new training run; ``True`` if it was created here.

        Args:
            force: Remove an earlier run's files (:data:`MODEL_FILES`) instead of refusing.

        Raises:
            ConfigError: The path is a file, or the folder holds an earlier run and
                ``force`` is false (the message names ``--force``).
            OutputError: The folder cannot be created or cleared.
        """
        existing = self.check_new_run(force=force)
        created = not self.root.exists()
        try:
            for path in existing:
                _remove(path)
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise output_error(self.root, exc) from None
        return created

    def check_new_run(self, *, force: bool = False) -> list[Path]:
        """The earlier run's files that a new training run would remove (nothing is changed).

        Raises:
            ConfigError: The path is a file, or the folder holds an earlier run and
                ``force`` is false (the message names ``--force``).
        """
        if os.path.lexists(self.root) and not self.root.is_dir():
            raise ConfigError(f"run: {str(self.root)!r} is a file, not a run folder")
        existing = self.model_files() if self.root.is_dir() else []
        if existing and not force:
            names = ", ".join(p.name + ("/" if p.is_dir() else "") for p in existing)
            raise ConfigError(
                f"run: {str(self.root)!r} already holds a run ({names}); pass --force to "
                f"replace it, or choose another folder"
            )
        return existing

    def lock(self, role: str, *, create: bool = True) -> FolderLock:
        """The folder's lock (``run.lock``; :mod:`ltlsafe.rundir.lock`), for a ``with``.

        Args:
            role: What the holder does, named to a second writer that is refused.
            create: Create the folder (and its parents) when missing.
        """
        return run_lock(self.root, role=role, create=create)

    def discard(self, *, created: bool) -> None:
        """Remove what an unfinished run wrote: the whole folder if it was ``created`` by
        :meth:`prepare`, else only its :data:`MODEL_FILES` (never raises)."""
        try:
            if created:
                shutil.rmtree(self.root, ignore_errors=True)
            else:
                for path in self.model_files():
                    _remove(path)
        except OSError:
            pass  # cleaning up after a failure must not hide the failure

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
            rel = self.trajectories.relative_to(self.root)
            how = "" if self.policy == MODEL else f" --policy {self.policy}"
            raise ConfigError(
                f"run: {str(self.root)!r} has no {rel}; run `ltlsafe evaluate {self.root}{how}` "
                "first"
            )
        return self.trajectories


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink(missing_ok=True)


def check_run_id(run_id: object) -> str:
    """``run_id`` if it can name a run folder inside a sweep's ``runs/``, else an error.

    A run id is what :func:`ltlsafe.experiments.grid.make_run_id` writes: one path
    component of letters, digits, ``.``, ``_`` and ``-``, and not ``.`` or ``..``. Ids read
    back from files (``cell.json``) pass through here before a path is built from them, so
    a damaged or hostile file cannot point outside the sweep.

    Raises:
        ConfigError: The id is not a string of that form.
    """
    if (
        not isinstance(run_id, str)
        or run_id in ("", ".", "..")
        or not all(ch.isalnum() or ch in "._-" for ch in run_id)
    ):
        raise ConfigError(
            f"run id {run_id!r} is not a run folder name (one path component of letters, "
            f"digits, '.', '_' and '-')"
        )
    return run_id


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


def read_json_or_none(path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The JSON object in ``path`` as written, or ``None`` when it is missing, unreadable or not
    an object (for bookkeeping that must treat a damaged file as absent)."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        return None
    return data if isinstance(data, dict) else None


def progress_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    """The text of ``progress.csv`` for the given rows (:data:`PROGRESS_COLUMNS`)."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(PROGRESS_COLUMNS), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow(row)
    return buf.getvalue()


__all__ = [
    "MODEL",
    "PROGRESS_COLUMNS",
    "RUN_LOCK",
    "RunDir",
    "progress_csv",
    "read_json_object",
    "read_json_or_none",
]
