"""Sweep grids: a YAML file → the list of cells (one training run each), pure and validated.

A sweep file names a base training config, the evaluation and verification settings, the
seeds, and one or more grid *blocks*. Each block combines **paired** lists (zipped: the
paper's §3.4.1 pairs ``(40k, 0.001), (60k, 0.0008), …``) with **product** lists (every
combination: §5's 5 × 5 timesteps × learning rates, or the constraint modes). Every block is
crossed with every seed. Keys inside blocks are dotted training-config keys
(``total_timesteps``, ``learning_rate``, ``mode``, ``env_options.step_limit``…); the training
config validates them when a cell runs, so the grid stays independent of its field list.

A ``quick`` section holds a smaller budget with the same outputs: it may replace ``seeds``,
``grid``, ``evaluate``, ``verify``, merge into ``base`` and scale numeric axes
(``scale: {total_timesteps: 0.05}``). ``chain: false`` at the top level stops cells that
differ only in ``total_timesteps`` from sharing one training (default true;
:mod:`ltlsafe.experiments.chain`). :func:`expand` is pure: the same mapping gives the same
cells in the same order, which is what makes resumed and Ray sweeps line up with local ones.

Example::

    experiment: serving
    base: {env: serving, spec: "G !collision"}
    evaluate: {episodes: 100}
    seeds: [0, 1, 2]
    grid:
      - paired: {total_timesteps: [40000, 60000, 80000], learning_rate: [0.001, 0.0008, 0.0006]}
        product: {mode: [none, penalty]}
"""

from __future__ import annotations

import copy
import itertools
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ltlsafe.config import set_dotted
from ltlsafe.errors import ConfigError

TOP_LEVEL_KEYS = (
    "experiment",
    "description",
    "base",
    "evaluate",
    "verify",
    "seeds",
    "grid",
    "select",
    "report",
    "quick",
    "chain",
)
BLOCK_KEYS = ("name", "paired", "product", "set")
QUICK_KEYS = ("seeds", "grid", "evaluate", "verify", "base", "scale", "select", "report")
EVALUATE_KEYS = ("episodes", "deterministic", "seed")
VERIFY_KEYS = ("abstraction", "backends", "induced", "enabled", "validate", "validate_best")
SELECT_KEYS = ("safety_metric", "threshold", "reward_metric", "min_completion")

DEFAULT_EVALUATE: dict[str, Any] = {"episodes": 100, "deterministic": True, "seed": 10_000}
DEFAULT_VERIFY: dict[str, Any] = {
    "enabled": True,
    "abstraction": None,  # None: the run config's (a generic env's own), else "exact"
    "backends": ["storm", "builtin"],
    "induced": False,
}

# Short names that make run ids readable ("penalty_ts40000_lr0.001_s0"); other keys use their
# last dotted component.
_SHORT_NAMES = {"mode": "", "total_timesteps": "ts", "learning_rate": "lr", "seed": "s"}
_ID_ORDER = ("mode", "total_timesteps", "learning_rate")


@dataclass(frozen=True)
class Cell:
    """One grid cell: a training run, its evaluation and its verification.

    Attributes:
        run_id: Directory name of the run inside the sweep's ``runs/`` folder; unique.
        overrides: Dotted training-config keys → values (includes ``seed``), applied on top
            of ``base``.
        base: The sweep's base training config (nested mapping).
        evaluate: Evaluation settings (``episodes``, ``deterministic``, ``seed``).
        verify: Verification settings (``enabled``, ``abstraction``, ``backends``, ``induced``,
            ``validate``: fresh episodes to score abstractions on, in every cell;
            ``validate_best``: the same for the run the report selects only, after the
            sweep, by ``ltlsafe reproduce``).
        experiment: The sweep's experiment name (``serving``, ``nuclear``…).
        block: Name of the grid block the cell came from.
        nominal: For a quick (scaled) cell, the unscaled values of the scaled keys
            (``{"total_timesteps": 40000}``): which paper config the cell stands for.
    """

    run_id: str
    overrides: dict[str, Any]
    base: dict[str, Any] = field(default_factory=dict)
    evaluate: dict[str, Any] = field(default_factory=dict)
    verify: dict[str, Any] = field(default_factory=dict)
    experiment: str = "sweep"
    block: str = "grid"
    nominal: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready mapping (what the sweep writes as ``cell.json``)."""
        return {
            "run_id": self.run_id,
            "experiment": self.experiment,
            "block": self.block,
            "overrides": dict(self.overrides),
            "base": copy.deepcopy(self.base),
            "evaluate": dict(self.evaluate),
            "verify": dict(self.verify),
            "nominal": dict(self.nominal),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Cell:
        """Inverse of :meth:`to_dict`."""
        return cls(
            run_id=str(data["run_id"]),
            overrides=dict(data.get("overrides", {})),
            base=copy.deepcopy(dict(data.get("base", {}))),
            evaluate=dict(data.get("evaluate", {})),
            verify=dict(data.get("verify", {})),
            experiment=str(data.get("experiment", "sweep")),
            block=str(data.get("block", "grid")),
            nominal=dict(data.get("nominal", {})),
        )

    def config(self) -> dict[str, Any]:
        """The full nested training config: ``base`` with the dotted overrides applied."""
        merged = copy.deepcopy(self.base)
        for key, value in self.overrides.items():
            set_dotted(merged, key, value)
        return merged


@dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep file: its settings and its cells.

    Attributes:
        experiment: Experiment name; also the default output folder name.
        cells: The expanded cells, in grid order.
        select: Model-selection settings (``safety_metric``, ``threshold``, ``reward_metric``).
        report: Free-form report settings (passed to the report builder).
        description: One line describing the sweep.
        quick: Whether the ``quick`` budget was applied.
        chain: Whether cells that differ only in ``total_timesteps`` may share one training
            (the file's top-level ``chain``, default true; ``ltlsafe.experiments.chain``).
    """

    experiment: str
    cells: tuple[Cell, ...]
    select: dict[str, Any] = field(default_factory=dict)
    report: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    quick: bool = False
    chain: bool = True

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready summary (what the sweep writes as ``sweep.json``)."""
        return {
            "experiment": self.experiment,
            "description": self.description,
            "quick": self.quick,
            "chain": self.chain,
            "select": dict(self.select),
            "report": dict(self.report),
            "cells": [c.run_id for c in self.cells],
        }


def load_sweep(path: str | os.PathLike[str], *, quick: bool = False) -> SweepSpec:
    """Read a sweep YAML file and expand it.

    Args:
        path: The YAML file.
        quick: Apply the file's ``quick`` section.

    Raises:
        ConfigError: The file is missing, not YAML, or has an unknown or malformed field.
    """
    import yaml  # pyyaml is light, but keep CLI registration free of imports anyway

    from ltlsafe.yamlfile import load_yaml

    file = Path(path)
    if not file.is_file():
        raise ConfigError(f"sweep config {str(file)!r} does not exist")
    try:
        data = load_yaml(file.read_text(encoding="utf-8"), f"sweep config {str(file)!r}")
    except OSError as exc:
        raise ConfigError(f"sweep config {str(file)!r} cannot be read: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"sweep config {str(file)!r} is not a text file (YAML)") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"sweep config {str(file)!r} is not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"sweep config {str(file)!r} must be a mapping at the top level")
    data.setdefault("experiment", file.stem)
    return expand(data, quick=quick)


def expand(data: Mapping[str, Any], *, quick: bool = False) -> SweepSpec:
    """Expand a sweep mapping into its cells (pure: no I/O, deterministic order).

    Cells are ordered block by block, then by the block's paired index, then by the product
    in the order the keys are written (last key varying fastest), then by seed.

    Raises:
        ConfigError: An unknown key (named, with the allowed ones), an empty list, paired
            lists of different lengths, or two cells with the same run id.
    """
    _check_keys(data, TOP_LEVEL_KEYS, "sweep config")
    spec = copy.deepcopy(dict(data))
    nominal_blocks: list[Any] | None = None
    if quick:
        spec, nominal_blocks = _apply_quick(spec)
    experiment = str(spec.get("experiment") or "sweep")
    base = spec.get("base") or {}
    if not isinstance(base, dict):
        raise ConfigError("sweep config field 'base' must be a mapping of training-config keys")
    evaluate = {**DEFAULT_EVALUATE, **_mapping(spec.get("evaluate"), "evaluate", EVALUATE_KEYS)}
    verify = {**DEFAULT_VERIFY, **_mapping(spec.get("verify"), "verify", VERIFY_KEYS)}
    select = _mapping(spec.get("select"), "select", SELECT_KEYS)
    report = spec.get("report") or {}
    if isinstance(report, dict) and "published" in report:
        from ltlsafe.report.published import parse_published

        parse_published(report["published"])  # a malformed block fails now, not after training
    chain = spec.get("chain", True)
    if not isinstance(chain, bool):
        raise ConfigError(f"sweep config field 'chain' must be true or false, got {chain!r}")
    seeds = _seeds(spec.get("seeds", [0]))
    blocks = spec.get("grid")
    if blocks is None:
        blocks = [{}]
    if isinstance(blocks, dict):
        blocks = [blocks]
    if not isinstance(blocks, list) or not blocks:
        raise ConfigError("sweep config field 'grid' must be a non-empty list of blocks")

    cells: list[Cell] = []
    seen: dict[str, tuple[str, dict[str, Any]]] = {}
    for index, block in enumerate(blocks):
        block_name, combos = _expand_block(block, index)
        nominal_combos: list[dict[str, Any]] = [{} for _ in combos]
        if nominal_blocks is not None and index < len(nominal_blocks):
            _, originals = _expand_block(nominal_blocks[index], index)
            if len(originals) == len(combos):
                nominal_combos = [
                    {k: o[k] for k in o if k in c and o[k] != c[k]}
                    for o, c in zip(originals, combos)
                ]
        for combo, nominal in zip(combos, nominal_combos):
            for seed in seeds:
                overrides = {**combo, "seed": seed}
                run_id = make_run_id(overrides)
                if run_id in seen:
                    raise _twice(run_id, *seen[run_id], block_name, overrides)
                seen[run_id] = (block_name, overrides)
                cells.append(
                    Cell(
                        run_id=run_id,
                        overrides=overrides,
                        base=copy.deepcopy(base),
                        evaluate=dict(evaluate),
                        verify=dict(verify),
                        experiment=experiment,
                        block=block_name,
                        nominal=nominal,
                    )
                )
    return SweepSpec(
        experiment=experiment,
        cells=tuple(cells),
        select=select,
        report=dict(report) if isinstance(report, dict) else {},
        description=str(spec.get("description") or ""),
        quick=quick,
        chain=chain,
    )


def _twice(
    run_id: str, block: str, first: Mapping[str, Any], again: str, second: Mapping[str, Any]
) -> ConfigError:
    """The error for two cells with one run id: which values print alike, or which blocks
    repeat a cell."""
    differ = [k for k in sorted({*first, *second}) if first.get(k) != second.get(k)]
    if differ:
        values = "; ".join(f"{k}: {first.get(k)!r} and {second.get(k)!r}" for k in differ)
        where = f"block {block!r}" if block == again else f"blocks {block!r} and {again!r}"
        return ConfigError(
            f"grid cell {run_id!r} appears twice in {where}: {values} give the same run id "
            "(numbers are written with 6 significant digits); give values that differ there"
        )
    return ConfigError(
        f"grid cell {run_id!r} appears twice (blocks {block!r} and {again!r}); give the "
        "blocks different values"
    )


def make_run_id(overrides: Mapping[str, Any]) -> str:
    """A readable, filesystem-safe run id from a cell's overrides.

    ``mode``, ``total_timesteps`` and ``learning_rate`` come first, other keys in sorted
    order, ``seed`` last: ``penalty_ts40000_lr0.001_s0``.
    """
    keys = [k for k in _ID_ORDER if k in overrides]
    keys += sorted(k for k in overrides if k not in _ID_ORDER and k != "seed")
    if "seed" in overrides:
        keys.append("seed")
    parts = []
    for key in keys:
        short = _SHORT_NAMES.get(key, key.split(".")[-1])
        parts.append(f"{short}{_format_value(overrides[key])}")
    run_id = "_".join(p for p in parts if p) or "run"
    return "".join(ch if ch.isalnum() or ch in "._-" else "-" for ch in run_id)


def _format_value(value: Any) -> str:
    if isinstance(value, bool):
        return "T" if value else "F"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def _expand_block(block: Any, index: int) -> tuple[str, list[dict[str, Any]]]:
    if not isinstance(block, dict):
        raise ConfigError(f"grid block {index} must be a mapping with 'paired'/'product'/'set'")
    _check_keys(block, BLOCK_KEYS, f"grid block {index}")
    name = str(block.get("name") or f"block{index}")
    paired = _mapping(block.get("paired"), f"grid block {name!r} 'paired'")
    product = _mapping(block.get("product"), f"grid block {name!r} 'product'")
    fixed = _mapping(block.get("set"), f"grid block {name!r} 'set'")
    for key, values in {**paired, **product}.items():
        if not isinstance(values, list) or not values:
            raise ConfigError(f"grid block {name!r} key {key!r} must be a non-empty list")
    overlap = (set(paired) & set(product)) | ((set(paired) | set(product)) & set(fixed))
    if overlap:
        raise ConfigError(f"grid block {name!r} sets {sorted(overlap)} more than once")
    lengths = {k: len(v) for k, v in paired.items()}
    if len(set(lengths.values())) > 1:
        raise ConfigError(
            f"grid block {name!r}: paired lists must have the same length, got {lengths}"
        )
    n_pairs = next(iter(lengths.values())) if lengths else 1
    product_keys = list(product)
    combos: list[dict[str, Any]] = []
    for i in range(n_pairs):
        pair = {k: v[i] for k, v in paired.items()}
        for values in itertools.product(*(product[k] for k in product_keys)):
            combos.append({**fixed, **pair, **dict(zip(product_keys, values))})
    return name, combos


def _apply_quick(spec: dict[str, Any]) -> tuple[dict[str, Any], list[Any] | None]:
    """The spec with the quick budget, and the unscaled grid blocks (for ``Cell.nominal``)."""
    quick = _mapping(spec.pop("quick", None), "quick", QUICK_KEYS)
    for key in ("seeds", "grid", "select", "report"):
        if key in quick:
            spec[key] = quick[key]
    for key in ("evaluate", "verify", "base"):
        if key in quick:
            merged = dict(spec.get(key) or {})
            merged.update(_mapping(quick[key], f"quick.{key}"))
            spec[key] = merged
    scale = _mapping(quick.get("scale"), "quick.scale")
    if not scale:
        return spec, None
    blocks = spec.get("grid") or [{}]
    blocks = blocks if isinstance(blocks, list) else [blocks]
    spec["grid"] = [_scale_block(b, scale) for b in blocks]
    return spec, blocks


def _scale_block(block: Any, scale: Mapping[str, Any]) -> Any:
    if not isinstance(block, dict):
        return block
    out = copy.deepcopy(block)
    for section in ("paired", "product", "set"):
        values = out.get(section)
        if not isinstance(values, dict):
            continue
        for key, factor in scale.items():
            if key not in values:
                continue
            if not isinstance(factor, (int, float)) or factor <= 0:
                raise ConfigError(f"quick.scale.{key} must be a positive number, got {factor!r}")
            if section == "set":
                values[key] = _scaled(values[key], float(factor))
            else:
                values[key] = [_scaled(v, float(factor)) for v in values[key]]
    return out


def _scaled(value: Any, factor: float) -> Any:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"quick.scale applies to numbers only, got {value!r}")
    if isinstance(value, int):
        return max(1, int(math.ceil(value * factor)))
    return value * factor


def _seeds(value: Any) -> list[int]:
    if isinstance(value, int) and not isinstance(value, bool):
        return [value]
    if not isinstance(value, list) or not value:
        raise ConfigError(
            f"sweep config field 'seeds' must be a non-empty list of ints, got {value!r}"
        )
    for seed in value:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError(f"sweep config field 'seeds': {seed!r} is not a non-negative int")
    if len(set(value)) != len(value):
        raise ConfigError(f"sweep config field 'seeds' repeats a seed: {value}")
    return list(value)


def _mapping(value: Any, where: str, allowed: Sequence[str] | None = None) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(f"sweep config field {where!r} must be a mapping, got {value!r}")
    if allowed is not None:
        _check_keys(value, allowed, f"sweep config field {where!r}")
    return dict(value)


def _check_keys(data: Mapping[str, Any], allowed: Sequence[str], where: str) -> None:
    for key in data:
        if key not in allowed:
            raise ConfigError(f"{where}: unknown key {key!r}; allowed keys: {', '.join(allowed)}")
