"""CLI sub-commands ``sweep``, ``reproduce`` and ``report`` (registered by ``ltlsafe.cli``).

Registration imports nothing heavy: the sweep runner, Ray, pandas and matplotlib load inside
the handlers.
"""

from __future__ import annotations

import argparse
from typing import Any

from ltlsafe.experiments.studies import EXPERIMENTS

DEFAULT_CELL = "ltlsafe.experiments.cell:run_cell"


def register(subparsers: Any) -> None:
    """Add ``sweep``, ``reproduce`` and ``report`` to the ``ltlsafe`` parser."""
    sweep = subparsers.add_parser(
        "sweep",
        help="run every cell of a sweep grid (train, evaluate, verify)",
        description="Run every cell of a sweep YAML (train → evaluate → verify) on a local "
        "process pool or a Ray cluster; results.csv at the end.",
    )
    sweep.add_argument("config", help="sweep YAML (e.g. configs/serving.yaml)")
    sweep.add_argument("--out", default=None, help="sweep directory (default runs/<experiment>)")
    sweep.add_argument("--quick", action="store_true", help="apply the file's quick budget")
    _engine_args(sweep)
    sweep.add_argument("--report", action="store_true", help="build the report when done")
    sweep.set_defaults(handler=_sweep)

    reproduce = subparsers.add_parser(
        "reproduce",
        help="run a shipped study end to end (sweep + report): the paper's two, or HalfCheetah",
        description="Reproduce a shipped study: configs/<name>.yaml swept, then "
        "results.csv, tables.md, figures/, report.html and best.json in --out.",
    )
    reproduce.add_argument("experiment", choices=EXPERIMENTS, help="which study")
    reproduce.add_argument("--quick", action="store_true", help="small budget (≤ 5 min on 2 cores)")
    reproduce.add_argument(
        "--out", default=None, help="output directory (default runs/<name>[-quick])"
    )
    reproduce.add_argument(
        "--config", default=None, help="use this sweep YAML instead of the shipped one"
    )
    _engine_args(reproduce)
    reproduce.set_defaults(handler=_reproduce)

    report = subparsers.add_parser(
        "report",
        help="tables, figures, HTML report and best model of a finished sweep",
        description="Write results.csv, tables.md, figures/, report.html and best.json for a sweep directory.",
    )
    report.add_argument("sweep_dir", help="the sweep directory (holds runs/)")
    report.add_argument(
        "--no-media", action="store_true", help="skip the environment picture and GIF"
    )
    report.add_argument(
        "--safety-metric", default=None, help="selection: safety quantity (collisions, radiation…)"
    )
    report.add_argument(
        "--threshold", type=float, default=None, help="selection: largest acceptable safety value"
    )
    report.add_argument(
        "--min-completion", type=float, default=None, help="selection: minimum completion rate"
    )
    report.add_argument(
        "--allow-mixed",
        action="store_true",
        help="report runs of different sweep files together (default: refused; they come "
        "from sweeps run into one --out)",
    )
    report.set_defaults(handler=_report)


def _engine_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--engine", choices=("local", "ray"), default="local", help="where cells run"
    )
    parser.add_argument(
        "--workers", type=int, default=None, help="parallel cells (default: one per core)"
    )
    parser.add_argument(
        "--address",
        default=None,
        help="Ray cluster address (default: RAY_ADDRESS or a local instance)",
    )
    parser.add_argument(
        "--resume", action="store_true", help="skip complete cells, redo incomplete ones"
    )
    parser.add_argument(
        "--cell",
        default=DEFAULT_CELL,
        help="cell function 'module:function' (default: the real train→evaluate→verify)",
    )
    parser.add_argument(
        "--cell-timeout",
        type=float,
        default=None,
        metavar="SECONDS",
        help="stop a cell that runs longer and record it as failed (a resume retries it)",
    )
    parser.add_argument(
        "--no-display", action="store_true", help="no live display (one line per cell)"
    )
    parser.add_argument(
        "--no-chain",
        action="store_true",
        help="train every cell from scratch (default: cells that differ only in "
        "total_timesteps share one training; the sweep file's chain: false does the same)",
    )


def _sweep(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ltlsafe.experiments.grid import load_sweep
    from ltlsafe.experiments.sweep import run_sweep

    spec = load_sweep(args.config, quick=args.quick)
    out = Path(args.out or Path("runs") / spec.experiment)
    summary = run_sweep(
        spec,
        out,
        engine=args.engine,
        workers=args.workers,
        address=args.address,
        resume=args.resume,
        cell_fn=args.cell,
        display="lines" if args.no_display else True,
        cell_timeout=args.cell_timeout,
        chain=not args.no_chain,
    )
    print(
        f"sweep {spec.experiment}: {summary.count('ok')} ok, {summary.count('failed')} failed, "
        f"{summary.count('skipped')} skipped in {summary.wall_s:.1f}s → {out / 'results.csv'}"
    )
    if args.report:
        from ltlsafe.report.html import build_report

        build_report(out)
        print(f"report: {out / 'report.html'}")
    return 1 if summary.count("failed") else 0


def _reproduce(args: argparse.Namespace) -> int:
    from ltlsafe.experiments.reproduce import reproduce

    result = reproduce(
        args.experiment,
        out=args.out,
        quick=args.quick,
        config=args.config,
        engine=args.engine,
        workers=args.workers,
        address=args.address,
        resume=args.resume,
        cell_fn=args.cell,
        display="lines" if args.no_display else True,
        cell_timeout=args.cell_timeout,
        chain=not args.no_chain,
    )
    print(result.describe())
    return 1 if result.failed else 0


def _report(args: argparse.Namespace) -> int:
    from ltlsafe.report.html import build_report

    select = {
        "safety_metric": args.safety_metric,
        "threshold": args.threshold,
        "min_completion": args.min_completion,
    }
    paths = build_report(
        args.sweep_dir, media=not args.no_media, select=select, allow_mixed=args.allow_mixed
    )
    for name, path in paths.items():
        print(f"{name}: {path}")
    return 0
