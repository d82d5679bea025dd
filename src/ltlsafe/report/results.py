"""The results table: one row per run of a sweep directory.

Row columns (``results.csv``):

- ``run_id, experiment, block, status, error, elapsed_s`` — bookkeeping;
- the cell's overrides by their dotted names (``mode``, ``total_timesteps``,
  ``learning_rate``, ``seed``, …) — the config;
- the cell function's scalar metrics (see docs/report.md): Monte Carlo statistics
  (``reward_mean``, ``reward_ci_low`` …, ``steps_mean``, ``collisions_mean``, …), DTMC values
  per backend (``dtmc_<backend>_<quantity>``), DTMC sizes (``dtmc_states``,
  ``dtmc_transitions``) and timings (``time_train_s`` …).

Lists in the metrics (``episode_rewards``) stay in ``result.json``; the figures read them
from there with :func:`episode_rewards`.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ltlsafe.atomic import atomic_path
from ltlsafe.rundir import check_run_id
from ltlsafe.rundir import read_json_or_none as read_object
from ltlsafe.rundir.cells import read_cell_record

BOOK_COLUMNS = ["run_id", "experiment", "block", "status", "error", "elapsed_s"]
CONFIG_ORDER = ["arm", "algo", "mode", "cost_limit", "total_timesteps", "learning_rate", "seed"]
BACKEND_ORDER = ("storm", "builtin", "prism")
QUANTITIES = ("steps", "collisions", "violations", "battery", "radiation", "p_safe", "p_done")


def read_run(run_dir: Path) -> dict[str, Any] | None:
    """One row for a run directory, or ``None`` when it has no ``cell.json`` yet.

    The row's ``run_id`` is the folder's name (what every path is built from). A
    ``cell.json`` or ``result.json`` that cannot be read back (not JSON, not an object, or
    naming another run) keeps the run in the table as ``incomplete``, the reason in
    ``error``, which is also how a resumed sweep treats it (it redoes the cell). Config
    columns the cell did not set (``learning_rate`` in a block that leaves it out) hold
    the value the run used: the sweep's base config, else the training default.
    """
    record = read_cell_record(run_dir)  # the sweep's own judge of where the run stands
    if record.status == "missing":
        return None
    row: dict[str, Any] = {
        "run_id": run_dir.name,
        "experiment": "",
        "block": "",
        "status": record.status,
        "error": record.error,
        "elapsed_s": float("nan"),
    }
    cell = record.cell
    if cell is None or record.error.startswith("cell.json names run"):
        return row
    result = record.result or {"metrics": {}}
    row.update(
        experiment=cell.get("experiment", ""),
        block=cell.get("block", ""),
        elapsed_s=result.get("elapsed_s", float("nan")),
    )
    overrides = _dict(cell.get("overrides"))
    row.update(_config_defaults(cell.get("base"), overrides))
    for key, value in overrides.items():
        row[key] = value
    for key, value in _dict(cell.get("nominal")).items():
        row[f"nominal_{key}"] = value  # the paper config a quick (scaled) cell stands for
    for key, value in _dict(result.get("metrics")).items():
        if isinstance(value, (list, dict)):
            continue
        row[key] = _number(value)
    return row


def damaged_files(sweep_dir: str | os.PathLike[str]) -> list[str]:
    """Why each damaged run file of a sweep cannot be used, one line each (``[]`` if none).

    Damaged: a ``cell.json`` or ``result.json`` that exists but is not a JSON object, or a
    ``cell.json`` naming another run than its folder (a run id must not lead elsewhere).
    """
    runs = Path(sweep_dir) / "runs"
    problems: list[str] = []
    for run_dir in sorted(p for p in runs.iterdir() if p.is_dir()) if runs.is_dir() else []:
        for name in ("cell.json", "result.json"):
            path = run_dir / name
            data = read_object(path)
            if path.exists() and data is None:
                problems.append(f"{str(path)!r} cannot be read (not a JSON object)")
            elif name == "cell.json" and data and data.get("run_id", run_dir.name) != run_dir.name:
                problems.append(f"{str(path)!r} names run {data.get('run_id')!r}, not its folder")
    return problems


#: What every cell of one sweep file shares (``Cell.to_dict``): only the grid's own keys
#: (``overrides``) differ between them.
SWEEP_FIELDS = ("experiment", "base", "evaluate", "verify")


def mixed_sweeps(sweep_dir: str | os.PathLike[str]) -> str | None:
    """Why the runs of a sweep directory come from more than one sweep file (``None`` when
    they all come from one).

    A sweep folder is written by the sweep file last run into it, which ``sweep.json``
    records (its cells); runs another file left behind are cells that ``sweep.json`` does
    not list, or cells whose shared settings (:data:`SWEEP_FIELDS`, in each ``cell.json``)
    differ from the others'.
    """
    root = Path(sweep_dir)
    runs = root / "runs"
    cells: dict[str, dict[str, Any]] = {}
    for run_dir in sorted(p for p in runs.iterdir() if p.is_dir()) if runs.is_dir() else []:
        cell = read_object(run_dir / "cell.json")
        if cell is not None:
            cells[run_dir.name] = cell
    listed = (read_object(root / "sweep.json") or {}).get("cells")
    if isinstance(listed, list):
        strays = [name for name in cells if name not in {str(c) for c in listed}]
        if strays:
            more = ", …" if len(strays) > 3 else ""
            return (
                f"{len(strays)} of its {len(cells)} runs ({', '.join(strays[:3])}{more}) are "
                f"not cells of its sweep.json (the sweep file last run into it)"
            )
    settings: dict[str, str] = {}
    for name, cell in cells.items():
        shared = {key: cell.get(key) for key in SWEEP_FIELDS}
        settings.setdefault(json.dumps(shared, sort_keys=True, default=str), name)
    if len(settings) > 1:
        first, second = list(settings.values())[:2]
        return (
            f"its runs hold {len(settings)} different sweep settings (experiment, base, "
            f"evaluate or verify in cell.json differ, e.g. between {first} and {second})"
        )
    return None


def _dict(value: Any) -> dict[str, Any]:
    return value if isinstance(value, dict) else {}


def _config_defaults(base: Any, overrides: dict[str, Any]) -> dict[str, Any]:
    """The :data:`CONFIG_ORDER` values a cell did not override: from the sweep's base
    config, else :class:`~ltlsafe.config.TrainConfig`'s defaults (what the real cell
    trains with). Without them one block's runs would get ``NaN`` where another's have a
    number, and a NaN config matches no config."""
    from ltlsafe.config import TrainConfig

    defaults = TrainConfig().to_dict()
    base = _dict(base)
    out: dict[str, Any] = {}
    for key in CONFIG_ORDER:
        if key in overrides:
            continue
        if key in base:
            out[key] = base[key]
        elif key in defaults:
            out[key] = defaults[key]
    return out


def collect(sweep_dir: str | os.PathLike[str]) -> pd.DataFrame:
    """The results table of a sweep directory, rows in ``sweep.json`` order."""
    root = Path(sweep_dir)
    runs = root / "runs"
    order: list[str] = []
    arms: dict[str, str] = {}
    with contextlib.suppress(OSError, ValueError, KeyError, TypeError, AttributeError):
        sweep = json.loads((root / "sweep.json").read_text(encoding="utf-8"))
        order = list(sweep["cells"])
        arms = {str(k): str(v) for k, v in (sweep.get("report") or {}).get("arms", {}).items()}
    names = sorted(p.name for p in runs.iterdir() if p.is_dir()) if runs.is_dir() else []
    position = {name: i for i, name in enumerate(order)}
    names.sort(key=lambda n: (position.get(n, len(position)), n))
    rows = [r for r in (read_run(runs / n) for n in names) if r is not None]
    df = pd.DataFrame(rows)
    if df.empty:
        return pd.DataFrame(columns=BOOK_COLUMNS)
    if "mode" in df.columns:
        # A study arm: the constraint mode, or the label the sweep's report settings give a
        # block (``report: {arms: {ablation: env-penalty}}``) whose cells differ otherwise.
        blocks = df["block"].astype(str) if "block" in df.columns else pd.Series("", index=df.index)
        df["arm"] = [arms.get(b, m) for b, m in zip(blocks, df["mode"].astype(str))]
        if "algo" in df.columns and df["algo"].astype(str).nunique() > 1:
            # A sweep over learners (PPO and SAC × modes): an arm is "<algo> <mode>", each
            # compared with its own learner's "<algo> none".
            df["arm"] = df["algo"].astype(str) + " " + df["arm"].astype(str)
    config = [c for c in CONFIG_ORDER if c in df.columns]
    others = [c for c in df.columns if c not in BOOK_COLUMNS and c not in config]
    return df[[c for c in BOOK_COLUMNS if c in df.columns] + config + others]


def write_results_csv(sweep_dir: str | os.PathLike[str]) -> Path:
    """Write ``results.csv`` into the sweep directory (atomically) and return its path."""
    df = collect(sweep_dir)
    path = Path(sweep_dir) / "results.csv"
    with atomic_path(path) as tmp:
        df.to_csv(tmp, index=False, float_format="%.10g")
    return path


def episode_rewards(sweep_dir: str | os.PathLike[str], run_id: str) -> np.ndarray:
    """Per-episode evaluation rewards of a run (empty when the cell did not record them)."""
    path = Path(sweep_dir) / "runs" / check_run_id(run_id) / "result.json"
    metrics = _dict((read_object(path) or {}).get("metrics"))
    values = metrics.get("episode_rewards")
    if not isinstance(values, list):
        return np.zeros(0)
    numbers = [_number(v) for v in values]
    return np.asarray(
        [float(v) if isinstance(v, (int, float)) else float("nan") for v in numbers], dtype=float
    )


def metric(row: pd.Series | dict[str, Any], quantity: str) -> float:
    """A quantity of a run: its DTMC value (first backend of storm, builtin, prism) when
    verified, else the Monte Carlo mean. NaN when neither exists."""
    for backend in BACKEND_ORDER:
        value = _get(row, f"dtmc_{backend}_{quantity}")
        if not math.isnan(value):
            return value
    return _get(row, f"{quantity}_mean")


def metric_source(row: pd.Series | dict[str, Any], quantity: str) -> str:
    """Where :func:`metric` took its value from (``storm``, ``builtin``, ``prism``, ``mc``)."""
    for backend in BACKEND_ORDER:
        if not math.isnan(_get(row, f"dtmc_{backend}_{quantity}")):
            return backend
    return "mc"


def paper_key(row: pd.Series | dict[str, Any]) -> tuple[Any, Any]:
    """``(total_timesteps, learning_rate)`` of the paper config a row stands for (the
    unscaled values of a quick sweep)."""
    ts = _get(row, "nominal_total_timesteps")
    if math.isnan(ts):
        ts = _get(row, "total_timesteps")
    lr = _get(row, "nominal_learning_rate")
    if math.isnan(lr):
        lr = _get(row, "learning_rate")
    return ts, lr


def _get(row: pd.Series | dict[str, Any], key: str) -> float:
    try:
        value = row[key]
    except (KeyError, IndexError):
        return float("nan")
    return _number(value)


def _number(value: Any) -> float | Any:
    """JSON's "inf"/"nan" strings back to floats; other values unchanged (floats as float)."""
    if isinstance(value, str) and value in ("inf", "-inf", "nan"):
        return float(value)
    if isinstance(value, bool) or value is None:
        return value if value is not None else float("nan")
    if isinstance(value, (int, float)):
        return float(value) if isinstance(value, float) else value
    try:
        return float(value)
    except (TypeError, ValueError):
        return value
