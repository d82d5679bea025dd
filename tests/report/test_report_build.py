"""The report on a small finished (fake) sweep: files, tables, PNGs, a self-contained HTML
that headless Chromium loads with every figure shown."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import pandas as pd
import pytest

from ltlsafe.experiments.grid import expand
from ltlsafe.experiments.sweep import run_sweep
from ltlsafe.report.html import build_report

FAKE = "ltlsafe.experiments.fake:fake_cell"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SERVING = {
    "experiment": "serving",
    "seeds": [0, 1],
    "evaluate": {"episodes": 12},
    "grid": [
        {
            "paired": {
                "total_timesteps": [40000, 60000, 80000],
                "learning_rate": [0.001, 0.0008, 0.0006],
            },
            "product": {"mode": ["none", "penalty", "lagrangian", "shield"]},
        }
    ],
    "select": {"safety_metric": "collisions", "threshold": 1.0},
}
NUCLEAR = {
    "experiment": "nuclear",
    "base": {"env": "nuclear"},
    "seeds": [0],
    "evaluate": {"episodes": 10},
    "grid": [
        {
            "product": {
                "total_timesteps": [20000, 60000, 100000],
                "learning_rate": [0.0004, 0.001],
                "mode": ["penalty", "none"],
            }
        }
    ],
    "select": {"safety_metric": "radiation", "threshold": 0.5},
}


@pytest.fixture(scope="module")
def serving_report(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Path]]:
    out = tmp_path_factory.mktemp("serving")
    run_sweep(expand(SERVING), out, cell_fn=FAKE, workers=2, display=False)
    (out / "runs" / "shield_ts80000_lr0.0006_s1" / "DONE").unlink()  # one incomplete run
    return out, build_report(out)


@pytest.fixture(scope="module")
def nuclear_report(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Path]]:
    out = tmp_path_factory.mktemp("nuclear")
    run_sweep(expand(NUCLEAR), out, cell_fn=FAKE, workers=2, display=False)
    return out, build_report(out, media=False)


def _tables(md: str) -> dict[str, list[str]]:
    """Table title → its data rows."""
    tables: dict[str, list[str]] = {}
    title = None
    for line in md.splitlines():
        if line.startswith("### "):
            title = line[4:]
            tables[title] = []
        elif (
            title
            and line.startswith("| ")
            and not line.startswith("| Timesteps")
            and not line.startswith("| Run ")
        ):
            tables[title].append(line)
    return tables


def test_every_file_exists(serving_report: tuple[Path, dict[str, Path]]) -> None:
    out, files = serving_report
    for name in ("results.csv", "tables.md", "report.html", "best.json", "claims.json"):
        assert (out / name).is_file(), name
    expected = {
        "environment.png",
        "episode.gif",
        "reward_episodes.png",
        "steps_collisions.png",
        "bubble.png",
        "heatmap_penalty.png",
        "heatmap_none.png",
        "learning_curves.png",
        "pareto.png",
    }
    assert expected <= {p.name for p in (out / "figures").iterdir()}
    assert all(path.is_file() for path in files.values())


def test_results_has_one_row_per_run(serving_report: tuple[Path, dict[str, Path]]) -> None:
    out, _ = serving_report
    df = pd.read_csv(out / "results.csv")
    assert len(df) == 24
    assert (df["status"] == "incomplete").sum() == 1
    for column in (
        "mode",
        "total_timesteps",
        "learning_rate",
        "seed",
        "reward_mean",
        "reward_ci_low",
        "dtmc_storm_collisions",
        "dtmc_states",
        "time_train_s",
    ):
        assert column in df.columns


def test_tables_have_one_row_per_config_and_paper_numbers(
    serving_report: tuple[Path, dict[str, Path]],
) -> None:
    out, _ = serving_report
    md = (out / "tables.md").read_text()
    tables = {k: v for k, v in _tables(md).items() if k != "Runs"}
    assert any(k.startswith("Table 1.") for k in tables) and any(
        k.startswith("Table 2.") for k in tables
    )
    assert any(k.startswith("Table 4.") for k in tables)
    for title, rows in tables.items():
        assert len(rows) == 3, title
    table1 = next(v for k, v in tables.items() if k.startswith("Table 1."))
    assert "112.1" in table1[0] and "160.2" in table1[0]  # the paper's 112.09 / 160.18 beside ours
    assert "Lagrangian" in md and "Shield" in md


def test_nuclear_tables_3_and_4(nuclear_report: tuple[Path, dict[str, Path]]) -> None:
    out, _ = nuclear_report
    tables = _tables((out / "tables.md").read_text())
    table3 = next(v for k, v in tables.items() if k.startswith("Table 3."))
    table4 = next(v for k, v in tables.items() if k.startswith("Table 4."))
    assert len(table3) == len(table4) == 6
    assert "48.51" in table3[-1] and "50.67" in table4[-1]  # paper's (100k, 0.001) row
    claims = json.loads((out / "claims.json").read_text())
    assert {c["status"] for c in claims} <= {"reproduced", "contradicted", "inconclusive"}
    for c in claims:
        assert {"test", "statistic", "p_value", "effect", "effect_ci", "indicative"} <= set(c)
    assert any("Battery" in c["claim"] for c in claims)


def test_images_are_valid_png(serving_report: tuple[Path, dict[str, Path]]) -> None:
    from PIL import Image

    out, _ = serving_report
    pngs = sorted((out / "figures").glob("*.png"))
    assert len(pngs) >= 8
    for path in pngs:
        assert path.read_bytes()[:8] == PNG_MAGIC, path.name
        with Image.open(path) as image:
            image.verify()
            assert image.size[0] > 100 and image.size[1] > 100


def test_html_is_self_contained(serving_report: tuple[Path, dict[str, Path]]) -> None:
    out, _ = serving_report
    page = (out / "report.html").read_text()
    refs = re.findall(r"""(?:src|href)\s*=\s*['"]([^'"]+)['"]""", page)
    assert refs, "the report embeds no image"
    for ref in refs:
        assert ref.startswith("data:image/") or ref.startswith("#"), ref
    assert page.count("<img") == len(list((out / "figures").iterdir()))
    assert page.count("<figcaption>") == page.count("<img")
    assert "Model selection" in page and "Pareto" in page and "claims" in page


def test_best_json_names_a_pareto_run(serving_report: tuple[Path, dict[str, Path]]) -> None:
    out, _ = serving_report
    best = json.loads((out / "best.json").read_text())
    assert best["best"]["run_id"] in {p["run_id"] for p in best["pareto_front"]}
    assert best["safety_metric"] == "collisions" and best["rule"]


def test_chromium_loads_every_figure(serving_report: tuple[Path, dict[str, Path]]) -> None:
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("chromium is not installed")
    out, _ = serving_report
    page = (out / "report.html").read_text()
    probe = (
        "<script>window.addEventListener('load',()=>{const i=[...document.images];"
        "document.title='IMAGES '+i.filter(x=>x.complete&&x.naturalWidth>0).length+' OF '+i.length;});</script>"
    )
    probe_path = out / "probe.html"
    probe_path.write_text(page.replace("</body>", probe + "</body>"))
    profile = tempfile.mkdtemp()
    try:
        result = subprocess.run(
            [
                chromium,
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-quic",
                "--no-first-run",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                f"--user-data-dir={profile}",
                "--virtual-time-budget=10000",
                "--dump-dom",
                probe_path.as_uri(),
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        shutil.rmtree(profile, ignore_errors=True)
    match = re.search(r"<title>IMAGES (\d+) OF (\d+)</title>", result.stdout)
    assert match, result.stdout[:500] + result.stderr[-500:]
    shown, total = int(match.group(1)), int(match.group(2))
    assert total == page.count("<img") and shown == total


def test_report_refuses_a_folder_that_is_not_a_sweep(tmp_path: Path) -> None:
    from ltlsafe.errors import ConfigError

    with pytest.raises(ConfigError, match="not a sweep directory"):
        build_report(tmp_path)
    assert not (tmp_path / "report.html").exists()
