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
import html
import json
import os
from pathlib import Path
from typing import Any

import pandas as pd

from ltlsafe.atomic import write_json, write_text
from ltlsafe.errors import ConfigError, LtlsafeError
from ltlsafe.report.claims import FULL_SEEDS, STATUSES, Claim, check_claims, claims_table
from ltlsafe.report.figures import Figure, build_figures, safety_quantity
from ltlsafe.report.generic import is_paper, mode_claims, outcome_table
from ltlsafe.report.results import collect, damaged_files, write_results_csv
from ltlsafe.report.select import SelectionRule, candidates, select_best
from ltlsafe.report.tables import Table, build_tables, fmt, runs_table, tables_markdown
from ltlsafe.report.verification import verification_tables
from ltlsafe.rundir import read_json_object

_STYLE = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1180px;margin:2em auto;padding:0 1em;color:#222}
h1{font-size:1.7em}h2{border-bottom:1px solid #ddd;padding-bottom:.2em;margin-top:1.8em}
table{border-collapse:collapse;margin:.6em 0;font-size:.85em}th,td{border:1px solid #ccc;padding:.25em .5em;text-align:right}
th{background:#f3f3f3}td:first-child,th:first-child{text-align:left}
.note{font-size:.8em;color:#555;font-style:italic}figure{margin:1.2em 0}figure img{max-width:100%;border:1px solid #eee}
figcaption{font-size:.9em;color:#333;max-width:900px}.reproduced{background:#e3f6e3}
.contradicted{background:#fde2e2}.inconclusive{background:#eee}code{background:#f5f5f5;padding:0 .2em}
.claims td{text-align:left}
"""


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
) -> dict[str, Path]:
    """Write every report file of a sweep directory; returns them by name.

    Args:
        sweep_dir: The sweep directory (holds ``runs/`` and ``sweep.json``).
        media: Draw the environment picture and the episode GIF (needs the environments).
        select: Selection settings overriding the sweep file's ``select`` section (keys
            ``safety_metric``, ``threshold``, ``reward_metric``, ``min_completion``).

    Raises:
        ConfigError: ``sweep_dir`` has no ``runs/`` folder, a run's ``cell.json`` or
            ``result.json`` is damaged (named; a resume redoes the run), or a selection
            setting is out of range.
    """
    root = Path(sweep_dir)
    if not (root / "runs").is_dir():
        raise ConfigError(
            f"{str(root)!r} is not a sweep directory (it has no runs/ folder); "
            f"give the --out of `ltlsafe sweep` or `ltlsafe reproduce`"
        )
    damaged = damaged_files(root)
    if damaged:
        more = f" (and {len(damaged) - 1} more)" if len(damaged) > 1 else ""
        raise ConfigError(
            f"{damaged[0]}{more}; run the sweep again with --resume to redo the run, then "
            f"build the report"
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


def _claims_html(claims: list[Claim], paper: bool = True) -> list[str]:
    """The claims section: the rule, one row per claim, the counts."""
    esc = html.escape
    title = "The paper's claims against our data" if paper else "Claims: does a mode violate less?"
    parts = [
        f"<h2 id='claims'>{title}</h2>",
        "<p>Each status is a one-sided test on this sweep's per-seed results, α = 0.05 "
        "(see the tables below): “reproduced” = significant as claimed, “contradicted” = "
        "significant against, “inconclusive” = neither. Two modes are compared by a "
        "permutation test stratified by config, trends by Spearman's ρ, a best config by a "
        "Welch test against the runner-up; claims.json has each test, p-value and effect "
        "with its 95 % CI."
        + (
            f" With fewer than {FULL_SEEDS} seeds per config the claims are indicative only."
            if any(c.indicative for c in claims)
            else ""
        )
        + "</p>",
        "<table class='claims'><thead><tr><th>Where</th><th>Claim</th><th>Status</th><th>Evidence</th></tr></thead><tbody>",
    ]
    for claim in claims:
        css = claim.status.replace(" ", "-")
        parts.append(
            f"<tr class='{css}'><td>{esc(claim.where)}</td><td>{esc(claim.text)}</td>"
            f"<td><b>{esc(claim.status)}</b></td><td>{esc(claim.evidence)}</td></tr>"
        )
    parts.append("</tbody></table>")
    counts = {s: sum(c.status == s for c in claims) for s in STATUSES}
    parts.append("<p>" + ", ".join(f"{v} {k}" for k, v in counts.items()) + ".</p>")
    return parts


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
    """The self-contained HTML page (``verification``: :func:`verification_tables`)."""
    esc = html.escape
    n_ok = int((df["status"] == "ok").sum()) if len(df) else 0
    n_failed = int((df["status"] == "failed").sum()) if len(df) else 0
    n_other = len(df) - n_ok - n_failed
    timing = _timing(root)
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>ltlsafe report: {esc(experiment)}</title><style>{_STYLE}</style></head><body>",
        f"<h1>ltlsafe report: {esc(experiment)}</h1>",
        f"<p>{esc(str(meta.get('description', '')))}</p>",
        *(
            [f"<p><b>Design.</b> {esc(str(design))}</p>"]
            if (design := (meta.get("report") or {}).get("design"))
            else []
        ),
        f"<p>{n_ok} runs completed, {n_failed} failed, {n_other} incomplete"
        + (
            " — <b>quick budget</b> (the sweep file's <code>quick</code> section: fewer seeds, episodes or grid cells, and possibly scaled timesteps; rows name the paper config they stand for)"
            if meta.get("quick")
            else ""
        )
        + (f"; sweep wall time {timing}" if timing else "")
        + ".</p>",
        (
            f"<p>Reproduce: <code>ltlsafe reproduce {esc(experiment)}{' --quick' if meta.get('quick') else ''}"
            if is_paper(experiment)
            else f"<p>Reproduce: <code>ltlsafe sweep SWEEP.yaml{' --quick' if meta.get('quick') else ''}"
        )
        + f" --out DIR</code> (the sweep file is <code>configs/{esc(experiment)}.yaml</code>); rebuild this "
        f"page from the runs with <code>ltlsafe report DIR</code>. Per-run numbers: "
        f"<code>results.csv</code>; tables: <code>tables.md</code>; the pick: <code>best.json</code>.</p>",
    ]
    parts += _claims_html(claims, is_paper(experiment))

    parts.append(
        "<h2 id='tables'>Tables (the paper's Tables 1–4 layout)</h2>"
        if is_paper(experiment)
        else "<h2 id='tables'>Tables</h2>"
    )
    parts += [t.html() for t in tables]
    parts += _verification_html(*verification)

    parts.append("<h2 id='figures'>Figures</h2>")
    for figure in figures:
        parts.append(_figure_html(figure))

    parts.append("<h2 id='selection'>Model selection</h2>")
    parts.append(f"<p><b>Rule.</b> {esc(str(best.get('rule', '')))}</p>")
    chosen = best.get("best")
    if chosen:
        parts.append(
            f"<p><b>Selected:</b> <code>{esc(chosen['run_id'])}</code> — reward {fmt(chosen['reward'])}, "
            f"{esc(str(best.get('safety_metric')))} {fmt(chosen['safety'])} (source: {esc(chosen['safety_source'])}); "
            f"threshold {'met' if best.get('threshold_met') else '<b>not met by any Pareto-optimal run</b>'}. "
            f"Model: <code>{esc(str(chosen.get('model', '')))}</code>. Written to <code>best.json</code>.</p>"
        )
    else:
        parts.append(
            "<p>No completed run with finite reward and safety values: nothing selected.</p>"
        )
    front = best.get("pareto_front") or []
    if front:
        parts.append(
            "<table><thead><tr><th>Pareto-optimal run</th><th>mode</th><th>timesteps</th><th>lr</th>"
            "<th>reward</th><th>safety</th></tr></thead><tbody>"
        )
        for entry in front:
            parts.append(
                f"<tr><td>{esc(entry['run_id'])}</td><td>{esc(str(entry.get('mode', '')))}</td>"
                f"<td>{esc(str(entry.get('total_timesteps', '')))}</td><td>{esc(str(entry.get('learning_rate', '')))}</td>"
                f"<td>{fmt(entry['reward'])}</td><td>{fmt(entry['safety'])}</td></tr>"
            )
        parts.append("</tbody></table>")

    parts.append("<h2 id='runs'>Runs</h2>")
    parts.append(runs_table(df).html() if len(df) else "<p>No runs.</p>")
    parts.append(
        f"<p class='note'>Generated by ltlsafe report on "
        f"{_dt.datetime.now(_dt.timezone.utc).isoformat(timespec='seconds')}; "
        "per-run data in results.csv, tables in tables.md.</p></body></html>"
    )
    return "\n".join(parts)


def _verification_html(note: str, tables: list[Table]) -> list[str]:
    """The verification section (nothing when no run has the blocks)."""
    if not (note or tables):
        return []
    head = "<h2 id='verification'>Verification: does the DTMC predict?</h2>"
    return [head, f"<p>{html.escape(note)}</p>" if note else "", *[t.html() for t in tables]]


def _figure_html(figure: Figure) -> str:
    if figure.error:  # drawn in no file: say so where it would be
        return (
            f"<figure id='fig-{html.escape(figure.name)}'><h3>{html.escape(figure.title)}</h3>"
            f"<p class='note'>This figure could not be drawn: {html.escape(figure.error)}</p>"
            "</figure>"
        )
    mime = "image/gif" if figure.path.suffix == ".gif" else "image/png"
    data = base64.b64encode(figure.path.read_bytes()).decode("ascii")
    return (
        f"<figure id='fig-{html.escape(figure.name)}'><h3>{html.escape(figure.title)}</h3>"
        f"<img alt='{html.escape(figure.title)}' src='data:{mime};base64,{data}'>"
        f"<figcaption>{html.escape(figure.caption)} <span class='note'>(figures/{html.escape(figure.path.name)})</span>"
        "</figcaption></figure>"
    )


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
