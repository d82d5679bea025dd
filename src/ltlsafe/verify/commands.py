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
    """Add ``verify`` (and ``mc``, ``optimal`` from their ``*_command`` modules)."""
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
        "(observation, action)), round:D, "
        "grid:CELL[@DIMS], labels[:A,B], A+B (the parts' keys together); round/grid take a "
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
    from ltlsafe.verify.mc_command import register_mc
    from ltlsafe.verify.optimal_command import register_optimal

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
    from ltlsafe.verify.smc import SmcOptions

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
        from ltlsafe.train.evaluate import load_config, trajectory_width
        from ltlsafe.train.limits import check_recorded_episodes

        config = load_config(args.run)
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
