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

import os
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ltlsafe import __version__, atomic
from ltlsafe.errors import ConfigError
from ltlsafe.logic.monitor import Verdict
from ltlsafe.rundir import MODEL, RunDir
from ltlsafe.stats import describe_mean, describe_rate
from ltlsafe.train.config import TrainConfig, make_core
from ltlsafe.train.limits import (
    BOOKKEEPING_COLUMNS,
    MAX_COPIES,
    check_copies,
    check_recorded_episodes,
)

if TYPE_CHECKING:
    import pandas as pd

#: Offset of the default evaluation seed from the training seed.
EVAL_SEED_OFFSET = 1_000_000
#: Guard against environments without a step limit.
MAX_EVAL_STEPS = 100_000


def load_config(run_dir: str | os.PathLike[str]) -> TrainConfig:
    """The :class:`TrainConfig` saved in ``run_dir/config.json``."""
    return TrainConfig.from_dict(RunDir(run_dir).read_config())


def trajectory_width(config: Any) -> tuple[int, int]:
    """``(step limit, columns per row)`` of ``config``'s trajectories, from one copy."""
    from ltlsafe.train.vec_env import sub_action_counts

    core = make_core(config, num_envs=1)
    try:
        obs = int(getattr(core.single_observation_space, "shape", (1,))[0] or 1)
        actions = len(sub_action_counts(core.single_action_space))
        labels = len(getattr(core, "label_names", ()))
        extras = len(getattr(core, "extra_names", ()))
    finally:
        if callable(getattr(core, "close", None)):
            core.close()
    return int(config.horizon), obs + actions + labels + extras + BOOKKEEPING_COLUMNS


class RandomPolicy:
    """Uniformly random sub-actions, seeded: the floor every learner must beat.

    Args:
        nvec: Sub-action counts, e.g. ``[8, 8, 8]``.
        seed: Seed of the generator.
    """

    def __init__(self, nvec: Iterable[int], seed: int | None = 0) -> None:
        self.nvec = np.asarray(list(nvec), dtype=np.int64)
        self.rng = np.random.default_rng(seed)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions ``(N, len(nvec))`` for ``N = len(obs)``."""
        return self.rng.integers(0, self.nvec, size=(len(obs), len(self.nvec)))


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
    """
    from ltlsafe.rundir.trajectories import write_trajectories
    from ltlsafe.train.run import build_venv, seed_everything

    if episodes < 1:
        raise ConfigError(f"episodes: must be >= 1, got {episodes}")
    policy = "random" if random_policy else policy
    run = RunDir(run_dir, policy)
    config = load_config(run_dir)
    check_recorded_episodes("episodes", episodes, *trajectory_width(config), most=MAX_COPIES)
    check_copies("episodes", episodes, " (the episodes run at once, one copy each)")
    seed = config.seed + EVAL_SEED_OFFSET if seed is None else int(seed)
    seed_everything(seed)
    venv = build_venv(config, num_envs=episodes, seed=seed)
    if venv.lagrangian is not None:
        # The recorded ``reward`` is what the agent was trained on at the end: r − λ_final·c.
        venv.lagrangian.value = _final_lambda(run, venv.lagrangian.value)
    actor = _actor(run, config, venv, deterministic, seed)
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


def _actor(
    run: RunDir, config: TrainConfig, venv: Any, deterministic: bool, seed: int
) -> Callable[[np.ndarray], np.ndarray]:
    """``obs -> actions`` of the policy ``run.policy`` names."""
    if run.policy == "random":
        return RandomPolicy(venv.nvec, seed)
    if run.policy != MODEL:
        reference: Callable[[np.ndarray], np.ndarray] = config.profile.make_policy(
            run.policy, config.env_options
        )
        return reference
    from ltlsafe.train.model_io import load_model

    if not run.model.is_file():
        raise ConfigError(
            f"run: {str(run.root)!r} has no model.zip; train it first or evaluate another "
            "policy (--policy random)"
        )
    model = load_model(run.model, env=venv)  # one-line errors for a damaged or foreign file
    if config.mode == "shield" and config.shield_tiebreak == "policy":
        venv.set_policy(model.policy)

    return ModelActor(model, deterministic)


class ModelActor:
    """A trained model's ``obs -> actions`` (SB3 ``predict``), one row per copy.

    Each row's action depends on that row's observation only, so :func:`rollout` asks for
    the copies still running and no more: a batch of fresh episodes whose longest one runs
    to the horizon then costs one forward pass over the stragglers per step, not over all.

    Args:
        model: An SB3 model (``predict``).
        deterministic: Greedy actions (else sampled).
    """

    rows_independent = True

    def __init__(self, model: Any, deterministic: bool) -> None:
        self.model = model
        self.deterministic = bool(deterministic)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        actions, _ = self.model.predict(obs, deterministic=self.deterministic)
        return np.asarray(actions)


def rollout(
    venv: Any,
    actor: Callable[[np.ndarray], np.ndarray],
    episodes: int,
    *,
    sums: Iterable[str] = (),
) -> tuple[pd.DataFrame, dict[str, np.ndarray]]:
    """Run one episode per copy of ``venv``; returns the step rows and per-episode arrays.

    Args:
        venv: A :class:`~ltlsafe.train.vec_env.ConstrainedVecEnv` with one copy per episode.
        actor: ``obs (N, d) -> actions (N, m)`` (the observations the learner sees).
        episodes: The number of copies.
        sums: Trajectory columns (``label:<name>`` or an extra) whose per-episode sum is
            returned too (the profile's summary metrics).

    Returns:
        The rows (the trajectory schema, episode-major) and per-episode arrays: ``reward``,
        ``env_reward``, ``length``, ``cost``, ``interventions``, ``failures``,
        ``completed``, ``violated``, ``final_verdict`` (the monitor's end verdict, a
        :class:`~ltlsafe.logic.verdict.Verdict` value) and each of ``sums``.
    """
    import pandas as pd

    n = venv.num_envs
    obs = venv.reset()
    active = np.ones(n, dtype=bool)
    t = np.zeros(n, dtype=np.int64)
    chunks: list[dict[str, np.ndarray]] = []
    per_episode = {name: np.zeros(n) for name in (*_TOTALS.values(), "completed", "violated")}
    # The monitor's end-of-episode verdict (LTLf acceptance when the episode terminated,
    # the online verdict when it was cut), PENDING until the episode ends.
    per_episode["final_verdict"] = np.full(n, float(Verdict.PENDING))
    summed = {column: np.zeros(n) for column in sums}
    by_row = bool(getattr(actor, "rows_independent", False))
    actions: np.ndarray | None = None
    for _ in range(MAX_EVAL_STEPS):
        if not active.any():
            break
        raw = venv.raw_obs.copy()
        if actions is None or not by_row or active.all():
            actions = np.asarray(actor(obs))
        else:
            # Finished copies repeat their last action; their steps are not recorded.
            actions = actions.copy()
            actions[active] = actor(obs[active])
        obs, _, _, _ = venv.step(actions)
        record = venv.record
        idx = np.flatnonzero(active)
        row = _step_rows(raw, record, idx, t)
        chunks.append(row)
        for column, total in summed.items():
            if column in row:
                total[idx] += row[column]
        per_episode["violated"][idx] += row["verdict"] == Verdict.VIOLATED
        ended = np.isin(record.episodes["index"], idx)
        for field, name in _TOTALS.items():
            per_episode[name][record.episodes["index"][ended]] = record.episodes[field][ended]
        done = record.done & active
        per_episode["completed"][done] = record.terminated[done]
        if record.final_verdict is not None:
            per_episode["final_verdict"][done] = np.asarray(record.final_verdict)[done]
        t[idx] += 1
        active &= ~done
    columns = {k: np.concatenate([c[k] for c in chunks]) for k in chunks[0]}
    # Episode-major order, applied to the columns before the frame is built (a frame's
    # ``iloc`` reorder copies every block again: ≈ 40 % of a 10,000-episode validation).
    order = np.lexsort((columns["t"], columns["episode"]))
    frame = pd.DataFrame({k: v[order] for k, v in columns.items()})
    per_episode["violated"] = (per_episode["violated"] > 0).astype(np.float64)
    per_episode.update(summed)
    return frame, per_episode


#: The layer's episode totals (``StepRecord.episodes``) → per-episode array names.
_TOTALS = {
    "return": "reward",
    "env_return": "env_reward",
    "length": "length",
    "cost": "cost",
    "interventions": "interventions",
    "shield_failures": "failures",
}


def _step_rows(
    raw: np.ndarray, record: Any, idx: np.ndarray, t: np.ndarray
) -> dict[str, np.ndarray]:
    """The trajectory rows of one step for the copies ``idx`` (schema column order)."""
    row: dict[str, np.ndarray] = {"episode": idx.astype(np.int32), "t": t[idx].astype(np.int32)}
    for j in range(raw.shape[1]):
        row[f"obs_{j}"] = raw[idx, j]
    executed = np.asarray(record.actions).reshape(raw.shape[0], -1)
    for j in range(executed.shape[1]):
        row[f"action_{j}"] = executed[idx, j].astype(np.int16)
    row["reward"] = np.asarray(record.reward, np.float64)[idx]
    row["env_reward"] = np.asarray(record.env_reward, np.float64)[idx]
    row["cost"] = np.asarray(record.cost, np.float32)[idx]
    row["verdict"] = np.asarray(record.verdict, np.int8)[idx]
    state = np.asarray(record.monitor_state)
    for j in range(state.shape[1]):
        row[f"monitor_{j}"] = state[idx, j].astype(np.int32)
    row["terminated"] = record.terminated[idx]
    row["truncated"] = record.truncated[idx]
    row["intervened"] = np.asarray(record.intervened, bool)[idx]
    for name, values in record.labels.items():
        arr = np.asarray(values)
        row[f"label:{name}"] = arr[idx] if arr.dtype == bool else arr[idx].astype(np.float64)
    for name, values in record.extras.items():
        row[name] = np.asarray(values, np.float64)[idx]
    return row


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
    """Create a run directory holding only ``config.json`` (for random-policy baselines)."""
    out = Path(run_dir)
    out.mkdir(parents=True, exist_ok=True)
    config.check_environment()
    atomic.write_json(RunDir(out).config, config.to_dict())
    return out
