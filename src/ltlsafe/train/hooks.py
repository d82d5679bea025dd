"""Where training reaches into Stable-Baselines3, through public API (acting:
:mod:`ltlsafe.rollout.sb3_hooks`).

* :class:`ConstraintCallback` — a ``BaseCallback`` that, once per rollout, updates λ (mode
  ``lagrangian``) *before* the PPO update that uses it, re-shapes that rollout's rewards with
  the new λ and recomputes its advantages with the buffer's own
  ``compute_returns_and_advantage``, and writes one row of ``progress.csv``.

  With a cost-critic learner (SAC, TD3: the VecEnv's ``separate_cost``) nothing is
  re-shaped: at the end of each rollout (every ``train_freq`` steps, before the gradient
  steps that follow it) in which at least one episode finished since the last dual step, λ
  takes one step on those episodes' mean cost, and the learner's ``lagrangian_lambda`` is
  set to it. No step is taken before the learner's ``learning_starts``: the warm-up's
  random actions say nothing about the policy's cost (their episodes are skipped).

The SB3 behaviour it relies on is pinned by a test (``tests/train/test_hooks.py``): the
advantages after re-shaping equal a fresh GAE computation on the re-shaped rewards.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from ltlsafe import atomic
from ltlsafe.rundir import progress_csv


class ConstraintCallback(BaseCallback):
    """λ updates before each update that uses λ, and ``progress.csv`` rows, once per rollout.

    Args:
        venv: The training env (:class:`~ltlsafe.rollout.vec_env.ConstrainedVecEnv`).
        progress_path: Where ``progress.csv`` goes (rewritten atomically each rollout).
        row_every: Write a row only once this many timesteps passed since the last one
            (0 = every rollout; off-policy learners end a rollout every few steps).
    """

    def __init__(self, venv: Any, progress_path: str | Path | None, *, row_every: int = 0) -> None:
        super().__init__(verbose=0)
        self.row_every = int(row_every)
        self.venv = venv
        self.progress_path = Path(progress_path) if progress_path is not None else None
        self.rows: list[dict[str, float]] = []
        self._costs: list[np.ndarray] = []
        self._start = time.perf_counter()
        self._last_time = self._start
        self._last_steps = 0
        self._interventions_seen = 0
        self._failures_seen = 0
        #: λ after each dual step (on-policy: after each rollout, changed or not).
        self.lambda_history: list[float] = []
        #: The off-policy Lagrangian: λ enters a cost-critic learner's actor loss.
        self._critic_form = venv.lagrangian is not None and bool(
            getattr(venv, "separate_cost", False)
        )
        #: Of ``venv.finished``, the episodes the off-policy dual step has already seen.
        self._dual_seen = 0

    def _on_training_start(self) -> None:
        if self._critic_form:
            self.model.lagrangian_lambda = self.venv.lagrangian.value  # type: ignore[attr-defined]

    def _on_rollout_start(self) -> None:
        self._costs = []

    def _on_step(self) -> bool:
        if self.venv.lagrangian is not None and not self._critic_form:
            self._costs.append(self.venv.record.cost.copy())
        return True

    def _on_rollout_end(self) -> None:
        if self._critic_form:
            self._dual_step_off_policy()
        if self.row_every and self.num_timesteps - self._last_steps < self.row_every:
            return  # the episodes wait in the venv for the next row
        episodes = self.venv.drain_episodes()
        self._dual_seen = 0
        lam = float("nan")
        if self._critic_form:
            lam = self.venv.lagrangian.value
        elif self.venv.lagrangian is not None:
            old = self.venv.lagrangian.value
            if episodes:
                self.venv.lagrangian.update(float(np.mean([e["cost"] for e in episodes])))
            lam = self.venv.lagrangian.value
            if lam != old and self._costs:
                self._reshape_rollout(old, lam)
            self.lambda_history.append(lam)
        self._write_row(episodes, lam)

    def _on_training_end(self) -> None:
        if self.row_every and self.num_timesteps > self._last_steps:
            lam = self.venv.lagrangian.value if self._critic_form else float("nan")
            self._write_row(self.venv.drain_episodes(), lam)  # the steps since

    def _dual_step_off_policy(self) -> None:
        """One dual step on the episodes finished since the last, once learning has started."""
        lagrangian = self.venv.lagrangian
        new = self.venv.finished[self._dual_seen :]
        self._dual_seen = len(self.venv.finished)
        if not new or self.num_timesteps <= self.model.learning_starts:  # type: ignore[attr-defined]
            return
        lagrangian.update(float(np.mean([e["cost"] for e in new])))
        self.model.lagrangian_lambda = lagrangian.value  # type: ignore[attr-defined]
        self.lambda_history.append(lagrangian.value)

    def _reshape_rollout(self, old: float, new: float) -> None:
        """Re-shape the collected rewards with the new λ and recompute GAE before the update.

        SB3 calls ``on_rollout_end`` after its own ``compute_returns_and_advantage``, with the
        last step's ``values`` and ``dones`` among the callback's locals; calling it again on
        the changed rewards gives the advantages the update must use.
        """
        buffer = self.model.rollout_buffer  # type: ignore[attr-defined]
        costs = np.stack(self._costs)[: buffer.rewards.shape[0]]
        # rewards hold r − λ_old·c (+ γ·V on truncation); shifting by (λ_old − λ_new)·c keeps
        # SB3's timeout bootstrap term intact.
        buffer.rewards[: costs.shape[0]] += (old - new) * costs
        buffer.compute_returns_and_advantage(
            last_values=self.locals["values"], dones=self.locals["dones"]
        )

    def _write_row(self, episodes: Sequence[dict[str, float]], lam: float) -> None:
        now = time.perf_counter()
        steps = int(self.num_timesteps)
        rate = (steps - self._last_steps) / max(now - self._last_time, 1e-9)
        self._last_time, self._last_steps = now, steps

        def mean(key: str) -> float:
            return float(np.mean([e[key] for e in episodes])) if episodes else float("nan")

        layer = self.venv.layer
        inter = layer.total_interventions - self._interventions_seen
        fails = layer.total_failures - self._failures_seen
        self._interventions_seen = layer.total_interventions
        self._failures_seen = layer.total_failures
        row = {
            "timesteps": steps,
            "episodes": len(episodes),
            "ep_reward_mean": mean("r"),
            "ep_shaped_reward_mean": mean("shaped_r"),
            "ep_length_mean": mean("l"),
            "ep_cost_mean": mean("cost"),
            "ep_violation_rate": mean("violated"),
            "lambda": lam,
            "interventions": inter,
            "shield_failures": fails,
            "steps_per_s": rate,
            "time_s": now - self._start,
        }
        self.rows.append(row)
        for key in (
            "ep_cost_mean",
            "ep_violation_rate",
            "lambda",
            "interventions",
            "shield_failures",
        ):
            self.logger.record(f"constraint/{key}", row[key])
        if self.progress_path is not None:
            self.progress_path.parent.mkdir(parents=True, exist_ok=True)
            atomic.write_text(self.progress_path, progress_csv(self.rows))
