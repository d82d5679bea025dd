"""Growth curves: how the monitor, DTMC construction, induced chains and checking scale.

Four curves, each measured over its range in one run, with a least-squares slope in log-log
(time ∝ size^slope) and the local slope between neighbouring points (where a curve bends):

1. **Monitor**: ns per env-step of ``Monitor.step`` at N = 1, 4, 16, …, 65,536 for
   ``G !collision`` and ``G (request -> F<=10 served) & G (min_dist >= 0.5)`` (labels
   pre-generated; best of 5), plus the single-environment ``Monitor.step_one`` at N = 1.
   The cost of a step is a fixed part (Python, numpy call overhead) plus a part per
   environment, so ns per env-step falls as 1/N until the fixed part is paid off.
2. **DTMC construction** from 10^4 to 10^7 recorded steps: ``build_dtmc_from_trajectories``
   with the ``exact`` abstraction on Serving-shaped trajectories (as
   ``benchmarks/bench_verify.py`` synthesises them; best of 3, of 1 at 10^7).
3. **Induced Nuclear chain** from about 10^3 to 10^6 states (1,674 … 1,035,892): ``build_induced_dtmc`` with
   ``NuclearPlantModel`` under the uniformly random policy (every action possible: the
   largest chain for the options), the plant scaled by ``visit_target`` and
   ``room4_limit`` (docs/nuclear.md). The policy is a numpy function, so the curve is the
   exploration and assembly alone (``bench_verify.py`` measures an SB3 policy's share).
4. **Checking** from 10^3 to 10^6 states: ``ltlsafe.verify.check`` with the ``storm``
   (from arrays) and ``builtin`` backends, ``R{"steps"}=? [F "done"]`` on the random chains of
   ``benchmarks/bench_checkers.py`` (3 successors per state and a 5 % exit to ``done``); the
   two backends' values are compared.

Run (about 5 minutes on 2 shared cores)::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_growth.py --figure docs/img/growth.png

``--quick`` runs each curve over a small range (a smoke test, no claims).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

Curve = list[tuple[float, float]]  # (size, seconds or ns)

SPECS = ("G !collision", "G (request -> F<=10 served) & G (min_dist >= 0.5)")


def fit(points: Curve) -> tuple[float, list[float]]:
    """Least-squares slope of log10(y) on log10(x), and the local slope between neighbours."""
    x = np.log10([p[0] for p in points])
    y = np.log10([p[1] for p in points])
    slope = float(np.polyfit(x, y, 1)[0]) if len(points) > 1 else math.nan
    local = [float((y[i + 1] - y[i]) / (x[i + 1] - x[i])) for i in range(len(points) - 1)]
    return slope, local


def best(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    """Best wall time of ``repeats`` calls, and the last result."""
    out, t_best = None, math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        t_best = min(t_best, time.perf_counter() - t0)
    return t_best, out


# --------------------------------------------------------------------------- 1. monitor


def monitor_curve(spec: str, ns: Sequence[int]) -> tuple[Curve, float]:
    """ns per env-step of ``Monitor.step`` per N, and of ``step_one`` at N = 1."""
    from bench_monitor import bench_ltlsafe, bench_one

    curve = []
    for n in ns:
        steps = max(40, min(3000, 2_000_000 // n))
        curve.append((float(n), bench_ltlsafe(spec, n, repeats=5, steps=steps)))
    return curve, bench_one(spec)


# --------------------------------------------------------------------------- 2. DTMC


def dtmc_curve(sizes: Sequence[int]) -> list[dict[str, float]]:
    from bench_verify import serving_like_trajectories
    from ltlsafe.verify.build.from_trajectories import build_dtmc_from_trajectories

    rows = []
    for n in sizes:
        df = serving_like_trajectories(n)
        repeats = 1 if n >= 5_000_000 else 3
        seconds, built = best(
            lambda df=df: build_dtmc_from_trajectories(df, "exact", validate=False), repeats
        )
        rows.append({"steps": float(len(df)), "seconds": seconds, "states": built.dtmc.n_states})
        print(f"  DTMC {len(df):>12,} steps: {seconds:8.3f} s, {built.dtmc.n_states:,} states")
        del df, built
    return rows


# --------------------------------------------------------------------------- 3. induced

#: Plant options giving about 10^3 … 10^6 reachable states under the uniform policy.
INDUCED_OPTIONS: tuple[dict[str, int], ...] = (
    {"visit_target": 1},
    {"visit_target": 1, "room4_limit": 5},
    {"visit_target": 2},
    {"visit_target": 2, "room4_limit": 4},
    {},
    {"visit_target": 4},
    {"visit_target": 5},
    {"visit_target": 5, "room4_limit": 3},
    {"visit_target": 5, "room4_limit": 4},
)


def _uniform(obs: np.ndarray) -> np.ndarray:
    return np.full((obs.shape[0], 25), 1.0 / 25)


def induced_curve(configs: Sequence[dict[str, int]]) -> list[dict[str, Any]]:
    from ltlsafe.envs.nuclear.model import NuclearPlantModel
    from ltlsafe.verify.build.induced import build_induced_dtmc

    rows = []
    for i, options in enumerate(configs):
        model = NuclearPlantModel(**options)
        repeats = 3 if i < 5 else 1  # the small chains take milliseconds: best of 3
        seconds, r = best(lambda model=model: build_induced_dtmc(model, _uniform), repeats)
        states = int(r.info["states"])
        rows.append(
            {
                "options": options,
                "states": float(states),
                "transitions": int(r.info["transitions"]),
                "seconds": seconds,
            }
        )
        print(f"  induced {options}: {states:,} states in {seconds:.2f} s")
        del r
    return rows


# --------------------------------------------------------------------------- 4. checking


def checking_curve(sizes: Sequence[int]) -> list[dict[str, float]]:
    from bench_checkers import PROPERTY, random_chain
    from ltlsafe.verify import check

    for backend in ("storm", "builtin"):  # loading stormpy / scipy's solvers is not checking
        check(random_chain(100), [PROPERTY], backend=backend)
    rows = []
    for n in sizes:
        d = random_chain(n)
        repeats = 1 if n >= 500_000 else 2
        t_storm, v_storm = best(lambda d=d: check(d, [PROPERTY], backend="storm")[0], repeats)
        t_builtin, v_builtin = best(lambda d=d: check(d, [PROPERTY], backend="builtin")[0], repeats)
        agree = abs(v_storm - v_builtin) <= 1e-6 * abs(v_storm)
        rows.append({"states": float(n), "storm": t_storm, "builtin": t_builtin, "agree": agree})
        print(
            f"  check {n:>9,} states: storm {t_storm:7.3f} s, builtin {t_builtin:7.3f} s, "
            f"values agree {agree}"
        )
        del d
    return rows


# --------------------------------------------------------------------------- report


def _table(title: str, header: str, lines: list[str], points: Curve, unit: str) -> None:
    slope, local = fit(points)
    print(f"\n### {title}")
    print(header)
    print("|" + "|".join(["---:"] * (header.count("|") - 1)) + "|")
    for line, s in zip(lines, [math.nan] + local):
        print(line.replace("{local}", "—" if math.isnan(s) else f"{s:+.2f}"))
    print(f"fitted slope: {slope:+.2f} ({unit} ∝ size^{slope:.2f})")


def report(results: dict[str, Any]) -> None:
    for spec, data in results["monitor"].items():
        curve = [tuple(p) for p in data["curve"]]
        lines = [f"| {int(n):,} | {ns:,.1f} | {{local}} |" for n, ns in curve]
        _table(
            f"monitor `{spec}` (step_one at N = 1: {data['step_one']:.0f} ns)",
            "| N | ns per env-step | local slope |",
            lines,
            curve,  # type: ignore[arg-type]
            "ns per env-step",
        )
    rows = results["dtmc"]
    _table(
        "DTMC construction (exact abstraction)",
        "| recorded steps | seconds | states | local slope |",
        [
            f"| {int(r['steps']):,} | {r['seconds']:.3f} | {r['states']:,} | {{local}} |"
            for r in rows
        ],
        [(r["steps"], r["seconds"]) for r in rows],
        "seconds",
    )
    rows = results["induced"]
    _table(
        "induced Nuclear chain (uniform policy)",
        "| options | states | transitions | seconds | local slope |",
        [
            f"| `{r['options'] or 'default'}` | {int(r['states']):,} | {r['transitions']:,} | "
            f"{r['seconds']:.2f} | {{local}} |"
            for r in rows
        ],
        [(r["states"], r["seconds"]) for r in rows],
        "seconds",
    )
    rows = results["checking"]
    for backend in ("storm", "builtin"):
        _table(
            f"checking, backend {backend}",
            "| states | seconds | local slope |",
            [f"| {int(r['states']):,} | {r[backend]:.3f} | {{local}} |" for r in rows],
            [(r["states"], r[backend]) for r in rows],
            "seconds",
        )


def figure(results: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7.5))
    panels: list[tuple[Any, str, str, dict[str, Curve]]] = [
        (
            axes[0, 0],
            "Monitor.step: ns per env-step",
            "environments N",
            {s: [tuple(p) for p in d["curve"]] for s, d in results["monitor"].items()},  # type: ignore[misc]
        ),
        (
            axes[0, 1],
            "DTMC from trajectories: seconds",
            "recorded steps",
            {"exact abstraction": [(r["steps"], r["seconds"]) for r in results["dtmc"]]},
        ),
        (
            axes[1, 0],
            "Induced Nuclear chain: seconds",
            "states",
            {"uniform policy": [(r["states"], r["seconds"]) for r in results["induced"]]},
        ),
        (
            axes[1, 1],
            'R{"steps"}=? [F "done"]: seconds',
            "states",
            {b: [(r["states"], r[b]) for r in results["checking"]] for b in ("storm", "builtin")},
        ),
    ]
    for ax, _title, _xlabel, curves in panels:
        for name, points in curves.items():
            slope, _ = fit(points)
            xs, ys = zip(*points)
            ax.loglog(xs, ys, "o-", label=f"{name[:38]} (slope {slope:+.2f})")
    for spec, data in results["monitor"].items():  # the plain-Python step of one environment
        axes[0, 0].loglog(
            [1], [data["step_one"]], "x", markersize=9, label=f"step_one, {spec[:22]}"
        )
    for ax, title, xlabel, _ in panels:
        ax.set_title(title, fontsize=10)
        ax.set_xlabel(xlabel)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("ltlsafe growth curves (log-log, benchmarks/bench_growth.py)", fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    print(f"\nfigure: {path}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small ranges (a smoke test)")
    ap.add_argument("--figure", type=Path, help="write the log-log figure (PNG) here")
    ap.add_argument("--json", type=Path, help="write the raw figures as JSON here")
    args = ap.parse_args()
    started = time.perf_counter()
    print(f"# growth curves ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())})")
    print(
        f"python {sys.version.split()[0]}, numpy {np.__version__}, cpus {os.cpu_count()}, "
        f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}"
    )
    ns = [4**k for k in range(5 if args.quick else 9)]
    results: dict[str, Any] = {"monitor": {}}
    for spec in SPECS:
        curve, one = monitor_curve(spec, ns)
        results["monitor"][spec] = {"curve": curve, "step_one": one}
        print(f"  monitor {spec}: done ({time.perf_counter() - started:.0f} s)")
    steps = (
        [10**4, 10**5]
        if args.quick
        else [10**4, 3 * 10**4, 10**5, 3 * 10**5, 10**6, 3 * 10**6, 10**7]
    )
    results["dtmc"] = dtmc_curve(steps)
    results["induced"] = induced_curve(INDUCED_OPTIONS[:3] if args.quick else INDUCED_OPTIONS)
    sizes = (
        [10**3, 10**4]
        if args.quick
        else [10**3, 3 * 10**3, 10**4, 3 * 10**4, 10**5, 3 * 10**5, 10**6]
    )
    results["checking"] = checking_curve(sizes)
    report(results)
    print(f"\ntotal {time.perf_counter() - started:.0f} s")
    if args.figure:
        figure(results, args.figure)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
