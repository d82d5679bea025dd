"""Does the DTMC predict? The report's verification tables, from one run's ``verify.json``.

For the selected run (``best.json``; else the first run whose ``verify.json`` has the
blocks below):

* **Chain note** — when most states of the trajectory DTMC are visited once, the DTMC
  restates the sample (the paper's mapping on continuous observations): its values are the
  evaluation episodes' own averages. The note says so, and the *beside* table puts the
  validated best generalising abstraction next to it.
* **Validation** — every candidate abstraction's predictions against the Monte Carlo
  estimates of fresh episodes (``verify --validate N``), with coverage and score.
* **Exact vs the paper's method** — where the exact induced DTMC exists (Nuclear Plant):
  per property, the exact value, the DTMC from the evaluation episodes (the paper's method)
  and Monte Carlo over the fresh episodes, with each one's error against the exact value.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from ltlsafe.report.tables import Table, fmt, fmt_ci
from ltlsafe.rundir import read_json_object


def find_verify(root: Path, best: dict[str, Any] | None) -> tuple[str, dict[str, Any]] | None:
    """``(run id, verify.json)`` of the selected run, else of the first run with validation."""
    runs = root / "runs"
    chosen = ((best or {}).get("best") or {}).get("run_id")
    ordered = [chosen] if chosen else []
    ordered += sorted(p.name for p in runs.iterdir() if p.is_dir()) if runs.is_dir() else []
    fallback = None
    for run_id in ordered:
        path = runs / str(run_id) / "verify.json"
        if not path.is_file():
            continue
        try:
            data = read_json_object(path)
        except (OSError, ValueError):
            continue
        if data.get("validation"):
            return str(run_id), data
        fallback = fallback or (str(run_id), data)
    return fallback


def chain_note(run_id: str, verify: dict[str, Any]) -> str:
    """One sentence on how much the trajectory DTMC generalises (the degeneracy facts)."""
    d = verify.get("trajectory", {}).get("dtmc", {})
    if "visited_once_fraction" not in d:
        return ""
    share = float(d["visited_once_fraction"])
    text = (
        f"Run {run_id}: the trajectory DTMC ({verify.get('abstraction')}) has {d['states']:,} "
        f"states and {d['transitions']:,} transitions from {d['episodes']} episodes / "
        f"{d['recorded_steps']:,} recorded steps; {share:.0%} of its states are visited once."
    )
    exact = ((verify.get("validation") or {}).get("chains") or {}).get("exact") or {}
    if not d.get("restates_sample") and exact.get("restates_sample"):
        text += (
            f" The paper's mapping (exact) would give {exact['states']:,} states, "
            f"{exact['visited_once_fraction']:.0%} visited once: a chain that restates the "
            "sample (its row in the validation table)."
        )
    if d.get("restates_sample"):
        best = (verify.get("validation") or {}).get("best")
        text += (
            " It restates the sample (the paper's method on these observations): every value "
            "it gives is the evaluation episodes' own average, not a prediction."
        )
        text += (
            f" Beside it: {best}, the validated best abstraction that generalises."
            if best
            else " Run `ltlsafe verify RUN --validate N` to score abstractions that generalise."
        )
    return text


def validation_table(verify: dict[str, Any]) -> Table | None:
    """Candidate abstractions × properties: prediction (✗ outside the fresh CI), score."""
    block = verify.get("validation")
    if not block:
        return None
    observed = block["observed"]
    props = list(observed)
    header = ["abstraction", "states", "visited once", "score", "covered", *props]
    rows = [["observed (fresh MC)", "", "", "", "", *[_estimate(observed[p]) for p in props]]]
    for name, chain in block["chains"].items():
        if "error" in chain:
            rows.append([name, "–", "–", "–", chain["error"], *["–"] * len(props)])
            continue
        preds = block["abstractions"].get(name, {})
        cells = [
            fmt(preds[p]["predicted"]) + ("" if preds[p]["covered"] else " ✗")
            if p in preds
            else "–"
            for p in props
        ]
        mark = " (best)" if name == block.get("best") else ""
        rows.append(
            [
                name + mark,
                f"{chain['states']:,}",
                f"{chain['visited_once_fraction']:.0%}",
                fmt(chain["score"], 3),
                f"{chain['covered']}/{len(preds)}",
                *cells,
            ]
        )
    note = (
        f"DTMC predictions from the evaluation episodes against {block['episodes']:,} fresh "
        f"episodes of the same policy (seed {block['seed']}; 95 % CI: Student t for totals, "
        f"Wilson for probabilities); ✗ = outside the CI; score = mean |predicted − observed| "
        f"/ CI half-width. Best: {block['rule']}. Every count-based chain reproduces the "
        "evaluation sample's expected totals (flow conservation); abstractions differ in "
        "probabilities."
    )
    return Table("validation", "Abstractions validated on fresh episodes", header, rows, note)


def beside_table(verify: dict[str, Any]) -> Table | None:
    """The chain used, the validated best generalising one, and fresh MC, per property."""
    block = verify.get("validation")
    d = verify.get("trajectory", {}).get("dtmc", {})
    if not block or not block.get("best") or not d.get("restates_sample"):
        return None
    best = block["best"]
    used = verify.get("abstraction")
    backend = block["backend"]
    header = ["property", f"DTMC ({used})", f"DTMC ({best})", "fresh MC [95 % CI]"]
    rows = []
    for prop, est in block["observed"].items():
        value = verify.get("results", {}).get(prop, {}).get("trajectory", {}).get(backend)
        predicted = block["abstractions"].get(best, {}).get(prop, {}).get("predicted")
        rows.append([prop, fmt(value), fmt(predicted), _estimate(est)])
    note = f"The {used} chain restates the sample; {best} generalises (validated, see above)."
    return Table(
        "beside", "The sample-restating DTMC beside a generalising one", header, rows, note
    )


def exact_table(verify: dict[str, Any]) -> Table | None:
    """Exact induced DTMC vs the DTMC from the evaluation episodes vs fresh Monte Carlo."""
    block = verify.get("validation")
    induced = verify.get("induced")
    if not block or not induced:
        return None
    backend = verify["backends"][0]
    episodes = verify["trajectory"]["dtmc"]["episodes"]
    header = [
        "property",
        "exact (induced DTMC)",
        f"DTMC from {episodes} episodes (paper's method)",
        "error",
        f"Monte Carlo, {block['episodes']:,} episodes [95 % CI]",
        "error",
        "CI covers exact",
    ]
    rows = []
    for prop, est in block["observed"].items():
        result = verify.get("results", {}).get(prop, {})
        exact = result.get("induced", {}).get(backend)
        dtmc = result.get("trajectory", {}).get(backend)
        if exact is None or dtmc is None:
            continue
        covers = est["low"] <= exact <= est["high"] if math.isfinite(exact) else False
        rows.append(
            [
                prop,
                fmt(exact, 6),
                fmt(dtmc, 6),
                _error(dtmc, exact),
                _estimate(est, 6),
                _error(est["value"], exact),
                "yes" if covers else "no",
            ]
        )
    note = (
        f"One policy, three answers ({backend}). The induced DTMC is exact and has no step "
        "limit (unbounded totals are infinite when the policy can loop forever); the "
        "bounded forms (F<=k, C<=k) are what step-limited episodes measure. Fresh episodes "
        f"have the step limit {verify.get('horizon')}."
    )
    return Table(
        "exact", "Exact induced DTMC vs the paper's method vs Monte Carlo", header, rows, note
    )


def verification_tables(root: Path, best: dict[str, Any] | None) -> tuple[str, list[Table]]:
    """The chain note and the verification tables of the report (empty when no run has them)."""
    found = find_verify(root, best)
    if found is None:
        return "", []
    run_id, verify = found
    tables = [t for t in (beside_table(verify), validation_table(verify), exact_table(verify)) if t]
    return chain_note(run_id, verify), tables


def _estimate(est: dict[str, Any], digits: int = 4) -> str:
    return f"{fmt(est['value'], digits)} {fmt_ci(est['low'], est['high'])}"


def _error(value: Any, exact: Any) -> str:
    try:
        v, e = float(value), float(exact)
    except (TypeError, ValueError):
        return "–"
    if math.isinf(v) or math.isinf(e):
        return "0" if v == e else "∞"
    return fmt(abs(v - e), 3)
