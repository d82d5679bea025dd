"""PRISM as an external program: write explicit files, run ``prism``, parse ``Result:`` lines.

The chain goes to PRISM as explicit ``.tra``/``.lab``/``.srew`` files (imported in 0.8 s at
10^5 states, REFERENCE.md), never as PRISM-language text. PRISM runs with its explicit
engine, Gauss–Seidel and ``-epsilon 1e-10``: its default stopping rule (1e-6 between
iterations) leaves ~1e-4 true relative error, too much to compare backends.

Reward structures are imported in a fixed order and referred to by index (``R{1}``), so
the ``.srew`` files are written without name headers, which older PRISM versions would not
read. Not verified against a real PRISM here: that PRISM accepts ``-importstaterewards``
more than once is taken from its manual. Several initial
states are averaged with ``filter(avg, ·, "init")``, matching the uniform initial
distribution the ``.lab`` file stands for; any other initial distribution gets a start
state and rewritten properties (:func:`ltlsafe.verify.properties.from_start_state`).

PRISM is not installed on the development machines; the tests run this module against a
fake ``prism`` script that checks the command line and prints canned results, which tests
the file writing, the command and the parser — not PRISM's numerics.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ltlsafe.errors import LtlsafeError
from ltlsafe.verify.dtmc import DTMC
from ltlsafe.verify.prism_files import write_prism_explicit
from ltlsafe.verify.properties import Property, RewardQuery, from_start_state

START_LABEL = "ltlsafe_start"
"""Label of the start state added for a non-uniform initial distribution."""

EPSILON = "1e-10"
"""PRISM's convergence threshold (``-epsilon``)."""

TIMEOUT_SECONDS = 3600
"""Give up on one PRISM run after this long."""


class PrismNotAvailable(LtlsafeError, FileNotFoundError):
    """No ``prism`` executable on PATH."""


class PrismError(LtlsafeError, RuntimeError):
    """PRISM ran but reported an error or printed no result for a property."""


def prism_executable() -> str | None:
    """Path of the ``prism`` on PATH (``$LTLSAFE_PRISM`` overrides), or None."""
    override = os.environ.get("LTLSAFE_PRISM")
    if override:
        return override if Path(override).exists() else None
    return shutil.which("prism")


def is_available() -> bool:
    """Whether a ``prism`` executable can be found."""
    return prism_executable() is not None


def prism_property(prop: Property, reward_index: dict[str, int], several_initial: bool) -> str:
    """A resolved property in PRISM syntax, rewards by index, averaged over ``init`` if needed."""
    if isinstance(prop, RewardQuery):
        assert prop.reward is not None  # internal: resolve() names it
        named = f'R{{"{prop.reward}"}}'
        text = str(prop).replace(named, f"R{{{reward_index[prop.reward]}}}", 1)
    else:
        text = str(prop)
    return f'filter(avg, {text}, "init")' if several_initial else text


def command(executable: str, tra: Path, lab: Path, srew: Sequence[Path], props: Path) -> list[str]:
    """The PRISM command line: explicit import, explicit engine, tight precision."""
    cmd = [executable, "-importtrans", str(tra), "-importlabels", str(lab)]
    for path in srew:
        cmd += ["-importstaterewards", str(path)]
    cmd += ["-dtmc", str(props), "-ex", "-gs", "-epsilon", EPSILON]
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
        PrismNotAvailable: no ``prism`` on PATH.
        PrismError: PRISM failed.
    """
    executable = prism_executable()
    if executable is None:
        raise PrismNotAvailable(
            "PRISM is not installed (no `prism` on PATH); use --backend storm or builtin"
        )
    support = dtmc.initial[dtmc.initial_states]
    if not np.allclose(support, support[0], rtol=0, atol=1e-12):
        # The .lab file holds a set of initial states: add a start state that moves with
        # the initial probabilities, and rewrite the properties so their values stay exact.
        if START_LABEL in dtmc.labels:
            raise PrismError(f"label {START_LABEL!r} is reserved by the prism backend")
        properties = [from_start_state(p, START_LABEL) for p in properties]
        dtmc = dtmc.with_start_state()
        dtmc.labels[START_LABEL] = np.arange(dtmc.n_states) == 0
    several = dtmc.initial_states.size > 1
    with tempfile.TemporaryDirectory(prefix="ltlsafe-prism-") as tmp:
        files = write_prism_explicit(dtmc, Path(tmp) / "model", headers=False)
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
