"""The plain-text summary ``ltlsafe verify`` prints: results, chains, validation, SMC.

It reads a :class:`~ltlsafe.verify.pipeline.VerifyReport` (any object with its attributes;
typed loosely so this module does not import the pipeline that imports it).
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from typing import Any


def fmt(v: Any) -> str:
    """A value for a text table: 6 significant digits, ``inf``, ``-`` for none."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return "inf" if math.isinf(v) else f"{v:.6g}"
    return str(v)


def table(rows: Sequence[Sequence[str]], *, right: Sequence[int] = ()) -> list[str]:
    """Columns two spaces apart, left-aligned (those in ``right`` right-aligned): plain
    text lines drawn by :class:`rich.table.Table`, never wrapped, no colour or markup."""
    from rich.console import Console
    from rich.table import Table

    grid = Table(box=None, show_header=False, pad_edge=False, padding=(0, 1), show_edge=False)
    for i in range(len(rows[0])):
        grid.add_column(justify="right" if i in right else "left", no_wrap=True)
    for row in rows:
        grid.add_row(*row)
    out = io.StringIO()
    console = Console(
        file=out, width=1_000_000, color_system=None, markup=False, highlight=False, emoji=False
    )
    console.print(grid)
    return [line.rstrip() for line in out.getvalue().splitlines()]


def format_summary(report: Any) -> str:
    """A plain-text table of the results (one line per property), then the extra blocks."""
    backends = report.backends
    head = ["property", *[f"traj/{b}" for b in backends], "interval", "MC [95% CI]"]
    if report.induced is not None:
        head += [f"induced/{b}" for b in backends]
    rows = [head]
    for name, entry in report.results.items():
        traj = entry["trajectory"]
        iv = traj.get("interval")
        mc = entry.get("mc")
        row = [name, *[fmt(traj.get(b)) for b in backends]]
        row.append(f"[{fmt(iv[0])}, {fmt(iv[1])}]" if iv else "-")
        row.append(f"{fmt(mc['value'])} [{fmt(mc['low'])}, {fmt(mc['high'])}]" if mc else "-")
        if report.induced is not None:
            row += [fmt(entry.get("induced", {}).get(b)) for b in backends]
        rows.append(row)
    lines = table(rows)
    d = report.trajectory.dtmc
    lines.append(
        f"trajectory DTMC ({report.abstraction}): {d['states']} states, "
        f"{d['transitions']} transitions from {d['episodes']} episodes / {d['steps']} steps"
    )
    if d.get("restates_sample"):
        lines.append(
            f"  {d['visited_once_fraction']:.0%} of its states are visited once: the chain "
            "restates the sample (its values are the sample's averages); --validate N scores "
            "generalising abstractions on fresh episodes"
        )
        if d.get("continuous_observations"):
            from ltlsafe.verify.sampling.validation import BIN_COUNTS

            lines.append(
                "  the observations are continuous: --abstraction bins:N[:obs] cuts every "
                "dimension into N equal-width bins over its recorded range; --validate scores "
                f"N = {', '.join(map(str, BIN_COUNTS))} where the environment names no "
                "abstractions of its own"
            )
    for label, renamed in (d.get("renamed_labels") or {}).items():
        why = "a PRISM keyword" if renamed == f"label_{label}" else "not a PRISM identifier"
        lines.append(f"  label {label!r} is {renamed!r} in the DTMC ({why})")
    lines += format_consistency(getattr(report, "consistency", None) or {})
    if report.induced is not None:
        i = report.induced.dtmc
        # A shield or product_obs run's chain is the product with the monitor (say which).
        kind = ""
        if i.get("product"):
            shield = i.get("shield")
            kind = (
                f" (product with the monitor, {shield} shield)"
                if shield
                else " (product with the monitor)"
            )
        lines.append(
            f"induced DTMC{kind}: {i['states']} states, {i['transitions']} transitions, built "
            f"in {i['build_seconds']:.2f} s"
        )
    interval = report.trajectory.interval or {}
    for name, reason in (interval.get("not_converged") or {}).items():
        lines.append(f"interval of {name}: {reason}")
    if interval.get("error"):
        lines.append(f"interval bounds: {interval['error']}")
    for name, reason in report.skipped.items():
        lines.append(f"skipped {name}: {reason}")
    if report.validation:
        lines += format_validation(report.validation)
    if report.smc:
        lines += format_smc(report.smc)
    return "\n".join(lines)


def format_consistency(block: dict[str, Any]) -> list[str]:
    """A warning when the trajectory DTMC's values leave the Monte Carlo intervals of the
    episodes it was built from (empty when they all lie inside)."""
    outside = block.get("outside") or {}
    if not outside:
        return []
    lines = [
        f"warning: {len(outside)} of {block.get('checked', len(outside))} values of the "
        "trajectory DTMC lie outside the Monte Carlo intervals of the episodes it was built "
        "from; the abstraction merges states that behave differently (try --validate N, or "
        "a finer --abstraction):"
    ]
    for name, v in outside.items():
        lines.append(f"  {name}: {fmt(v['value'])} not in [{fmt(v['low'])}, {fmt(v['high'])}]")
    return lines


def format_validation(block: dict[str, Any]) -> list[str]:
    """The validation table: per abstraction, states, visited-once share, score, coverage."""
    lines = [
        f"validation on {block['episodes']} fresh episodes (seed {block['seed']}; "
        f"{block['backend']}); observed [95% CI]:"
    ]
    observed = block["observed"]
    lines += [
        f"  {k}: {fmt(v['value'])} [{fmt(v['low'])}, {fmt(v['high'])}]" for k, v in observed.items()
    ]
    props = list(observed)
    rows = [["abstraction", "states", "once", "score", "covered", *props]]
    for name, chain in block["chains"].items():
        if "error" in chain:
            rows.append([name, "-", "-", "-", chain["error"], *["-"] * len(props)])
            continue
        preds = block["abstractions"].get(name, {})
        cells = [
            fmt(preds[p]["predicted"]) + ("" if preds[p]["covered"] else " ✗")
            if p in preds
            else "-"
            for p in props
        ]
        rows.append(
            [
                name,
                str(chain["states"]),
                f"{chain['visited_once_fraction']:.2f}",
                fmt(chain["score"]),
                f"{chain['covered']}/{len(preds)}",
                *cells,
            ]
        )
    lines += ["  " + line for line in table(rows)]
    lines.append(f"  best: {block['best']} ({block['rule']}); ✗ = outside the observed CI")
    if _all_predict_alike(block, props):
        # Expected totals, and a monitor's once-per-episode verdict, are the recorded
        # sample's averages on any chain built from it: the pick cannot change them.
        lines.append(
            "  every abstraction predicts the same values here (each property is a total or "
            "an event the chain reproduces as the recorded average): the pick changes none"
        )
    stability = block.get("stability") or {}
    if stability.get("resamples"):
        tied = [k for k in block.get("tied", []) if k != block["best"]]
        lines.append(
            f"  the same pick in {stability['same_pick']:.0%} of {stability['resamples']} "
            "bootstrap resamples of the fresh episodes"
            + (f"; tied with it: {', '.join(tied)}" if tied else "")
        )
    return lines


def _all_predict_alike(block: dict[str, Any], props: list[str]) -> bool:
    """Whether at least two abstractions were scored and all predict every property alike."""
    predictions = [
        [block["abstractions"].get(name, {}).get(p, {}).get("predicted") for p in props]
        for name, chain in block["chains"].items()
        if "error" not in chain
    ]
    if len(predictions) < 2 or any(v is None for row in predictions for v in row):
        return False
    first = predictions[0]
    return all(
        math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12) or (math.isnan(a) and math.isnan(b))
        for row in predictions[1:]
        for a, b in zip(first, row)
    )


def format_smc(block: dict[str, Any]) -> list[str]:
    """The SMC estimates with their guarantee, and the threshold tests' verdicts."""
    lines = [
        f"SMC: epsilon {block['epsilon']}, delta {block['delta']}: "
        f"{block['episodes_required']} episodes (Okamoto), {block['episodes_run']} run"
    ]
    for name, e in block["estimates"].items():
        lines.append(
            f"  {name}: {fmt(e['value'])} ± {fmt(e['epsilon_abs'])} "
            f"(range [0, {fmt(e['range'][1])}])"
        )
    for name, reason in block["skipped"].items():
        lines.append(f"  {name}: skipped ({reason})")
    for name, t in block["tests"].items():
        lines.append(
            f"  {name}: {t['text']} {t['verdict']} after {t['episodes_used']} episodes "
            f"(SPRT, indifference ±{fmt(t['indifference'])}, alpha = beta = {fmt(t['alpha'])})"
        )
    return lines
