"""``ltlsafe train`` and ``ltlsafe evaluate``.

Heavy imports (torch, SB3) happen inside the handlers so ``ltlsafe --help`` stays fast.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(subparsers: Any) -> None:
    """Add the ``train`` and ``evaluate`` sub-commands."""
    from ltlsafe.config import describe_fields
    from ltlsafe.learners import ALGO_NAMES

    train = subparsers.add_parser(
        "train",
        help="train an agent under an LTL constraint (none | penalty | lagrangian | shield)",
        description=(
            f"Train a Stable-Baselines3 learner (algo: {', '.join(ALGO_NAMES)}; ppo by "
            "default) on a batched ltlsafe environment under an LTL constraint and write a "
            "run directory (config.json, run.json, progress.csv, model.zip)."
        ),
        epilog="config keys (YAML file and --set):\n" + describe_fields(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    train.add_argument("--config", metavar="FILE", help="YAML config file (keys below)")
    train.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config key (repeatable; dotted keys reach env_options, e.g. "
        "env_options.max_steps=100)",
    )
    train.add_argument(
        "--out", metavar="RUN_DIR", help="run directory (default runs/single/<env>-<mode>-s<seed>)"
    )
    train.add_argument(
        "--force",
        action="store_true",
        help="replace a run already in RUN_DIR (its model, eval/, dtmc/ and verify.json are "
        "removed first); without it such a folder is refused",
    )
    train.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    train.set_defaults(handler=_train)

    ev = subparsers.add_parser(
        "evaluate",
        help="evaluate a run into eval/trajectories.parquet and eval/summary.json",
        description=(
            "Run evaluation episodes of a trained run's model (or of another policy: random, "
            "or one of the environment's reference policies such as Serving Robots' "
            "heuristic) through the run's constraint layer; write eval/trajectories.parquet "
            "and eval/summary.json (eval/POLICY/ for a policy other than the model). "
            "model.zip is Stable-Baselines3's format, which unpickles Python objects: load "
            "only models from sources you trust."
        ),
    )
    ev.add_argument("run", metavar="RUN", help="run directory")
    ev.add_argument("--episodes", type=int, default=100, help="evaluation episodes (default 100)")
    group = ev.add_mutually_exclusive_group()
    group.add_argument(
        "--deterministic",
        dest="deterministic",
        action="store_true",
        default=True,
        help="greedy actions (default)",
    )
    group.add_argument(
        "--stochastic",
        dest="deterministic",
        action="store_false",
        help="sample actions from the policy",
    )
    ev.add_argument(
        "--seed", type=int, default=None, help="evaluation seed (default: the run's seed + 1000000)"
    )
    ev.add_argument(
        "--policy",
        default="model",
        metavar="NAME",
        help="who acts: model (default: the run's model.zip), random, or a reference policy "
        "of the environment (serving: heuristic); results of any policy but the model go to "
        "RUN/eval/NAME/",
    )
    ev.add_argument(
        "--random",
        dest="policy",
        action="store_const",
        const="random",
        help="the same as --policy random",
    )
    ev.add_argument(
        "--config",
        metavar="FILE",
        help="with a policy other than the model: create RUN from this config file first "
        "(refused when RUN holds a trained model or another config)",
    )
    ev.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="with --config: override a config key",
    )
    ev.set_defaults(handler=_evaluate)


def _train(args: argparse.Namespace) -> int:
    from ltlsafe.config import TrainConfig, apply_overrides

    if args.config:
        config = TrainConfig.load(args.config, args.overrides)
    else:
        config = TrainConfig.from_dict(apply_overrides({}, args.overrides))
    if args.no_progress:
        config = config.replace(progress_bar=False)
    out = (
        Path(args.out)
        if args.out
        else Path("runs") / "single" / f"{config.env}-{config.mode}-s{config.seed}"
    )
    config.check_environment()  # fail on a bad spec/option before importing torch
    from ltlsafe.train.run import sigterm_as_interrupt, train

    with sigterm_as_interrupt():
        result = train(config, out, force=args.force)
    lam = f", final λ {result.final_lambda:.4g}" if result.final_lambda is not None else ""
    shield = (
        f", {result.interventions} shield interventions ({result.shield_failures} failures)"
        if config.mode == "shield"
        else ""
    )
    print(
        f"trained {result.timesteps} steps in {result.seconds:.1f} s "
        f"({result.steps_per_second:.0f} steps/s){lam}{shield} -> {out}"
    )
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    import contextlib

    from ltlsafe.errors import ConfigError
    from ltlsafe.rundir import RunDir
    from ltlsafe.train.evaluate import evaluate, write_baseline_config

    config = None
    hold: contextlib.AbstractContextManager[object] = contextlib.nullcontext()
    if args.config:
        if args.policy == "model":
            raise ConfigError(
                "--config: only with --policy random or a reference policy (a trained run has "
                "its own config)"
            )
        from ltlsafe.config import TrainConfig

        config = TrainConfig.load(args.config, args.overrides)
        config.check_environment()  # before the folder (and its lock) is made
        # One hold over both steps: no other writer between the config and its evaluation.
        hold = RunDir(args.run).lock("evaluate")
    with hold:
        if config is not None:
            write_baseline_config(config, args.run)
        summary = evaluate(
            args.run,
            episodes=args.episodes,
            deterministic=args.deterministic,
            seed=args.seed,
            policy=args.policy,
        )
    m = summary["metrics"]
    reward = m["episode_reward"]
    lines = [
        f"{summary['episodes']} episodes ({summary['policy']}, mode {summary['mode']}): "
        f"reward {reward['mean']:.3f} [{reward['ci95'][0]:.3f}, {reward['ci95'][1]:.3f}], "
        f"completion {m['completion_rate']['rate']:.2%}, "
        f"violations/episode {m['violations_per_episode']['mean']:.3f}",
        f"wrote {RunDir(args.run, args.policy).trajectories} and summary.json",
    ]
    print("\n".join(lines))
    return 0
