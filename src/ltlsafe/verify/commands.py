"""``ltlsafe verify RUN`` and ``ltlsafe mc``: argument parsing only.

The work is :func:`ltlsafe.verify.pipeline.verify_run` (what ``verify.json`` holds is
documented there) and :mod:`ltlsafe.verify.mc_command`. Registration imports nothing heavy.
"""

from __future__ import annotations

import argparse
from typing import Any

from ltlsafe.verify.backends import BACKENDS

BACKEND_CHOICES = (*BACKENDS, "all")


def register(subparsers: Any) -> None:
    """Add the ``verify`` sub-command (and ``mc`` from :mod:`ltlsafe.verify.mc_command`)."""
    p = subparsers.add_parser(
        "verify",
        help="model-check a run: DTMC from trajectories (and the exact induced DTMC)",
        description=(
            "Build the DTMC of RUN/eval/trajectories.parquet under an abstraction (and, with "
            "--induced, the exact DTMC the policy induces on the environment model), check "
            "the default properties, the run's spec and any --prop, and write RUN/verify.json "
            "and RUN/dtmc/."
        ),
    )
    p.add_argument("run", metavar="RUN", help="run directory")
    p.add_argument(
        "--abstraction",
        default="exact",
        help="exact (default: each distinct (observation, action)), round:D, "
        "grid:CELL[@DIMS], labels[:A,B]; round/grid take a :obs suffix to drop the action",
    )
    p.add_argument(
        "--backend",
        default="storm",
        choices=BACKEND_CHOICES,
        help="model checker (all = every one available here; default storm)",
    )
    p.add_argument(
        "--induced",
        action="store_true",
        help="also build the exact induced DTMC (environments with a transition model)",
    )
    p.add_argument(
        "--prop",
        action="append",
        default=[],
        metavar="P",
        help="extra property in PRISM syntax, e.g. 'P=? [F<=50 \"done\"]' (repeatable)",
    )
    group = p.add_mutually_exclusive_group()
    group.add_argument(
        "--deterministic",
        dest="deterministic",
        action="store_const",
        const=True,
        default=None,
        help="induced DTMC under the argmax action (default: as the evaluation ran)",
    )
    group.add_argument(
        "--stochastic",
        dest="deterministic",
        action="store_const",
        const=False,
        help="induced DTMC under the policy's full action distribution",
    )
    p.add_argument("--no-intervals", action="store_true", help="skip the interval-DTMC bounds")
    p.add_argument(
        "--policy",
        default="model",
        metavar="NAME",
        help="whose evaluation to verify: model (default) or the policy given to "
        "`ltlsafe evaluate --policy` (its files are in RUN/eval/NAME/)",
    )
    p.set_defaults(handler=_handle)
    from ltlsafe.verify.mc_command import register_mc

    register_mc(subparsers)


def _handle(args: argparse.Namespace) -> int:
    from ltlsafe.verify.pipeline import format_summary, verify_run

    result = verify_run(
        args.run,
        abstraction=args.abstraction,
        backends=(args.backend,),
        induced=args.induced,
        properties=args.prop,
        deterministic=args.deterministic,
        intervals=not args.no_intervals,
        policy=args.policy,
    )
    print(format_summary(result))
    return 0
