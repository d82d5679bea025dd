"""Verify one run directory: DTMCs, default properties, backends, Monte Carlo, files.

:func:`verify_run` reads ``RUN/config.json`` and ``RUN/eval/trajectories.parquet``, builds the
DTMC of the trajectories under an abstraction (and, on request, the exact DTMC the policy
induces on the environment's transition model), checks the environment's default
properties (its profile's, plus the run's spec and any extra ones) with the chosen
backends, puts the Monte Carlo estimates of the same quantities and interval bounds beside
them, and returns a typed :class:`VerifyReport`. It writes

* ``RUN/verify.json`` — :meth:`VerifyReport.to_json`;
* ``RUN/dtmc/`` — PRISM explicit files (``trajectory.tra/.lab/.<reward>.srew``) and PRISM
  language (``trajectory.pm``, ``trajectory.props``); ``induced.*`` likewise.

Every file goes through :mod:`ltlsafe.atomic`. ``ltlsafe verify`` (:mod:`.commands`) only
parses its arguments and calls :func:`verify_run`.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ltlsafe.envs.profile import EnvProfile, find_profile, profile_names
from ltlsafe.errors import ConfigError, LtlsafeError
from ltlsafe.rollout.facts import RunFacts
from ltlsafe.rundir import RunDir
from ltlsafe.rundir.lock import holds_run_lock
from ltlsafe.verify.check.backends import BACKEND_CHOICES
from ltlsafe.verify.check.backends.prism import PM_STATE_LIMIT, write_dtmc_files
from ltlsafe.verify.properties.defaults import spec_label_atoms
from ltlsafe.verify.sampling.smc import SmcOptions
from ltlsafe.verify.summary import format_summary
from ltlsafe.verify.verify_report import ChainReport, VerifyReport, consistency

__all__ = [
    "BACKEND_CHOICES",
    "PM_STATE_LIMIT",
    "ChainReport",
    "VerifyReport",
    "format_summary",
    "resolve_backends",
    "verify_run",
    "write_dtmc_files",
]

#: Largest trajectory DTMC given interval bounds (robust value iteration per property).
INTERVAL_STATE_LIMIT = 500_000


@holds_run_lock("verify")  # one writer per run folder (not with write=False)
def verify_run(
    run_dir: str | Path,
    *,
    abstraction: str | None = None,
    backends: Sequence[str] = ("storm",),
    induced: bool = False,
    properties: Sequence[str] = (),
    deterministic: bool | None = None,
    intervals: bool = True,
    confidence: float = 0.95,
    write: bool = True,
    policy: str = "model",
    validate: int = 0,
    validate_seed: int | None = None,
    smc: SmcOptions | None = None,
) -> VerifyReport:
    """Verify one run directory; write ``verify.json`` and ``dtmc/``; return the report.

    Args:
        run_dir: the run (``config.json``, ``eval/trajectories.parquet``, ``model.zip``).
        abstraction: state abstraction for the trajectory DTMC (see
            :mod:`ltlsafe.verify.build.abstraction`); ``None`` = the run config's, else
            ``exact`` whatever the observations (on continuous ones it restates the sample,
            which the summary says, naming ``bins`` and ``--validate``).
        backends: ``storm``, ``prism``, ``builtin`` or ``all``.
        induced: also build and check the exact induced DTMC (environments with a model).
        properties: extra PRISM-syntax properties (named ``prop1``, ``prop2``, …).
        deterministic: induced DTMC under argmax (``True``) or the full distribution;
            ``None`` = as the evaluation ran (trajectory metadata).
        intervals: compute interval-DTMC bounds (Storm robust value iteration).
        confidence: level of every interval.
        write: write the files (``False`` only computes).
        policy: whose evaluation: ``model`` (the run's files) or the policy an evaluation
            ran with (``eval/<policy>/``: its trajectories, verify.json and dtmc/).
        validate: run this many fresh episodes of the policy and score every candidate
            abstraction's predictions on them (the ``validation`` block; 0 = no).
        validate_seed: seed of the validation episodes (default: the evaluation's + 2e6).
        smc: statistical model checking settings (the ``smc`` block), or ``None``.

    Raises:
        LtlsafeError: missing or malformed run files, an unknown abstraction or backend,
            an unparsable property, or a model checker that is not available.
    """
    from ltlsafe import __version__, atomic

    t_start = time.perf_counter()
    facts = _read_run(RunDir(run_dir, policy))
    abstraction = abstraction or str(facts.config.get("abstraction") or "exact")
    read_seconds = time.perf_counter() - t_start
    names = resolve_backends(backends)
    props = _properties(facts, properties)
    built, trajectory, skipped = _trajectory_chain(facts, abstraction, names, props)
    checked = {k: v for k, v in props.items() if k not in skipped}
    if intervals:
        trajectory.interval = _interval_block(built, checked, confidence, facts.horizon)
    mc = _monte_carlo(facts, checked, confidence)
    induced_report, induced_dtmc = None, None
    if induced:
        induced_dtmc, induced_report = _induced_chain(facts, deterministic, checked, names)
    report = VerifyReport(
        run=str(facts.run.root),
        env=facts.env,
        spec=facts.spec,
        abstraction=abstraction if _named(facts, abstraction) else built.abstraction.name,
        backends=names,
        horizon=facts.horizon,
        confidence=confidence,
        properties=checked,
        skipped=skipped,
        results=_results(checked, mc, trajectory, induced_report),
        monte_carlo={k: v.to_dict() for k, v in mc.items()},
        consistency=consistency(trajectory.values, mc, names[0]),
        trajectory=trajectory,
        induced=induced_report,
        timings={"read_seconds": read_seconds},
        ltlsafe_version=__version__,
        solvers=solver_settings(names),
    )
    if validate:
        report.validation = _validation(facts, checked, validate, validate_seed, names[0])
    if smc is not None:
        report.smc = _smc(facts, checked, smc)
    if write:
        dtmc_dir = facts.run.dtmc_dir
        dtmc_dir.mkdir(parents=True, exist_ok=True)
        trajectory.files = write_dtmc_files(built.dtmc, dtmc_dir / "trajectory", checked)
        if induced_report is not None and induced_dtmc is not None:
            usable = {k: v for k, v in checked.items() if k not in (induced_report.skipped or {})}
            induced_report.files = write_dtmc_files(induced_dtmc, dtmc_dir / "induced", usable)
        _remove_stale_files(dtmc_dir, [trajectory.files, (induced_report or trajectory).files])
    report.timings["total_seconds"] = time.perf_counter() - t_start
    if write:
        atomic.write_json(facts.run.verify, report.to_json())
    return report


def solver_settings(backends: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Backend → its precision settings (each backend module's ``SETTINGS``)."""
    from ltlsafe.verify.check.backends import load_backend

    return {name: dict(getattr(load_backend(name), "SETTINGS", {})) for name in backends}


def _safety_labels(facts: RunFacts) -> tuple[str, ...]:
    """The labels every chain of the run has (all false when never recorded)."""
    return tuple((facts.profile.safety_labels if facts.profile else ()) or facts.atoms)


def _monte_carlo(facts: RunFacts, checked: Mapping[str, str], confidence: float) -> dict[str, Any]:
    """Each checked property's Monte Carlo estimate: its text on every recorded episode."""
    from ltlsafe.verify.properties.trace_check import observed_estimates

    return observed_estimates(
        [facts.trajectories],
        checked,
        rewards=facts.profile.rewards if facts.profile else {},
        safety_labels=_safety_labels(facts),
        confidence=confidence,
    )


def _remove_stale_files(dtmc_dir: Path, written: Sequence[Mapping[str, Any] | None]) -> None:
    """Remove the files of ``dtmc/`` this verification did not write (an earlier
    ``--induced`` chain, say): the run folder must agree with its verify.json."""
    keep: set[str] = set()
    for files in written:
        files = files or {}
        keep.update(str(files[k]) for k in ("tra", "lab", "props", "pm") if files.get(k))
        keep.update(str(name) for name in (files.get("srew") or {}).values())
    for path in dtmc_dir.iterdir():
        if path.is_file() and not path.is_symlink() and path.name not in keep:
            path.unlink()


def _named(facts: RunFacts, abstraction: str) -> str | None:
    """The form of an abstraction named in the environment's profile, or ``None``."""
    named = facts.profile.abstractions if facts.profile else {}
    return named.get(abstraction) if isinstance(abstraction, str) else None


def _abstraction_form(facts: RunFacts, abstraction: Any) -> Any:
    """The abstraction to build: a profile's name resolved to its form, else as given.

    Raises:
        ConfigError: an unknown form; the message also lists the environment's names.
    """
    from ltlsafe.verify.build.abstraction import parse_abstraction

    form = _named(facts, abstraction) or abstraction
    try:
        parse_abstraction(form)
    except ConfigError as exc:
        names = ", ".join(facts.profile.abstractions) if facts.profile else ""
        if not names:
            raise
        raise ConfigError(f"{exc}; or a name of {facts.env}'s: {names}") from None
    return form


def _atoms(facts: RunFacts) -> tuple[str, ...] | None:
    """The spec's atoms (for the ``labels`` abstraction), or ``None`` when it does not compile."""
    if not facts.spec:
        return None
    from ltlsafe.logic import compile as compile_spec

    try:
        return tuple(compile_spec(facts.spec).atoms)
    except LtlsafeError:
        return None


def _validation(
    facts: RunFacts, checked: Mapping[str, str], episodes: int, seed: int | None, backend: str
) -> dict[str, Any]:
    from ltlsafe.verify.sampling.validation import validate_run

    return validate_run(facts, checked, episodes, seed, backend=backend, atoms=_atoms(facts))


def _smc(facts: RunFacts, checked: Mapping[str, str], options: SmcOptions) -> dict[str, Any]:
    from ltlsafe.verify.sampling.smc import smc_for_run

    return smc_for_run(facts, checked, options)


# ---------------------------------------------------------------------- the run's facts
def _check_policy_name(policy: str, profile: EnvProfile) -> None:
    """Refuse ``--policy NAME`` that no evaluation of this environment can have run."""
    known = ["model", "random", *profile.reference_policies]
    if policy not in known:
        raise ConfigError(
            f"--policy: environment {profile.name!r} has no policy {policy!r} to evaluate; "
            f"its evaluations are by: {', '.join(known)}"
        )


def _read_run(run: RunDir) -> RunFacts:
    from ltlsafe.rundir.trajectories import read_trajectories

    config = run.read_config()
    env = str(config.get("env") or "")
    profile = find_profile(env)
    if not run.trajectories.is_file() and profile is not None:
        _check_policy_name(run.policy, profile)  # before a hint to run an impossible evaluate
    df, metadata = read_trajectories(run.require_trajectories())
    env = env or str(metadata.get("env_id") or "")
    profile = profile or find_profile(env)
    spec = metadata.get("spec") or config.get("spec") or (profile.default_spec if profile else "")
    options = profile.core_options(config) if profile else config.get("env_options") or {}
    fallback = int(options.get("max_steps", options.get("step_limit", 200)))
    horizon = profile.horizon(options) if profile is not None else fallback
    atoms = spec_label_atoms(profile, str(spec), df.dtypes)
    return RunFacts(run, config, df, metadata, env, profile, str(spec) or None, horizon, atoms)


def resolve_backends(requested: Sequence[str]) -> list[str]:
    """The backend names to use (``all`` = every one available here), without repeats.

    Raises:
        ConfigError: An unknown backend name.
    """
    names: list[str] = []
    for name in requested:
        if name not in BACKEND_CHOICES:
            raise ConfigError(f"backend {name!r} is unknown; allowed: {', '.join(BACKEND_CHOICES)}")
        if name == "all":
            from ltlsafe.verify import available_backends

            names += list(available_backends())
        else:
            names.append(name)
    return list(dict.fromkeys(names))


def _properties(facts: RunFacts, extra: Sequence[str]) -> dict[str, str]:
    """Name → text of the default properties plus ``extra``."""
    from ltlsafe.verify.properties.defaults import default_properties
    from ltlsafe.verify.properties.parser import parse_property

    named = default_properties(
        facts.profile, spec=facts.spec, horizon=facts.horizon, atoms=facts.atoms
    )
    props = {p.name: p.text for p in named}
    for i, text in enumerate(extra, start=1):
        parse_property(text)  # a user's typo is an error, not a silent skip
        props[f"{_USER_PROPERTY}{i}"] = text
    return props


#: Name prefix of the properties given with ``--prop`` (``prop1``, ``prop2``, …).
_USER_PROPERTY = "prop"


def _is_user_property(name: str) -> bool:
    """A ``--prop`` property: one the user asked for, which is never skipped silently."""
    return name.startswith(_USER_PROPERTY) and name[len(_USER_PROPERTY) :].isdigit()


# ---------------------------------------------------------------------- the chains
def _check_all(
    dtmc: Any, props: Mapping[str, str], backends: Sequence[str]
) -> tuple[dict[str, dict[str, float]], dict[str, float], dict[str, str]]:
    """Values per backend and property, seconds per backend, and skipped properties.

    A default property that does not resolve on this chain (a label it lacks) is skipped
    with the reason; a ``--prop`` property that does not is an error (exit status 2).

    Raises:
        LabelError: A ``--prop`` property names a label the chain does not have.
        ConfigError: A ``--prop`` property does not resolve otherwise (a reward name).
    """
    from ltlsafe.errors import LabelError
    from ltlsafe.verify import check
    from ltlsafe.verify.check import resolve_all

    usable: dict[str, str] = {}
    skipped: dict[str, str] = {}
    for name, text in props.items():
        try:
            resolve_all(dtmc, [text])
        except LtlsafeError as exc:
            reason = str(exc).splitlines()[0]
            if _is_user_property(name):
                if isinstance(exc, LabelError):  # its message quotes the property
                    raise LabelError(f"--prop: {reason}") from None
                raise ConfigError(f"--prop {text!r}: {reason}") from None
            if name == "spec" and "no_violation" in props:
                # Any spec's monitor verdict is checkable: say where the value is.
                reason += (
                    "; no_violation, the chance the spec's monitor never reports a "
                    "violation, is its value over the episode"
                )
            skipped[name] = reason
            continue
        usable[name] = text
    values: dict[str, dict[str, float]] = {}
    seconds: dict[str, float] = {}
    for backend in backends:
        t0 = time.perf_counter()
        result = check(dtmc, list(usable.values()), backend=backend)
        seconds[backend] = time.perf_counter() - t0
        values[backend] = dict(zip(usable, result))
    return values, seconds, skipped


def _trajectory_chain(
    facts: RunFacts, abstraction: str, backends: Sequence[str], props: Mapping[str, str]
) -> tuple[Any, ChainReport, dict[str, str]]:
    """The trajectory DTMC, its report, and the properties that did not resolve on it."""
    from ltlsafe.verify.build.abstraction import continuous_observations
    from ltlsafe.verify.build.from_trajectories import build_dtmc_from_trajectories

    profile = facts.profile
    built = build_dtmc_from_trajectories(
        facts.trajectories,
        _abstraction_form(facts, abstraction),
        atoms=_atoms(facts),
        validate=False,
        rewards=profile.rewards if profile else None,
        safety_labels=_safety_labels(facts),
    )
    # A fact of the sample, for the summary's advice when the chain restates it.
    built.info["continuous_observations"] = continuous_observations(facts.trajectories)
    values, seconds, skipped = _check_all(built.dtmc, props, backends)
    return built, ChainReport(built.info, values, seconds), skipped


def _interval_block(
    built: Any, checked: Mapping[str, str], confidence: float, horizon: int
) -> dict[str, Any]:
    """Interval-DTMC bounds of the checked probabilities, or why there are none.

    Only probabilities (``P=?``) get bounds. The interval model lets "nature" pick any row
    inside the boxes, including rows that nearly close a loop, so the maximum of an expected
    total runs away (10^5 steps on 20-step episodes, and seconds of robust value iteration
    per property); bounding the total over the first ``horizon`` steps instead is finite
    but measures another quantity than the point value beside it. Totals keep their Monte
    Carlo interval.
    """
    from ltlsafe.verify.check.intervals import interval_bounds

    if built.dtmc.n_states > INTERVAL_STATE_LIMIT:
        return {"error": f"more than {INTERVAL_STATE_LIMIT} states: skipped"}
    probabilities = {k: t for k, t in checked.items() if t.lstrip().startswith("P")}
    t0 = time.perf_counter()
    from tqdm import tqdm

    # disable=None: a bar on a terminal only (robust value iteration can take a while).
    with tqdm(total=len(probabilities), desc="interval bounds", leave=False, disable=None) as bar:
        try:
            result = interval_bounds(
                built.dtmc,
                list(probabilities.values()),
                confidence=confidence,
                initial_counts=np.rint(built.dtmc.initial * built.episodes),
                progress=lambda done: bar.update(done - bar.n),
            )
        except (LtlsafeError, RuntimeError, ImportError) as exc:
            return {"error": str(exc)}
    names = list(probabilities)
    out: dict[str, Any] = {
        "bounds": {
            k: list(b)
            for i, (k, b) in enumerate(zip(names, result.bounds))
            if i not in result.not_converged
        },
        "seconds": time.perf_counter() - t0,
        "iterations": result.iterations,
        "method": "per-row Bonferroni-Wilson intervals on observed transitions and "
        "on the initial distribution, Storm robust value iteration (min/max); probabilities "
        "only (an interval model's maximum of an expected total runs away)",
    }
    if result.not_converged:
        out["not_converged"] = {
            names[i]: f"robust value iteration did not converge within {result.iterations} "
            "iterations (near-closed loops in the interval model): no bound"
            for i in result.not_converged
        }
    return out


def _induced_chain(
    facts: RunFacts,
    deterministic: bool | None,
    checked: Mapping[str, str],
    backends: Sequence[str],
) -> tuple[Any, ChainReport]:
    """The exact induced DTMC of the run's policy and its report."""
    from ltlsafe.verify.build.induced import InducedError
    from ltlsafe.verify.build.run_chain import run_chain

    profile, config, run = facts.profile, facts.config, facts.run
    options = profile.core_options(config) if profile is not None else {}
    if profile is None or not profile.model_available(options):
        with_model = [n for n in profile_names() if (p := find_profile(n)) and p.has_model]
        raise InducedError(
            f"--induced needs an environment with a transition model "
            f"({', '.join(with_model) or 'none registered'}, a Gymnasium environment with a "
            f"P table or transition matrix, or a config model hook); this run's env is "
            f"{facts.env!r}"
        )
    if deterministic is None:
        deterministic = bool(facts.metadata.get("deterministic", False))
    result = run_chain(profile, config, run, str(facts.spec or ""), deterministic)
    values, seconds, skipped = _check_all(result.dtmc, checked, backends)
    return result.dtmc, ChainReport(result.info, values, seconds, skipped=skipped)


def _results(
    checked: Mapping[str, str],
    mc: Mapping[str, Any],
    trajectory: ChainReport,
    induced: ChainReport | None,
) -> dict[str, dict[str, Any]]:
    """Per property: its text, Monte Carlo estimate, and values on each chain."""
    results: dict[str, dict[str, Any]] = {}
    bounds = trajectory.bounds()
    for name, text in checked.items():
        entry: dict[str, Any] = {
            "text": text,
            "mc": mc[name].to_dict() if name in mc else None,
            "trajectory": {b: trajectory.values[b][name] for b in trajectory.values},
        }
        if name in bounds:
            entry["trajectory"]["interval"] = bounds[name]
        if induced is not None:
            entry["induced"] = {b: v[name] for b, v in induced.values.items() if name in v}
        results[name] = entry
    return results
