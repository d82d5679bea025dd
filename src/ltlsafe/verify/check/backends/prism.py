"""PRISM as an external program: write explicit files, run ``prism``, parse ``Result:`` lines.

The chain goes to PRISM as explicit ``.tra``/``.lab``/``.srew`` files read by PRISM's
explicit engine (``-ex``), never as PRISM-language text, which PRISM's default engine builds
far more slowly (docs/design.md, "Model checking"; figures in BENCHMARKS.md).

Solver settings (:data:`SETTINGS`, recorded in ``verify.json``): explicit engine,
Gauss–Seidel, **absolute** stopping criterion ``-epsilon 1e-10`` and ``-maxiters`` of
:data:`MAXITERS`. PRISM's defaults (relative 1e-6, 10,000 iterations) fail on slow-mixing
chains ("did not converge within 10000 iterations" on a 101-state reflecting walk), and even
``-epsilon 1e-10`` *relative* stops early there (true relative error 4e-7 to 3.6e-6);
``-absolute`` reached 4e-11 against Storm and the builtin solver.

Reward structures are imported in a fixed order and referred to by index (``R{1}``).
Several equally likely initial states are averaged with ``filter(avg, ·, "init")``; any
other initial distribution gets a start state and rewritten properties
(:mod:`ltlsafe.verify.model.start_state`), which keeps ``"init"``, every step bound and ``X``
(as PRISM's LTL form ``X X φ``) exact.

Files for people (:func:`write_dtmc_files`, what ``ltlsafe verify`` writes into
``RUN/dtmc/``): per chain, the explicit files with ``# Reward structure`` headers (so PRISM
reads the reward names), a ``.props`` file of the checked properties, and, up to
:data:`PM_STATE_LIMIT` states, the chain in the PRISM language (``.pm``), with the command
lines that give the toolkit's numbers (:func:`prism_commands`, the flags above).

Where PRISM is: ``$LTLSAFE_PRISM`` (the ``prism`` launcher, or the unpacked ``prism-dist``
folder), else ``prism`` on PATH. The tests run this module against the real PRISM when one
is found (``.ci/run`` unpacks the PRISM distribution CI provides) and against a fake
``prism`` script for the command line and the parser's edge cases.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ltlsafe import atomic
from ltlsafe.errors import LtlsafeError
from ltlsafe.verify.model import prism_io
from ltlsafe.verify.model.dtmc import DTMC
from ltlsafe.verify.model.start_state import add_start_state, needs_start_state
from ltlsafe.verify.properties.parser import Property, RewardQuery, resolve

EPSILON = "1e-10"
"""PRISM's convergence threshold (``-epsilon``), absolute (``-absolute``)."""

MAXITERS = 10_000_000
"""PRISM's iteration limit (``-maxiters``); its default, 10,000, fails on slow chains."""

FLAGS = ("-ex", "-gs", "-absolute", "-epsilon", EPSILON, "-maxiters", str(MAXITERS))
"""The solver flags of every PRISM run."""

SETTINGS: dict[str, Any] = {
    "engine": "explicit (-ex)",
    "method": "Gauss-Seidel (-gs)",
    "criterion": "absolute (-absolute)",
    "epsilon": float(EPSILON),
    "maxiters": MAXITERS,
    "flags": " ".join(FLAGS),
}
"""What ``verify.json`` records about this backend's precision."""

TIMEOUT_SECONDS = 3600
"""Give up on one PRISM run after this long."""


class PrismNotAvailable(LtlsafeError, FileNotFoundError):
    """No ``prism`` executable on PATH."""


class PrismError(LtlsafeError, RuntimeError):
    """PRISM ran but reported an error or printed no result for a property."""


def prism_executable() -> str | None:
    """The ``prism`` launcher to run, or None.

    ``$LTLSAFE_PRISM`` wins when set: the launcher itself, or a folder holding
    ``bin/prism`` (the unpacked ``prism-dist``); a setting that names nothing runnable
    means no PRISM (rather than silently another one on PATH). Else ``prism`` on PATH.
    """
    override = os.environ.get("LTLSAFE_PRISM")
    if override:
        path = Path(override)
        if path.is_dir():
            path = path / "bin" / "prism"
        return str(path) if path.is_file() and os.access(path, os.X_OK) else None
    return shutil.which("prism")


def is_available() -> bool:
    """Whether a ``prism`` executable can be found."""
    return prism_executable() is not None


def prism_property(
    prop: Property, reward_index: Mapping[str, int] | None, several_initial: bool
) -> str:
    """A resolved property in PRISM syntax, averaged over ``init`` if needed.

    Rewards are referred to by index (``R{1}``) when ``reward_index`` is given (files
    without reward headers), else by name (files whose ``.srew`` headers name them).
    """
    if isinstance(prop, RewardQuery) and reward_index is not None:
        assert prop.reward is not None  # internal: resolve() names it
        named = f'R{{"{prop.reward}"}}'
        text = str(prop).replace(named, f"R{{{reward_index[prop.reward]}}}", 1)
    else:
        text = str(prop)
    return f'filter(avg, {text}, "init")' if several_initial else text


def command(executable: str, tra: Path, lab: Path, srew: Sequence[Path], props: Path) -> list[str]:
    """The PRISM command line: explicit import, explicit engine, :data:`FLAGS`."""
    cmd = [executable, "-importtrans", str(tra), "-importlabels", str(lab)]
    for path in srew:
        cmd += ["-importstaterewards", str(path)]
    cmd += ["-dtmc", str(props), *FLAGS]
    return cmd


_RESULT = re.compile(r"^Result:\s*(\S+)", re.MULTILINE)
_ERROR = re.compile(r"^Error:\s*(.*)$", re.MULTILINE)


def parse_results(output: str, expected: int) -> list[float]:
    """The values of PRISM's ``Result:`` lines, in order (``Infinity`` → inf).

    Raises:
        PrismError: if PRISM printed an error or not exactly ``expected`` results.
    """
    error = _ERROR.search(output)
    if error:
        raise PrismError(f"PRISM reported an error: {error.group(1).strip()}")
    found = _RESULT.findall(output)
    if len(found) != expected:
        tail = " | ".join(output.strip().splitlines()[-3:])
        raise PrismError(f"PRISM printed {len(found)} result(s), expected {expected}: {tail!r}")
    values = []
    for token in found:
        word = token.lower()
        if word in ("infinity", "inf", "+infinity"):
            values.append(float("inf"))
        elif word == "true" or word == "false":
            raise PrismError(f"PRISM returned a Boolean {token!r} for a numerical query")
        elif "/" in token:  # exact mode prints rationals
            num, den = token.split("/", 1)
            values.append(float(num) / float(den))
        else:
            try:
                values.append(float(token))
            except ValueError:
                raise PrismError(f"cannot read PRISM's result {token!r}") from None
    return values


def check(dtmc: DTMC, properties: Sequence[Property]) -> list[float]:
    """Write the explicit files to a temporary folder, run PRISM once, parse the results.

    Raises:
        PrismNotAvailable: no PRISM found (:func:`prism_executable`).
        PrismError: PRISM failed (its first ``Error:`` line is the message).
    """
    executable = prism_executable()
    if executable is None:
        raise PrismNotAvailable(
            "PRISM is not installed (no `prism` on PATH, and $LTLSAFE_PRISM names no PRISM "
            "launcher or prism-dist folder); use --backend storm or builtin"
        )
    if needs_start_state(dtmc):
        # The .lab file holds a set of initial states: add a start state that moves with
        # the initial probabilities, and rewrite the properties so their values stay exact.
        dtmc, properties = add_start_state(dtmc, properties)
    several = dtmc.initial_states.size > 1
    with tempfile.TemporaryDirectory(prefix="ltlsafe-prism-") as tmp:
        files = prism_io.write_prism_explicit(dtmc, Path(tmp) / "model", headers=False)
        reward_index = {name: i + 1 for i, name in enumerate(files.srew)}
        props = Path(tmp) / "model.props"
        props.write_text(
            "".join(prism_property(p, reward_index, several) + "\n" for p in properties)
        )
        cmd = command(executable, files.tra, files.lab, list(files.srew.values()), props)
        try:
            done = subprocess.run(
                cmd, capture_output=True, text=True, timeout=TIMEOUT_SECONDS, check=False
            )
        except OSError as exc:
            raise PrismNotAvailable(f"cannot run {executable}: {exc}") from None
        except subprocess.TimeoutExpired:
            raise PrismError(f"PRISM did not finish within {TIMEOUT_SECONDS} s") from None
    output = done.stdout + "\n" + done.stderr
    values = parse_results(output, len(properties))
    if done.returncode != 0:
        raise PrismError(f"PRISM exited with status {done.returncode}")
    return values


# --- files for people: what `ltlsafe verify` writes into RUN/dtmc/ --------------------------

#: Largest chain written as PRISM-language text (one command per state; docs/design.md, "Model checking").
PM_STATE_LIMIT = 20_000


def prism_commands(stem: str, rewards: list[str], with_pm: bool) -> dict[str, str]:
    """The PRISM command lines for the files at ``stem`` (names relative to their folder):
    the :func:`command` this backend runs, and the one for the ``.pm`` file."""
    srew = [Path(f"{stem}.{name}.srew") for name in rewards]
    explicit = command(
        "prism", Path(f"{stem}.tra"), Path(f"{stem}.lab"), srew, Path(f"{stem}.props")
    )
    out = {"explicit": " ".join(explicit)}
    if with_pm:
        out["pm"] = " ".join(["prism", f"{stem}.pm", f"{stem}.props", *FLAGS])
    return out


def write_dtmc_files(dtmc: DTMC, stem: Path, props: Mapping[str, str]) -> dict[str, Any]:
    """PRISM explicit + language files of ``dtmc`` and ``props`` at ``stem``; what was written.

    Args:
        dtmc: the checked chain.
        stem: path prefix (``RUN/dtmc/trajectory``).
        props: name → property text (the properties that resolved on this chain).

    Returns:
        File names, whether a start state was added, and the PRISM commands to run.
    """
    resolved = [resolve(p, list(dtmc.labels), list(dtmc.rewards)) for p in props.values()]
    chain = dtmc
    added = needs_start_state(dtmc)
    if added:
        chain, resolved = add_start_state(dtmc, resolved)
    several = chain.initial_states.size > 1
    files = prism_io.write_prism_explicit(chain, stem)
    props_path = stem.parent / f"{stem.name}.props"
    lines = [f"// {name}\n{prism_property(p, None, several)}\n" for name, p in zip(props, resolved)]
    atomic.write_text(props_path, "".join(lines))
    with_pm = chain.n_states <= PM_STATE_LIMIT
    commands = prism_commands(stem.name, list(files.srew), with_pm)
    out: dict[str, Any] = {
        "tra": files.tra.name,
        "lab": files.lab.name,
        "srew": {k: v.name for k, v in files.srew.items()},
        "props": props_path.name,
        "start_state_added": bool(added),
        "averaged_over_init": bool(several),
        "prism_commands": commands,
    }
    if with_pm:
        pm = stem.with_suffix(".pm")
        comment = (
            "Check with PRISM's explicit engine; the default (MTBDD) engine takes minutes to\n"
            "build a chain of a few thousand states from this file:\n"
            f"  {commands['pm']}\n"
            "About 100x faster to build, the explicit files next to this one:\n"
            f"  {commands['explicit']}\n"
            "(-absolute -epsilon 1e-10 -maxiters: PRISM's default relative 1e-6 stopping rule\n"
            "stops early on slow-mixing chains.)"
        )
        if added:
            comment += (
                "\nState 0 is an added start state (label ltlsafe_start) that moves with the\n"
                'initial distribution; ltlsafe_init marks the original initial states ("init"\n'
                "in the properties as given), and the .props bounds count its extra step."
            )
        prism_io.write_prism_language(chain, pm, comment=comment)
        out["pm"] = pm.name
    else:
        out["pm"] = None
        out["pm_skipped"] = f"more than {PM_STATE_LIMIT} states: PRISM-language text omitted"
    return out
