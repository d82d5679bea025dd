"""What the environment allows: reference policies evaluated beside a sweep's trained models.

After the grid, a sweep evaluates on the *same* evaluation episodes as its cells:

* every reference policy of the environment's profile (Serving Robots: the scripted
  ``heuristic``) and a uniformly ``random`` policy, through the constraint layer in mode
  ``none`` (the environment as it is);
* the environment's lower bound on the steps of a completed episode, where it has one
  (Serving Robots: the arrival bound);
* where the environment's transition model is known (Nuclear Plant), the exact optimal
  policy without the constraint and the exact optimal safe policy
  (:func:`ltlsafe.verify.optimal.optimal_references`), each with its expected steps,
  reward structures and probability of violating the spec.

They go to ``references.json`` at the sweep's root (the report shows them as reference rows
of its tables) and the evaluations to ``references/<policy>/``. No training is involved,
so this takes seconds.
"""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ltlsafe.atomic import write_json
from ltlsafe.experiments.grid import Cell

#: The file the report reads.
REFERENCES_FILE = "references.json"


def _evaluation_seeds(cells: Sequence[Cell]) -> list[int]:
    """The distinct first evaluation seeds of the cells (usually one)."""
    from ltlsafe.train.evaluate import EVAL_SEED_OFFSET

    seeds = set()
    for cell in cells:
        seed = cell.evaluate.get("seed")
        if seed is None:
            seed = int(cell.overrides.get("seed", cell.base.get("seed", 0))) + EVAL_SEED_OFFSET
        seeds.add(int(seed))
    return sorted(seeds)


def write_references(cells: Sequence[Cell], out_dir: str | Path) -> dict[str, Any] | None:
    """Evaluate the reference policies on the cells' evaluation episodes; write the file.

    Returns:
        The content of ``references.json``, or ``None`` for a sweep without cells or of an
        environment unknown to the registry (nothing is written then).
    """
    from ltlsafe.envs.profile import find_profile
    from ltlsafe.experiments.cell import flatten_summary
    from ltlsafe.train import TrainConfig, evaluate
    from ltlsafe.train.evaluate import write_baseline_config

    if not cells:
        return None
    cell = cells[0]
    base = {k: v for k, v in cell.config().items() if k not in ("mode", "seed")}
    base.update(progress_bar=False, tensorboard=False)
    profile = find_profile(str(base.get("env", "")))
    if profile is None:
        return None
    config = TrainConfig.from_dict({**base, "mode": "none"})
    episodes = int(cell.evaluate.get("episodes", 100))
    seeds = _evaluation_seeds(cells)
    root = Path(out_dir) / "references"
    policies: dict[str, list[dict[str, Any]]] = {}
    for name in (*profile.reference_policies, "random"):
        for seed in seeds:
            run = root / f"{name}-{seed}"
            shutil.rmtree(run, ignore_errors=True)  # references are recomputed every time
            write_baseline_config(config, run)
            summary = evaluate(run, episodes, seed=seed, policy=name)
            policies.setdefault(name, []).append(flatten_summary(summary))
    out: dict[str, Any] = {
        "episodes": episodes,
        "evaluation_seeds": seeds,
        "mode": "none",
        "policies": {name: _mean_rows(rows) for name, rows in policies.items()},
    }
    episode_seeds = [s + i for s in seeds for i in range(episodes)]
    bound = profile.lower_bound(episode_seeds, config.env_options)
    if bound is not None:
        out["lower_bound"] = {"steps_to_finish": float(np.mean(bound))}
    if profile.model_available(config.core_options):
        from ltlsafe.verify.optimal import optimal_references

        # The cells' own training config (spec, options, γ, penalty): what PPO optimises.
        out["optimal"] = optimal_references(cell.config())
    write_json(Path(out_dir) / REFERENCES_FILE, out)
    return out


def _mean_rows(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The mean over evaluation seeds of each numeric metric."""
    keys = [k for k, v in rows[0].items() if isinstance(v, (int, float)) and v is not None]
    return {k: float(np.mean([float(r[k]) for r in rows if r.get(k) is not None])) for k in keys}
