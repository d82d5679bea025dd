"""Running episodes: one episode per copy of a batched environment, recorded as trajectories.

:func:`rollout` steps every copy until its episode ends and returns the rows of the
trajectory schema (:mod:`ltlsafe.rundir.trajectories`) with per-episode totals. Evaluation
(``ltlsafe evaluate``) and the verifier's fresh episodes (``--validate``, ``--smc``) both run
through it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any

import gymnasium
import numpy as np

from ltlsafe.logic.monitor import Verdict

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["MAX_EPISODE_STEPS", "rollout", "trajectory_width"]

#: Guard against environments without a step limit.
MAX_EPISODE_STEPS = 100_000


def rollout(
    venv: Any,
    actor: Callable[[np.ndarray], np.ndarray],
    episodes: int,
    *,
    sums: Iterable[str] = (),
) -> tuple[pd.DataFrame, dict[str, np.ndarray]]:
    """Run one episode per copy of ``venv``; returns the step rows and per-episode arrays.

    Args:
        venv: A :class:`~ltlsafe.rollout.vec_env.ConstrainedVecEnv` with one copy per episode.
        actor: ``obs (N, d) -> actions (N, m)`` (the observations the learner sees). One
            with a true ``rows_independent`` is asked for the copies still running only, and
            one with a true ``takes_rows`` also gets their indices (``rows=``).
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
    takes_rows = bool(getattr(actor, "takes_rows", False))
    actions: np.ndarray | None = None
    for _ in range(MAX_EPISODE_STEPS):
        if not active.any():
            break
        raw = venv.raw_obs.copy()
        if actions is None or not by_row or active.all():
            actions = np.asarray(actor(obs))
        else:
            # Finished copies repeat their last action; their steps are not recorded.
            actions = actions.copy()
            if takes_rows:  # it computes per-copy state (a mask) for these copies only
                by_rows: Any = actor
                actions[active] = by_rows(obs[active], rows=np.flatnonzero(active))
            else:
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
    kind = np.float32 if executed.dtype.kind == "f" else np.int16  # Box: float32 columns
    for j in range(executed.shape[1]):
        row[f"action_{j}"] = executed[idx, j].astype(kind)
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


def trajectory_width(config: Any) -> tuple[int, int]:
    """``(step limit, columns per row)`` of ``config``'s trajectories, from one copy."""
    from ltlsafe.config import make_core
    from ltlsafe.limits import BOOKKEEPING_COLUMNS
    from ltlsafe.rollout.vec_env import sub_action_counts

    core = make_core(config, num_envs=1)
    try:
        obs = int(getattr(core.single_observation_space, "shape", (1,))[0] or 1)
        space = core.single_action_space
        # A Box action is stored as one float column per entry; a discrete one per sub-action.
        actions = (
            int(np.prod(space.shape))
            if isinstance(space, gymnasium.spaces.Box)
            else len(sub_action_counts(space))
        )
        labels = len(getattr(core, "label_names", ()))
        extras = len(getattr(core, "extra_names", ()))
    finally:
        if callable(getattr(core, "close", None)):
            core.close()
    return int(config.horizon), obs + actions + labels + extras + BOOKKEEPING_COLUMNS
