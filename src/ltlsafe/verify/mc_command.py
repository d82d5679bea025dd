"""``ltlsafe mc``: model-check PRISM explicit files (``.tra``/``.lab``/``.srew``).

Reads the files as PRISM does (the ``init`` label of the ``.lab`` file gives the initial
states; an unnamed ``R=?`` means the one reward structure) and prints one value per
``--prop``, one per line, in the order given; an infinite value prints as ``inf``.

Registered by ``ltlsafe.verify.commands`` through :func:`register_mc`; nothing heavy is
imported until the handler runs.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from typing import Any

from ltlsafe.errors import LtlsafeError
from ltlsafe.verify import prism_files

BACKEND_CHOICES = ("storm", "builtin", "prism")


def register_mc(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``mc`` sub-command to an ``argparse`` sub-parsers object."""
    parser = subparsers.add_parser(
        "mc",
        help="model-check a DTMC given as PRISM explicit files",
        description=(
            "Check PCTL properties on a DTMC in PRISM's explicit format and print one value "
            "per property, one per line (inf for an infinite expected reward)."
        ),
    )
    parser.add_argument("--tra", required=True, metavar="FILE", help="transitions (.tra)")
    parser.add_argument(
        "--lab", required=True, metavar="FILE", help='labels (.lab) with an "init" label'
    )
    parser.add_argument(
        "--srew",
        action="append",
        default=[],
        metavar="FILE",
        help="state rewards (.srew); repeat for several reward structures",
    )
    parser.add_argument(
        "--prop",
        action="append",
        required=True,
        metavar="P",
        help="a property, e.g. 'R=? [F \"done\"]'; repeat for several",
    )
    parser.add_argument("--backend", choices=BACKEND_CHOICES, default="storm")
    parser.set_defaults(handler=run_mc)
    return parser


def format_value(value: float) -> str:
    """``inf`` for infinity, else the shortest repr that reads back as the same float."""
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return repr(float(value))


def run_mc(args: argparse.Namespace) -> int:
    """Handler of ``ltlsafe mc``: returns the exit status."""
    from ltlsafe.verify.check import check
    from ltlsafe.verify.properties import PropertyError

    try:
        dtmc = prism_files.read_prism_explicit(args.tra, args.lab, args.srew or None)
        values = check(dtmc, list(args.prop), backend=args.backend)
    except PropertyError as exc:
        raise LtlsafeError(exc.one_line()) from None
    except LtlsafeError as exc:
        raise LtlsafeError(" ".join(str(exc).split())) from None
    # Print only once everything is checked: a failing property prints no partial output.
    for value in values:
        print(format_value(value))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``mc`` standalone (as ``ltlsafe mc`` would): exit 2 with a one-line error."""
    parser = argparse.ArgumentParser(prog="ltlsafe")
    register_mc(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["mc", *(sys.argv[1:] if argv is None else argv)])
    try:
        return run_mc(args)
    except LtlsafeError as exc:
        print(f"ltlsafe mc: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
