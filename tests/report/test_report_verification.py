"""The report's verification tables from real ``verify.json`` files (small real runs)."""

from __future__ import annotations

import shutil

import pandas as pd
import pytest

from ltlsafe.atomic import write_json
from ltlsafe.report.html import render_html
from ltlsafe.report.verification import (
    beside_table,
    chain_note,
    exact_table,
    validation_table,
    verification_tables,
)
from ltlsafe.rundir import RunDir, read_json_object
from ltlsafe.verify.pipeline import verify_run


def _verified(baseline_runs, tmp_path, env, options, **kwargs):
    config = {"env": env, "env_options": options}
    run = baseline_runs(tmp_path / env, config, episodes=40, seed=3)
    verify_run(run, backends=("builtin",), intervals=False, policy="random", **kwargs)
    return read_json_object(RunDir(run, "random").verify)


@pytest.fixture(scope="module")
def nuclear(baseline_runs, tmp_path_factory):
    options = {"visit_target": 1, "room4_limit": 1, "max_steps": 100}
    where = tmp_path_factory.mktemp("n")
    return _verified(baseline_runs, where, "nuclear", options, induced=True, validate=400)


@pytest.fixture(scope="module")
def serving(baseline_runs, tmp_path_factory):
    where = tmp_path_factory.mktemp("s")
    return _verified(baseline_runs, where, "serving", {"max_steps": 30}, validate=100)


def test_exact_table_puts_three_answers_per_property(nuclear):
    table = exact_table(nuclear)
    assert table is not None and "400 episodes" in " ".join(table.header)
    rows = {r[0]: r for r in table.rows}
    assert {"steps_k", "exceed", "done_within_k"} <= set(rows)
    steps = nuclear["results"]["steps_k"]
    exact = steps["induced"]["builtin"]
    assert rows["steps_k"][1] == f"{exact:.6g}"
    assert rows["steps_k"][2] == f"{steps['trajectory']['builtin']:.6g}"
    observed = nuclear["validation"]["observed"]["steps_k"]
    assert rows["steps_k"][6] == ("yes" if observed["low"] <= exact <= observed["high"] else "no")


def test_validation_table_and_the_sample_restating_note(serving):
    table = validation_table(serving)
    assert table is not None
    names = [r[0] for r in table.rows]
    assert names[0] == "observed (fresh MC)" and "exact" in names and "cells5" in names[-1]
    best = serving["validation"]["best"]
    assert any(n == f"{best} (best)" for n in names)
    note = chain_note("r", serving)
    assert "restates the sample" in note and best in note
    beside = beside_table(serving)
    assert beside is not None and beside.header[2] == f"DTMC ({best})"
    assert exact_table(serving) is None  # no induced chain


def test_verification_section_in_the_page(tmp_path, serving, nuclear):
    root = tmp_path / "sweep"
    for name, data in (("a", serving), ("b", nuclear)):
        (root / "runs" / name).mkdir(parents=True)
        write_json(root / "runs" / name / "verify.json", data)
    note, tables = verification_tables(root, {"best": {"run_id": "b"}})
    assert [t.key for t in tables] == ["beside", "validation", "exact"]
    assert note.startswith("Run b:")
    page = render_html(
        "nuclear", {}, pd.DataFrame(), [], [], [], {}, root, verification=(note, tables)
    )
    assert "id='verification'" in page and "Exact induced DTMC vs the paper" in page
    shutil.rmtree(root / "runs" / "b")
    note, tables = verification_tables(root, {"best": {"run_id": "b"}})  # falls back to a
    assert note.startswith("Run a:") and [t.key for t in tables] == ["beside", "validation"]


def test_the_note_names_the_papers_mapping_when_another_abstraction_is_used(serving):
    data = {**serving, "trajectory": {**serving["trajectory"]}}
    data["trajectory"]["dtmc"] = {**serving["trajectory"]["dtmc"], "restates_sample": False}
    note = chain_note("r", data)
    assert "The paper's mapping (exact) would give" in note and "restates the sample" in note
