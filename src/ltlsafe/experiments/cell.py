"""The real sweep cell: train → evaluate → verify one config, returning its metrics row.

Called in a worker process by :func:`ltlsafe.experiments.sweep.execute_cell` (which owns
the run-directory protocol: ``cell.json`` first, ``result.json`` and ``DONE`` last). The
metric names (one flat mapping, the columns of ``results.csv``) are documented in
docs/report.md:

- Monte Carlo over the evaluation episodes: ``reward_*`` (environment reward, before the
  constraint's penalty, so modes compare on one scale), ``shaped_reward_*`` (what the agent
  was trained on), ``steps_*``, ``collisions_*``, ``violations_*``, ``battery_*``,
  ``radiation_*``, ``interventions_*`` — each ``_mean``, ``_ci_low``, ``_ci_high`` (rewards
  also ``_std``, ``_var``, ``_min``, ``_max``) — and ``completion_rate*``,
  ``violation_rate*``;
- DTMC values per backend: ``dtmc_<backend>_<quantity>`` (``steps``, ``collisions``,
  ``violations``, ``battery``, ``radiation``, ``p_safe``, ``p_done``, ``p_exceed``), sizes
  ``dtmc_states``, ``dtmc_transitions``, ``dtmc_visited_once`` (fraction of states seen on
  one step); with ``verify.validate`` the validated best abstraction ``validation_best``;
- timings: ``time_train_s``, ``time_evaluate_s``, ``time_verify_s``, ``train_steps_per_s``;
- ``episode_rewards``: the per-episode list (kept in result.json, not in the CSV).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ltlsafe.atomic import json_number
from ltlsafe.errors import ConfigError
from ltlsafe.experiments.grid import Cell

if TYPE_CHECKING:
    from ltlsafe.train.run import RunResult
    from ltlsafe.verify.pipeline import VerifyReport

# summary.json metric name → our quantity name.
_MC_NAMES = {
    "episode_reward": "reward",
    "shaped_reward": "shaped_reward",
    "steps": "steps",
    "steps_to_finish": "steps_to_finish",
    "violations_per_episode": "violations",
    "collisions_per_episode": "collisions",
    "interventions_per_episode": "interventions",
    "shield_failures_per_episode": "shield_failures",
    "battery": "battery",
    "radiation": "radiation",
    "served_per_episode": "served",
}


def run_cell(cell: Cell, run_dir: Path) -> dict[str, Any]:
    """Train, evaluate and verify ``cell`` in ``run_dir``; the flat metrics row."""
    import torch

    import ltlsafe.mdp.shield_table  # noqa: F401  (registers the model shield's builder)
    from ltlsafe.train import TrainConfig, train

    torch.set_num_threads(1)
    config = TrainConfig.from_dict(cell.config())
    start = time.perf_counter()
    result = train(config, run_dir)
    return finish_cell(cell, run_dir, result, time.perf_counter() - start)


def finish_cell(
    cell: Cell, run_dir: Path, result: RunResult, train_seconds: float
) -> dict[str, Any]:
    """Everything of a cell after its training: evaluate, verify; the flat metrics row.

    Args:
        cell: The cell.
        run_dir: Its run directory, holding the trained run.
        result: What training returned for this run.
        train_seconds: The ``time_train_s`` to record.
    """
    metrics: dict[str, Any] = {"time_train_s": train_seconds}
    metrics["train_steps_per_s"] = float(getattr(result, "steps_per_second", float("nan")))
    if getattr(result, "final_lambda", None) is not None:
        metrics["final_lambda"] = float(result.final_lambda)  # type: ignore[arg-type]

    from ltlsafe.train import evaluate

    start = time.perf_counter()
    summary = evaluate(
        run_dir,
        episodes=int(cell.evaluate.get("episodes", 100)),
        deterministic=bool(cell.evaluate.get("deterministic", True)),
        seed=cell.evaluate.get("seed"),
    )
    metrics["time_evaluate_s"] = time.perf_counter() - start
    metrics.update(flatten_summary(summary))
    metrics["episode_rewards"] = episode_rewards(run_dir)

    if cell.verify.get("enabled", True):
        start = time.perf_counter()
        report = run_verify(run_dir, cell.verify)
        metrics["time_verify_s"] = time.perf_counter() - start
        metrics["verify_status"] = "ok"
        metrics.update(flatten_verify(report))
    return metrics


def run_verify(run_dir: Path, settings: Mapping[str, Any]) -> VerifyReport:
    """Verify a run with a cell's ``verify`` settings (``abstraction``, ``backends``, …).

    ``validate`` is the number of fresh episodes of the validation block (0: none);
    ``validate_best`` is not read here (``reproduce`` validates the selected run only).
    """
    from ltlsafe.verify.pipeline import verify_run

    backends = settings.get("backends", ["storm", "builtin"])
    abstraction = settings.get("abstraction")
    return verify_run(
        run_dir,
        abstraction=None if abstraction is None else str(abstraction),
        backends=list(backends) if isinstance(backends, (list, tuple)) else [str(backends)],
        induced=bool(settings.get("induced", False)),
        validate=int(settings.get("validate", 0) or 0),
    )


def check_cells(cells: Sequence[Cell]) -> None:
    """Check what each cell reads only after its training, before any cell trains: the
    ``verify`` settings (``backends``, ``abstraction``, ``validate``) and the training
    config's own ``abstraction``.

    Raises:
        ConfigError: The first malformed value, naming the cell and the field.
    """
    from ltlsafe.verify import check_abstraction_field
    from ltlsafe.verify.pipeline import resolve_backends

    checked: set[str] = set()
    for cell in cells:
        settings = cell.verify
        texts = [
            str(settings.get("abstraction") or ""),
            str(cell.config().get("abstraction") or ""),
        ]
        key = repr((settings, texts))
        if key in checked:
            continue
        checked.add(key)
        try:
            if settings.get("enabled", True):
                backends = settings.get("backends", ["storm", "builtin"])
                names = backends if isinstance(backends, (list, tuple)) else [backends]
                resolve_backends([str(b) for b in names])
                validate = settings.get("validate", 0) or 0
                if isinstance(validate, bool) or not isinstance(validate, int) or validate < 0:
                    raise ConfigError(
                        f"validate: must be a number of episodes >= 0, got {validate!r}"
                    )
            holder = _profile_holder(cell)
            for text in texts:
                if text:
                    check_abstraction_field(text, holder)
        except ConfigError as exc:
            raise ConfigError(f"cell {cell.run_id!r}: verify: {exc}") from exc


def _profile_holder(cell: Cell) -> Any:
    """Something with the ``profile`` of the cell's environment (its named abstractions)."""
    from types import SimpleNamespace

    from ltlsafe.envs.profile import find_profile

    return SimpleNamespace(profile=find_profile(str(cell.config().get("env") or "")))


def flatten_summary(summary: Mapping[str, Any]) -> dict[str, Any]:
    """``eval/summary.json`` → flat Monte Carlo columns (see the module docstring)."""
    out: dict[str, Any] = {}
    metrics = summary.get("metrics", summary)
    out["episodes"] = summary.get("episodes")
    for name, entry in metrics.items():
        if not isinstance(entry, Mapping):
            continue
        q = _MC_NAMES.get(name, name)
        if "rate" in entry:  # a proportion with its Wilson interval
            out[q] = entry["rate"]
            low, high = _pair(entry.get("ci95"))
            out[f"{q}_ci_low"], out[f"{q}_ci_high"] = low, high
            continue
        if "mean" not in entry:
            continue
        out[f"{q}_mean"] = entry["mean"]
        low, high = _pair(entry.get("ci95"))
        out[f"{q}_ci_low"], out[f"{q}_ci_high"] = low, high
        if q in ("reward", "shaped_reward"):
            out[f"{q}_std"] = entry.get("std")
            out[f"{q}_var"] = entry.get("variance")
            out[f"{q}_min"] = entry.get("min")
            out[f"{q}_max"] = entry.get("max")
    return out


def episode_rewards(run_dir: Path) -> list[float]:
    """Per-episode environment reward from ``eval/trajectories.parquet`` (episode order)."""
    import pandas as pd

    path = Path(run_dir) / "eval" / "trajectories.parquet"
    if not path.is_file():
        return []
    column = "env_reward"
    frame = pd.read_parquet(path, columns=["episode", column])
    sums = frame.groupby("episode", sort=True)[column].sum()
    return [float(v) for v in sums.to_numpy()]


# verify.json's default property names (ltlsafe.verify.properties.defaults) → our quantities.
PROPERTY_QUANTITIES = {
    "steps": "steps",
    "collisions": "collisions",
    "battery": "battery",
    "radiation": "radiation",
    "no_collision": "p_safe",
    "exceed": "p_exceed",
    "done": "p_done",
    "done_within_k": "p_done_bounded",
    "spec": "p_spec",
}


def flatten_verify(report: VerifyReport) -> dict[str, Any]:
    """A verification report → flat DTMC columns.

    From the trajectory DTMC: ``dtmc_<backend>_<quantity>``, ``dtmc_states``,
    ``dtmc_transitions``, ``dtmc_build_s`` and the interval-DTMC bounds
    ``dtmc_interval_<quantity>_low/high``; from the exact induced DTMC (when built) the same
    with the prefix ``induced``. Properties outside :data:`PROPERTY_QUANTITIES` keep their
    own names.
    """
    out: dict[str, Any] = {}
    for prefix, chain in (("dtmc", report.trajectory), ("induced", report.induced)):
        if chain is None:
            continue
        for field, column in (
            ("states", "states"),
            ("transitions", "transitions"),
            ("build_seconds", "build_s"),
            ("visited_once_fraction", "visited_once"),
        ):
            if field in chain.dtmc:
                out[f"{prefix}_{column}"] = float(chain.dtmc[field])
        for backend, per_property in chain.values.items():
            for name, value in per_property.items():
                quantity = PROPERTY_QUANTITIES.get(str(name), str(name))
                out[f"{prefix}_{backend}_{quantity}"] = float(value)
        for name, pair in chain.bounds().items():
            quantity = PROPERTY_QUANTITIES.get(str(name), str(name))
            low, high = _pair(pair)
            out[f"{prefix}_interval_{quantity}_low"] = low
            out[f"{prefix}_interval_{quantity}_high"] = high
    if report.validation:
        out["validation_best"] = report.validation.get("best") or ""
        out["validation_episodes"] = float(report.validation["episodes"])
    return out


def _pair(value: Any) -> tuple[float, float]:
    if isinstance(value, (list, tuple)) and len(value) == 2:
        return _float(value[0]), _float(value[1])
    return float("nan"), float("nan")


def _float(value: Any) -> float:
    try:
        return float(json_number(value))
    except (TypeError, ValueError):
        return float("nan")
