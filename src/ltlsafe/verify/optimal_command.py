"""``ltlsafe optimal``: argument parsing only; the work is :mod:`ltlsafe.verify.optimal`.

Registered by ``ltlsafe.verify.commands`` through :func:`register_optimal`; nothing heavy
(scipy, the model) is imported until the handler runs.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

BACKEND_CHOICES = ("builtin", "storm", "prism")


def register_optimal(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``optimal`` sub-command to an ``argparse`` sub-parsers object."""
    parser = subparsers.add_parser(
        "optimal",
        help="exact optimal reference policies (unconstrained and safe) on the environment model",
        description=(
            "Solve the environment's exact transition model by value/policy iteration: the "
            "policy maximising the discounted return at the config's gamma without the "
            "constraint, and the best policy that never violates the spec (on the product "
            "with the spec's automaton); print each one's undiscounted expected steps, "
            "reward-structure totals and P(violation), checked exactly on its induced DTMC."
        ),
    )
    parser.add_argument(
        "--config",
        required=True,
        metavar="FILE",
        help="training config, or sweep file (its base block); its env, env_options, spec "
        "and gamma are used",
    )
    parser.add_argument("--spec", default=None, help="LTL spec replacing the config's")
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config key (repeatable; e.g. env_options.layout=hub, gamma=0.99)",
    )
    parser.add_argument(
        "--backend",
        default="builtin",
        choices=BACKEND_CHOICES,
        help="model checker of the exact evaluation (default builtin)",
    )
    parser.add_argument(
        "--json",
        action="store_true",
        help='print only {"unconstrained": {...}, "safe": {...}} (safe is null when no '
        'policy avoids violations with probability 1; inf as "inf")',
    )
    parser.set_defaults(handler=_handle)
    return parser


def _handle(args: argparse.Namespace) -> int:
    from ltlsafe.atomic import json_safe
    from ltlsafe.verify.optimal import compute_optimal, format_report, load_config

    config = load_config(args.config, args.overrides, args.spec)
    report = compute_optimal(config, backend=args.backend)
    print(json.dumps(json_safe(report.rows())) if args.json else format_report(report))
    return 0
