"""``rollout``: a row-independent actor is asked for the running copies only, same episodes."""

from __future__ import annotations

import numpy as np
import pandas as pd

from ltlsafe.rollout.episodes import rollout
from ltlsafe.rollout.venv import build_venv
from ltlsafe.train import TrainConfig


class RowWise:
    """Serving's scripted policy applied one row at a time (so each action depends on its own
    row alone); counts the rows asked."""

    def __init__(self, config: TrainConfig, independent: bool) -> None:
        self.policy = config.profile.make_policy("heuristic", config.env_options)
        self.rows_independent = independent
        self.rows = 0

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        self.rows += len(obs)
        return np.concatenate([np.asarray(self.policy(row[None])) for row in obs])


def _episodes(independent: bool) -> tuple[pd.DataFrame, dict[str, np.ndarray], int]:
    config = TrainConfig.from_dict({"env": "serving", "n_envs": 4, "batch_size": 64})
    venv = build_venv(config, num_envs=24, seed=3)
    actor = RowWise(config, independent)
    frame, per_episode = rollout(venv, actor, 24)
    return frame, per_episode, actor.rows


def test_asking_for_the_running_copies_only_changes_nothing_but_the_work() -> None:
    full, full_totals, full_rows = _episodes(independent=False)
    part, part_totals, part_rows = _episodes(independent=True)
    pd.testing.assert_frame_equal(full, part)
    for name, values in full_totals.items():
        np.testing.assert_array_equal(values, part_totals[name], err_msg=name)
    lengths = full_totals["length"]
    assert lengths.min() < lengths.max()  # episodes of different lengths, or nothing to save
    assert part_rows == int(lengths.sum())  # one row per recorded step
    assert full_rows == 24 * int(lengths.max())


def test_the_spec_verdict_at_the_end_gives_p_spec_satisfied_and_pending() -> None:
    from ltlsafe.logic.verdict import Verdict
    from ltlsafe.train.evaluate import summarize

    # A step limit the scripted policy often misses: some episodes are cut with G !collision
    # still open (pending), the others terminate and satisfy it.
    config = TrainConfig.from_dict(
        {"env": "serving", "env_options": {"max_steps": 25}, "n_envs": 4, "batch_size": 64}
    )
    venv = build_venv(config, num_envs=40, seed=5)
    frame, per_episode = rollout(venv, RowWise(config, independent=True), 40)
    last = frame.groupby("episode").tail(1).set_index("episode").sort_index()
    violated = per_episode["violated"] > 0
    terminated = last["terminated"].to_numpy()
    final = per_episode["final_verdict"]
    np.testing.assert_array_equal(final == Verdict.SATISFIED, terminated & ~violated)
    np.testing.assert_array_equal(final == Verdict.PENDING, ~terminated & ~violated)
    assert 0 < (final == Verdict.PENDING).sum() < 40  # both kinds occur
    summary = summarize(per_episode)
    assert summary["spec_satisfied_rate"]["successes"] == int((terminated & ~violated).sum())
    assert summary["spec_pending_rate"]["successes"] == int((~terminated & ~violated).sum())
