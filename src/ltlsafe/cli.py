"""The ``ltlsafe`` command line: one entry point, sub-commands registered by each package.

Each package that offers commands has a ``commands.py`` with a ``register(subparsers)``
function. Registration must stay cheap (no torch, no stormpy at import time) so that
``ltlsafe check`` answers in a fraction of a second; heavy imports happen inside the
command's handler. A handler returns the process exit status.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import traceback
from collections.abc import Sequence

from ltlsafe import __version__
from ltlsafe.errors import LtlsafeError, path_error

# Order is the order of `ltlsafe --help`: the paper's pipeline, spec to report.
COMMAND_MODULES = (
    "ltlsafe.logic.commands",  # check, explain
    "ltlsafe.train.commands",  # train, evaluate
    "ltlsafe.verify.commands",  # verify, mc
    "ltlsafe.experiments.commands",  # sweep, reproduce, report
)

#: Commands that never build an environment (they skip the MDP layer's import).
LIGHT_COMMANDS = ("check", "explain")


#: Set to 1 to print the traceback (with the user code's frames) behind an error message.
DEBUG_VARIABLE = "LTLSAFE_DEBUG"


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every available sub-command."""
    parser = argparse.ArgumentParser(
        prog="ltlsafe",
        description="Safety-constrained RL with LTL, verified by probabilistic model checking.",
    )
    parser.add_argument("--version", action="version", version=f"ltlsafe {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status (2 for user errors, as argparse does)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handler = getattr(args, "handler", None)
    if handler is None:
        parser.print_help()
        return 2
    if args.command not in LIGHT_COMMANDS:
        # The model-based shield's table is computed by the MDP layer, which the training
        # layer cannot import: importing it registers the builder (docs/contracts.md).
        importlib.import_module("ltlsafe.mdp.shield_table")
    try:
        return int(handler(args) or 0)
    except LtlsafeError as exc:
        if os.environ.get(DEBUG_VARIABLE, "").strip() not in ("", "0"):
            # the frames of the user's code that raised, chained as the cause
            traceback.print_exception(exc, file=sys.stderr)
        print(f"ltlsafe {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        error = path_error(exc)  # a name too long for the file system, wherever it is used
        if error is None:
            raise
        print(f"ltlsafe {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"ltlsafe {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
