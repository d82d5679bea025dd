"""Evaluate a trained run — or a reference policy — into trajectories and a summary with CIs.

``evaluate(run_dir, episodes=100, deterministic=True, seed=None, policy="model")`` runs
``episodes`` episodes *in parallel* — one batched-core copy per episode, copy ``i`` seeded
``seed + i`` — through the same constraint layer the run trained with (the shield stays on
in a shield run; penalty and λ shape the recorded ``reward`` column), with the run's model
or another policy acting: ``random`` (uniform actions) or one of the environment's
reference policies (its profile's ``reference_policies``, e.g. Serving Robots'
``heuristic``). It writes (``eval/<policy>/`` instead of ``eval/`` for any policy but the
model, so a baseline never overwrites the model's results)

* ``run_dir/eval/trajectories.parquet`` — one row per step, the schema of
  :mod:`ltlsafe.rundir.trajectories` (docs/contracts.md),
* ``run_dir/eval/summary.json`` — per-episode metrics with mean, std, variance, min, max and
  a 95 % confidence interval (Student t for means, Wilson for rates; :mod:`ltlsafe.stats`),
  plus the environment's own metrics (its profile's ``summary_metrics``).

The default evaluation seed is ``config.seed + 1_000_000`` so evaluation episodes are not the
training run's first episodes. The summary holds no timestamps: the same run, episodes,
mode and seed give a byte-identical ``summary.json``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ltlsafe import __version__, atomic
from ltlsafe.config import TrainConfig, load_run_config
from ltlsafe.errors import ConfigError
from ltlsafe.limits import (
    MAX_COPIES,
    check_copies,
    check_recorded_episodes,
)
from ltlsafe.logic.monitor import Verdict
from ltlsafe.rundir import MODEL, RunDir
from ltlsafe.rundir.lock import holds_run_lock
from ltlsafe.stats import describe_mean, describe_rate

#: Offset of the default evaluation seed from the training seed.
EVAL_SEED_OFFSET = 1_000_000


@holds_run_lock("evaluate")
def evaluate(
    run_dir: str | os.PathLike[str],
    episodes: int = 100,
    deterministic: bool = True,
    seed: int | None = None,
    *,
    policy: str = MODEL,
    random_policy: bool = False,
) -> dict[str, Any]:
    """Evaluate the run's model (or another policy) and write its evaluation files.

    Args:
        run_dir: A run directory (``config.json``, and ``model.zip`` for the model).
        episodes: Number of evaluation episodes (≥ 1).
        deterministic: Greedy actions (``True``) or sampled from the model's policy.
        seed: Evaluation seed; default ``config.seed + 1_000_000``.
        policy: ``model``, ``random`` or a reference policy of the environment.
        random_policy: Same as ``policy="random"`` (kept for callers of the first API).

    Returns:
        The summary (also written to ``eval/summary.json``, or ``eval/<policy>/...``).

    Raises:
        ConfigError: A bad argument, a folder without a run's files, or a folder another
            process is writing (its ``run.lock``; the message names the holder's pid).
        OutputError: A file cannot be written, or a folder inside the run is a link.
    """
    from ltlsafe.rollout.actors import load_run_model, make_actor
    from ltlsafe.rollout.episodes import rollout, trajectory_width
    from ltlsafe.rollout.venv import build_venv, seed_everything
    from ltlsafe.rundir.trajectories import write_trajectories

    if episodes < 1:
        raise ConfigError(f"episodes: must be >= 1, got {episodes}")
    policy = "random" if random_policy else policy
    run = RunDir(run_dir, policy)
    config = load_run_config(run_dir)
    check_recorded_episodes("episodes", episodes, *trajectory_width(config), most=MAX_COPIES)
    check_copies("episodes", episodes, " (the episodes run at once, one copy each)")
    seed = config.seed + EVAL_SEED_OFFSET if seed is None else int(seed)
    seed_everything(seed)
    venv = build_venv(config, num_envs=episodes, seed=seed)
    if venv.lagrangian is not None:
        # The recorded ``reward`` is the Lagrangian's reward at the end, r − λ_final·c (what
        # PPO-Lagrangian trained on; SAC-Lag and TD3-Lag weigh their two critics by it).
        venv.lagrangian.value = _final_lambda(run, venv.lagrangian.value)
    model = None
    if policy == MODEL:
        hint = "; train it first or evaluate another policy (--policy random)"
        model = load_run_model(run, env=venv, hint=hint)
    actor = make_actor(config, venv, policy, seed=seed, deterministic=deterministic, model=model)
    sums = dict(config.profile.summary_metrics)
    frame, per_episode = rollout(venv, actor, episodes, sums=sums.values())
    name = run.root.name if policy == MODEL else policy
    greedy = bool(deterministic) if policy == MODEL else policy != "random"
    metadata = {
        "env_id": config.env_id,
        "env_options": config.env_options,
        "spec": config.resolved_spec,
        "policy": name,
        "deterministic": greedy,
        "seed": seed,
        "episodes": episodes,
        "ltlsafe_version": __version__,
        "mode": config.mode,
    }
    write_trajectories(frame, run.trajectories, metadata)
    summary = {
        "policy": name,
        "mode": config.mode,
        "env": config.env,
        "spec": config.resolved_spec,
        "episodes": episodes,
        "deterministic": greedy,
        "seed": seed,
        "metrics": summarize(per_episode, sums),
    }
    atomic.write_json(run.summary, summary)
    return summary


def summarize(
    per_episode: dict[str, np.ndarray], metrics: Mapping[str, str] | None = None
) -> dict[str, Any]:
    """The summary metrics of the per-episode arrays produced by :func:`rollout`.

    Args:
        per_episode: What :func:`rollout` returned.
        metrics: The environment's own metrics: name → summed column (profile
            ``summary_metrics``); a column that was not recorded is left out.
    """
    n = per_episode["reward"].size
    completed = per_episode["completed"] > 0
    summary: dict[str, Any] = {
        "episode_reward": describe_mean(per_episode["env_reward"]),
        "shaped_reward": describe_mean(per_episode["reward"]),
        "steps": describe_mean(per_episode["length"]),
        "steps_to_finish": (
            describe_mean(per_episode["length"][completed]) if completed.any() else None
        ),
        "violations_per_episode": describe_mean(per_episode["cost"]),
        "interventions_per_episode": describe_mean(per_episode["interventions"]),
        "shield_failures_per_episode": describe_mean(per_episode["failures"]),
        "completion_rate": describe_rate(int(completed.sum()), n),
        "violation_rate": describe_rate(int((per_episode["violated"] > 0).sum()), n),
    }
    if "final_verdict" in per_episode:
        # P(spec) on the evaluation sample: episodes whose trace satisfies the spec by the
        # monitor's end verdict; a cut episode with an open obligation counts as pending.
        final = per_episode["final_verdict"]
        summary["spec_satisfied_rate"] = describe_rate(int((final == Verdict.SATISFIED).sum()), n)
        summary["spec_pending_rate"] = describe_rate(int((final == Verdict.PENDING).sum()), n)
    for name, column in (metrics or {}).items():
        if column in per_episode:
            summary[name] = describe_mean(per_episode[column])
    return summary


def _final_lambda(run: RunDir, default: float) -> float:
    """λ at the end of training, from ``run.json`` (``default`` when absent)."""
    info = run.read_run_info()
    value = None if info is None else info.get("final_lambda")
    return default if value is None else float(value)


def write_baseline_config(config: TrainConfig, run_dir: str | os.PathLike[str]) -> Path:
    """Create a run directory holding only ``config.json`` (for baselines: ``random`` or a
    reference policy, evaluated with ``policy=``).

    A folder keeps the config its results were made with: one that holds a trained model
    (``model.zip``) is refused, so is one whose ``config.json`` differs (its evaluations
    were made with that one); a folder with this very config is left as it is.

    Raises:
        ConfigError: The config does not fit its environment, or the folder is refused
            (see above; the message names the folder and what to do instead).
    """
    out = Path(run_dir)
    config.check_environment()
    run = RunDir(out)
    wanted = json.loads(json.dumps(atomic.json_safe(config.to_dict())))
    with run.lock("evaluate"):
        if os.path.lexists(run.model):
            raise ConfigError(
                f"run: {str(out)!r} holds a trained model (model.zip), whose config.json "
                f"stays as it was trained; evaluate it without --config, or give a new "
                f"folder for the baseline"
            )
        if run.config.is_file():
            if run.read_config() != wanted:
                raise ConfigError(
                    f"run: {str(out)!r} already holds another config.json (its evaluations "
                    f"were made with it); give a new folder for this config, or evaluate "
                    f"without --config"
                )
            return out
        atomic.write_json(run.config, wanted)
    return out
