"""``train(..., checkpoints=...)``: a shorter budget written on the way is the run of that budget.

With a constant learning rate and clip range, the model after the update that follows the
rollout first reaching B timesteps is the model a run with ``total_timesteps=B`` saves; the
checkpoint's four files must be the ones that run writes (timings aside).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import pytest
import torch

from helpers.model_files import model_parts
from ltlsafe.errors import ConfigError
from ltlsafe.train import TrainConfig
from ltlsafe.train.run import Checkpoint, train

BASE = {
    "env": "nuclear",
    "mode": "lagrangian",  # λ moves every rollout: run.json's λ and history are checked too
    "n_envs": 4,
    "n_steps": 32,
    "batch_size": 64,
    "n_epochs": 2,
    "seed": 5,
    "progress_bar": False,
    "tensorboard": False,
}
#: Columns of progress.csv that are wall-clock measurements.
TIMING = {"steps_per_s", "time_s"}


def _config(total: int, **changes: Any) -> TrainConfig:
    return TrainConfig.from_dict({**BASE, "total_timesteps": total, **changes})


def assert_same_run(chained: Path, plain: Path) -> None:
    """The files of two runs agree in everything but wall-clock times."""
    data, policy, optimizer = model_parts(chained)
    data_p, policy_p, optimizer_p = model_parts(plain)
    assert data == data_p
    assert policy.keys() == policy_p.keys()
    assert all(torch.equal(policy[k], policy_p[k]) for k in policy)
    for group, group_p in zip(optimizer["state"].values(), optimizer_p["state"].values()):
        assert all(torch.equal(group[k], group_p[k]) for k in group)
    assert optimizer["param_groups"] == optimizer_p["param_groups"]
    for name in ("config.json", "run.json"):
        a, b = (json.loads((run / name).read_text()) for run in (chained, plain))
        for key in ("seconds", "steps_per_second"):
            a.pop(key, None), b.pop(key, None)
        assert a == b, name

    def rows(run: Path) -> list[dict[str, str]]:
        with open(run / "progress.csv", newline="") as fh:
            return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(fh)]

    assert rows(chained) == rows(plain)


def test_a_checkpoint_is_the_run_of_its_budget(tmp_path: Path) -> None:
    # 128 samples a rollout: 384 is reached by the 3rd rollout, 600 by the 5th (640), and
    # 1000 by the last (1024), which learn() ends with: that one is written at the end.
    budgets = (384, 600, 1000)
    points = [Checkpoint(_config(b), tmp_path / f"ts{b}") for b in budgets]
    result = train(_config(1024), tmp_path / "ts1024", checkpoints=points[::-1])
    assert [r.run_dir for r in result.checkpoints] == [p.run_dir for p in points[::-1]]
    for budget, point in zip(budgets, points):
        train(_config(budget), tmp_path / f"plain{budget}")
        assert_same_run(point.run_dir, tmp_path / f"plain{budget}")
        info = json.loads((point.run_dir / "run.json").read_text())
        assert info["timesteps"] == -(-budget // 128) * 128
        assert 0 < info["seconds"] <= result.seconds
    train(_config(1024), tmp_path / "plain1024")
    assert_same_run(tmp_path / "ts1024", tmp_path / "plain1024")


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"learning_rate": 1e-3}, r"differs in \['learning_rate'\]"),
        ({"total_timesteps": 2048}, "exceeds the run's 1024"),
    ],
)
def test_checkpoints_of_another_run_are_refused(
    tmp_path: Path, changes: dict[str, Any], message: str
) -> None:
    point = Checkpoint(_config(512).replace(**changes), tmp_path / "short")
    with pytest.raises(ConfigError, match=message):
        train(_config(1024), tmp_path / "long", checkpoints=[point])
    assert not (tmp_path / "long").exists() and not (tmp_path / "short").exists()


def test_two_checkpoints_in_one_folder_are_refused(tmp_path: Path) -> None:
    points = [Checkpoint(_config(256), tmp_path / "a"), Checkpoint(_config(512), tmp_path / "a")]
    with pytest.raises(ConfigError, match="share a run directory"):
        train(_config(1024), tmp_path / "long", checkpoints=points)
    with pytest.raises(ConfigError, match="share a run directory"):
        train(_config(1024), tmp_path / "a", checkpoints=points[:1])
