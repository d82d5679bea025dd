"""``ltlsafe verify RUN``, ``ltlsafe mc`` and ``ltlsafe optimal``: argument parsing.

The work is :func:`ltlsafe.verify.pipeline.verify_run` (what ``verify.json`` holds is
documented there), :func:`ltlsafe.verify.check.check` on PRISM explicit files read by
:mod:`ltlsafe.verify.model.prism_io`, and :mod:`ltlsafe.verify.optimal`. Registration
imports nothing heavy (no stormpy, scipy or model) until a handler runs.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

from ltlsafe.errors import LtlsafeError
from ltlsafe.verify.check.backends import BACKEND_CHOICES, BACKENDS


def register(subparsers: Any) -> None:
    """Add ``verify``, ``mc`` and ``optimal``."""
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
        default=None,
        help="exact (default, unless the run's config names one: each distinct "
        "(observation, action)), round:D, grid:CELL[@DIMS], bins:N[@DIMS] (every dimension "
        "in N equal-width bins over its recorded range: continuous observations), "
        "labels[:A,B], A+B (the parts' keys together); round/grid/bins take a "
        ":obs suffix to drop the action; or a name the environment's profile declares "
        "(its abstractions), or module:function (trajectory table -> one integer key per row)",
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
    _add_fresh_arguments(p)
    p.set_defaults(handler=_handle)
    register_mc(subparsers)
    register_optimal(subparsers)


#: The defaults of --epsilon and --delta.
EPSILON, DELTA = 0.01, 0.05


def _add_fresh_arguments(p: argparse.ArgumentParser) -> None:
    """The options that run fresh episodes of the policy: --validate and --smc."""
    p.add_argument(
        "--validate",
        type=int,
        default=0,
        metavar="N",
        help="run N fresh episodes of the policy and score each candidate abstraction "
        "(generic and the environment's own) by how well its DTMC predicts them",
    )
    p.add_argument("--validate-seed", type=int, default=None, metavar="S", help=argparse.SUPPRESS)
    p.add_argument(
        "--smc",
        action="store_true",
        help="statistical model checking: estimate every property on fresh episodes with an "
        "(epsilon, delta) guarantee (Okamoto bound), and run --smc-test queries (SPRT)",
    )
    p.add_argument(
        "--epsilon", type=float, default=None, help=f"SMC half-width (default {EPSILON})"
    )
    p.add_argument(
        "--delta", type=float, default=None, help=f"SMC error probability (default {DELTA})"
    )
    p.add_argument(
        "--smc-test",
        action="append",
        default=[],
        metavar="Q",
        help="threshold query for the SPRT, e.g. 'P>=0.99 [G !\"violated\"]' (repeatable)",
    )
    p.add_argument(
        "--indifference",
        type=float,
        default=None,
        help="SPRT indifference half-width (default min(epsilon, θ/2, (1-θ)/2))",
    )
    p.add_argument("--smc-seed", type=int, default=None, metavar="S", help=argparse.SUPPRESS)


def _handle(args: argparse.Namespace) -> int:
    from ltlsafe.errors import ConfigError
    from ltlsafe.verify.pipeline import format_summary, verify_run
    from ltlsafe.verify.sampling.smc import SmcOptions

    if args.validate < 0:
        raise ConfigError(f"--validate: needs a number of episodes >= 0, got {args.validate}")
    given = {
        "--smc-test": bool(args.smc_test),
        "--epsilon": args.epsilon is not None,
        "--delta": args.delta is not None,
        "--indifference": args.indifference is not None,
    }
    for option, used in given.items():
        if used and not args.smc:
            raise ConfigError(f"{option} needs --smc (it sets statistical model checking)")
    smc = None
    if args.smc:  # checked here, before any chain is built
        epsilon = EPSILON if args.epsilon is None else args.epsilon
        delta = DELTA if args.delta is None else args.delta
        smc = SmcOptions(epsilon, delta, tuple(args.smc_test), args.smc_seed, args.indifference)
    if args.validate:
        from ltlsafe.config import load_run_config
        from ltlsafe.limits import check_recorded_episodes
        from ltlsafe.rollout.episodes import trajectory_width

        config = load_run_config(args.run)
        check_recorded_episodes("--validate", args.validate, *trajectory_width(config))
    result = verify_run(
        args.run,
        abstraction=args.abstraction,
        backends=(args.backend,),
        induced=args.induced,
        properties=args.prop,
        deterministic=args.deterministic,
        intervals=not args.no_intervals,
        policy=args.policy,
        validate=args.validate,
        validate_seed=args.validate_seed,
        smc=smc,
    )
    print(format_summary(result))
    return 0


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
    parser.add_argument("--backend", choices=BACKENDS, default="storm")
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
    from ltlsafe.verify.model import prism_io
    from ltlsafe.verify.properties.parser import PropertyError

    try:
        dtmc = prism_io.read_prism_explicit(args.tra, args.lab, args.srew or None)
        values = check(dtmc, list(args.prop), backend=args.backend)
    except PropertyError as exc:
        raise LtlsafeError(exc.one_line()) from None
    except LtlsafeError as exc:
        raise LtlsafeError(" ".join(str(exc).split())) from None
    # Print only once everything is checked: a failing property prints no partial output.
    for value in values:
        print(format_value(value))
    return 0


def register_optimal(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``optimal`` sub-command to an ``argparse`` sub-parsers object."""
    parser = subparsers.add_parser(
        "optimal",
        help="exact optimal reference policies (unconstrained and safe) on the environment model",
        description=(
            "Solve the environment's exact transition model by value/policy iteration: the "
            "policy maximising the discounted return at the config's gamma without the "
            "constraint, and the best policy that never violates the spec (on the product "
            "with the spec's automaton; where none exists, the best among those of least "
            "P(violation)); print each one's undiscounted expected steps, reward-structure "
            "totals and P(violation), checked exactly on its induced DTMC, and the least "
            "P(violation) of any policy."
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
        choices=BACKENDS,
        help="model checker of the exact evaluation (default builtin)",
    )
    parser.add_argument(
        "--json",
        action="store_true",
        help='print only {"unconstrained": {...}, "safe": {...}} (safe is null when no '
        'policy avoids violations with probability 1; inf as "inf")',
    )
    parser.set_defaults(handler=_handle_optimal)
    return parser


def _handle_optimal(args: argparse.Namespace) -> int:
    from ltlsafe.atomic import json_safe
    from ltlsafe.verify.optimal import compute_optimal, format_report, load_config

    config = load_config(args.config, args.overrides, args.spec)
    report = compute_optimal(config, backend=args.backend)
    print(json.dumps(json_safe(report.rows())) if args.json else format_report(report))
    return 0
