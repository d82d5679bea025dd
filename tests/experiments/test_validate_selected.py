"""``verify.validate_best``: only the run the report selects gets fresh-episode validation."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import yaml

from ltlsafe.experiments.reproduce import reproduce, validate_selected

GRID: dict[str, Any] = {
    "experiment": "nuclear",
    "base": {
        "env": "nuclear",
        "progress_bar": False,
        "tensorboard": False,
        "n_envs": 4,
        "n_steps": 64,
        "batch_size": 128,
        "n_epochs": 2,
    },
    "evaluate": {"episodes": 5},
    "verify": {
        "abstraction": "exact",
        "backends": ["builtin"],
        "induced": True,
        "validate_best": 300,
    },
    "grid": [{"product": {"total_timesteps": [512], "mode": ["penalty", "none"]}}],
}


def _json(path: Path) -> dict[str, Any]:
    data: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    return data


def test_only_the_selected_run_is_validated_and_a_rerun_keeps_it(tmp_path: Path) -> None:
    config = tmp_path / "grid.yaml"
    config.write_text(yaml.safe_dump(GRID))
    out = tmp_path / "sweep"
    result = reproduce("nuclear", out=out, config=config, workers=1, display=False, media=False)
    assert result.ok == 2
    best = _json(out / "best.json")["best"]["run_id"]
    validated = {
        run.name: _json(run / "verify.json").get("validation")
        for run in (out / "runs").iterdir()
        if (run / "verify.json").is_file()
    }
    assert set(validated) == {"penalty_ts512_s0", "none_ts512_s0"}
    assert [name for name, block in validated.items() if block] == [best]
    assert validated[best]["episodes"] == 300
    assert _json(out / "timing.json")["validated"] == best
    # The report shows the validated run's table.
    assert "validated on fresh episodes" in (out / "tables.md").read_text(encoding="utf-8")
    before = (out / "runs" / best / "verify.json").stat().st_mtime_ns
    assert validate_selected(out) == best  # already validated on 300 episodes: not redone
    assert (out / "runs" / best / "verify.json").stat().st_mtime_ns == before
