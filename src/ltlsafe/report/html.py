"""``ltlsafe report DIR``: results.csv, tables.md, figures/, report.html and best.json.

The HTML file is self-contained: styles inline, every image embedded as a base64 ``data:``
URI, no script and no external reference, so it opens from disk (or as an e-mail
attachment) with no server. Sections: summary, the paper's claims checked against our data,
the tables, verification (does the DTMC predict? see report.verification), the figures (two
sentences each), model selection, runs.
"""

from __future__ import annotations

import base64
import datetime as _dt
import functools
import json
import os
from pathlib import Path
from typing import Any

import jinja2
import pandas as pd

from ltlsafe.atomic import write_json, write_text
from ltlsafe.errors import ConfigError, LtlsafeError
from ltlsafe.report.claims import FULL_SEEDS, STATUSES, Claim, check_claims, claims_table
from ltlsafe.report.figures import Figure, build_figures, safety_quantity
from ltlsafe.report.generic import is_paper, mode_claims, outcome_table
from ltlsafe.report.published import published_table
from ltlsafe.report.results import collect, damaged_files, mixed_sweeps, write_results_csv
from ltlsafe.report.select import SelectionRule, candidates, select_best
from ltlsafe.report.tables import Table, build_tables, fmt, runs_table, tables_markdown
from ltlsafe.report.verification import verification_tables
from ltlsafe.rundir import read_json_object
from ltlsafe.rundir.lock import sweep_lock

#: The page's template (Jinja2, autoescaped) and its inline style sheet.
TEMPLATE = "report.html.j2"


def _references(root: Path) -> dict[str, Any] | None:
    """The sweep's ``references.json`` (reference policies), when it has one."""
    path = root / "references.json"
    if not path.is_file():
        return None
    try:
        return read_json_object(path)
    except LtlsafeError:
        return None  # a damaged file costs the reference rows, not the report


def build_report(
    sweep_dir: str | os.PathLike[str],
    *,
    media: bool = True,
    select: dict[str, Any] | None = None,
    allow_mixed: bool = False,
) -> dict[str, Path]:
    """Write every report file of a sweep directory; returns them by name.

    The report holds the directory's ``sweep.lock`` while it writes (a running sweep, or
    another report, refuses it), and writes only real folders inside it (a linked
    ``figures/`` is refused).

    Args:
        sweep_dir: The sweep directory (holds ``runs/`` and ``sweep.json``).
        media: Draw the environment picture and the episode GIF (needs the environments).
        select: Selection settings overriding the sweep file's ``select`` section (keys
            ``safety_metric``, ``threshold``, ``reward_metric``, ``min_completion``).
        allow_mixed: Report runs that come from different sweep files together
            (:func:`~ltlsafe.report.results.mixed_sweeps`) instead of refusing them.

    Raises:
        ConfigError: ``sweep_dir`` has no ``runs/`` folder, a run's ``cell.json`` or
            ``result.json`` is damaged (named; a resume redoes the run), its runs come
            from different sweep files (without ``allow_mixed``), a selection setting is
            out of range, or a sweep is writing the directory.
        OutputError: A file cannot be written, or a folder inside is a link.
    """
    root = Path(sweep_dir)
    if not (root / "runs").is_dir():
        raise ConfigError(
            f"{str(root)!r} is not a sweep directory (it has no runs/ folder); "
            f"give the --out of `ltlsafe sweep` or `ltlsafe reproduce`"
        )
    with sweep_lock(root, role="report"):
        return _build_report(root, media, select, allow_mixed)


def _build_report(
    root: Path, media: bool, select: dict[str, Any] | None, allow_mixed: bool
) -> dict[str, Path]:
    """:func:`build_report` with the sweep directory's lock held."""
    damaged = damaged_files(root)
    if damaged:
        more = f" (and {len(damaged) - 1} more)" if len(damaged) > 1 else ""
        raise ConfigError(
            f"{damaged[0]}{more}; run the sweep again with --resume to redo the run, then "
            f"build the report"
        )
    mixed = None if allow_mixed else mixed_sweeps(root)
    if mixed:
        raise ConfigError(
            f"{str(root)!r} mixes the runs of different sweep files: {mixed}; give each "
            f"sweep its own --out, or pass --allow-mixed to `ltlsafe report` to report them "
            f"together"
        )
    results_path = write_results_csv(root)
    df = collect(root)
    meta = _sweep_meta(root)
    experiment = str(meta.get("experiment") or (df["experiment"].iloc[0] if len(df) else "sweep"))
    rule, best = choose_best(root, df, select)
    selection = candidates(df, rule) if len(df) else pd.DataFrame()
    best["generated"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    write_json(root / "best.json", best)

    paper = is_paper(experiment)  # the paper's tables and claims, else the generic ones
    tables = (
        (build_tables(df, experiment, _references(root)) if paper else [outcome_table(df)])
        if len(df)
        else []
    )
    published = (meta.get("report") or {}).get("published")
    if published is not None and len(df):
        tables.append(published_table(df, published))
    verification = verification_tables(root, best)
    write_text(root / "tables.md", tables_markdown([*tables, *verification[1]], df, experiment))
    figures = (
        build_figures(df, experiment, root, selection, best, media=media, paper=paper)
        if len(df)
        else []
    )
    claims = (check_claims(df, experiment) if paper else mode_claims(df)) if len(df) else []
    write_json(root / "claims.json", claims_table(claims))
    page = render_html(
        experiment, meta, df, tables, figures, claims, best, root, verification=verification
    )
    write_text(root / "report.html", page)
    files = {
        "results": results_path,
        "tables": root / "tables.md",
        "best": root / "best.json",
        "claims": root / "claims.json",
        "report": root / "report.html",
    }
    files.update({f"figure:{f.name}": f.path for f in figures if not f.error})
    return files


def render_html(
    experiment: str,
    meta: dict[str, Any],
    df: pd.DataFrame,
    tables: list[Table],
    figures: list[Figure],
    claims: list[Claim],
    best: dict[str, Any],
    root: Path,
    *,
    verification: tuple[str, list[Table]] = ("", []),
) -> str:
    """The self-contained HTML page (``verification``: :func:`verification_tables`).

    The page is ``templates/report.html.j2`` rendered with autoescaping: every text from
    the runs is escaped; only the tables' own HTML (built escaped) is inserted as is.
    """
    n_ok = int((df["status"] == "ok").sum()) if len(df) else 0
    n_failed = int((df["status"] == "failed").sum()) if len(df) else 0
    chosen = best.get("best")
    front = best.get("pareto_front") or []
    note, verification_tables = verification
    return (
        _environment()
        .get_template(TEMPLATE)
        .render(
            experiment=experiment,
            description=str(meta.get("description", "")),
            design=(meta.get("report") or {}).get("design"),
            n_ok=n_ok,
            n_failed=n_failed,
            n_other=len(df) - n_ok - n_failed,
            quick=bool(meta.get("quick")),
            timing=_timing(root),
            paper=is_paper(experiment),
            claims=claims,
            indicative=any(c.indicative for c in claims),
            full_seeds=FULL_SEEDS,
            claim_counts={s: sum(c.status == s for c in claims) for s in STATUSES},
            tables=[t.html() for t in tables],
            verification_note=note,
            verification_tables=[t.html() for t in verification_tables],
            figures=[_figure_context(f) for f in figures],
            rule=str(best.get("rule", "")),
            chosen=_chosen_context(chosen) if chosen else None,
            safety_metric=str(best.get("safety_metric")),
            threshold_met=bool(best.get("threshold_met")),
            front=[_front_context(entry) for entry in front],
            runs_table=runs_table(df).html() if len(df) else "",
            generated=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        )
    )


@functools.cache
def _environment() -> jinja2.Environment:
    return jinja2.Environment(
        loader=jinja2.PackageLoader("ltlsafe.report", "templates"),
        autoescape=True,
        undefined=jinja2.StrictUndefined,  # a misspelt name fails, never renders empty
        keep_trailing_newline=True,
    )


def _figure_context(figure: Figure) -> dict[str, str]:
    out = {"name": figure.name, "title": figure.title, "error": figure.error or ""}
    if figure.error:  # drawn in no file: the page says so where it would be
        return out
    return {
        **out,
        "caption": figure.caption,
        "file": figure.path.name,
        "mime": "image/gif" if figure.path.suffix == ".gif" else "image/png",
        "data": base64.b64encode(figure.path.read_bytes()).decode("ascii"),
    }


def _chosen_context(chosen: dict[str, Any]) -> dict[str, str]:
    return {
        "run_id": str(chosen["run_id"]),
        "reward": fmt(chosen["reward"]),
        "safety": fmt(chosen["safety"]),
        "safety_source": str(chosen["safety_source"]),
        "model": str(chosen.get("model", "")),
    }


def _front_context(entry: dict[str, Any]) -> dict[str, str]:
    return {
        "run_id": str(entry["run_id"]),
        "mode": str(entry.get("mode", "")),
        "total_timesteps": str(entry.get("total_timesteps", "")),
        "learning_rate": str(entry.get("learning_rate", "")),
        "reward": fmt(entry["reward"]),
        "safety": fmt(entry["safety"]),
    }


def choose_best(
    sweep_dir: str | os.PathLike[str],
    df: pd.DataFrame,
    select: dict[str, Any] | None = None,
) -> tuple[SelectionRule, dict[str, Any]]:
    """The selection rule of a sweep and what it picks from ``df`` (``best.json``'s content).

    Args:
        sweep_dir: The sweep directory (its ``sweep.json`` holds the ``select`` section).
        df: The sweep's results (:func:`~ltlsafe.report.results.collect`).
        select: Settings overriding the sweep file's (as :func:`build_report`).
    """
    root = Path(sweep_dir)
    meta = _sweep_meta(root)
    experiment = str(meta.get("experiment") or (df["experiment"].iloc[0] if len(df) else "sweep"))
    settings = {
        **(meta.get("select") or {}),
        **{k: v for k, v in (select or {}).items() if v is not None},
    }
    rule = SelectionRule.from_dict(settings, default_safety=safety_quantity(experiment))
    if not len(df):
        return rule, {"rule": rule.describe(), "best": None, "pareto_front": []}
    return rule, select_best(df, rule, sweep_dir=root)


def _sweep_meta(root: Path) -> dict[str, Any]:
    try:
        data = json.loads((root / "sweep.json").read_text(encoding="utf-8"))
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        return {}


def _timing(root: Path) -> str:
    try:
        data = json.loads((root / "timing.json").read_text(encoding="utf-8"))
        return f"{float(data['sweep_s']):.0f} s"
    except (OSError, ValueError, KeyError, TypeError):
        return ""
