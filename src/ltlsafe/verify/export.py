"""A checked chain written for PRISM: explicit files, ``.pm``, and the properties to run.

``RUN/dtmc/`` holds, per chain (``trajectory``, ``induced``), PRISM's explicit files
(``.tra``, ``.lab``, one ``.<reward>.srew`` each, named by the ``# Reward structure``
header PRISM reads), a ``.props`` file of the checked properties, and, up to
:data:`PM_STATE_LIMIT` states, the chain in the PRISM language (``.pm``). Running PRISM on
them gives the toolkit's numbers:

* a non-uniform initial distribution gets a start state and rewritten properties
  (:mod:`ltlsafe.verify.start_state`: ``"init"``, every step bound and ``X`` stay right);
* several equally likely initial states are averaged: each property is written as
  ``filter(avg, φ, "init")`` (PRISM otherwise prints the range over the initial states);
* the ``.pm`` header and :func:`prism_commands` name the flags, ``-ex`` included: PRISM's
  default engine (MTBDD) is far slower to build such chains (docs/verify.md, "PRISM").
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ltlsafe import atomic
from ltlsafe.verify import prism_files
from ltlsafe.verify.backends.prism import FLAGS
from ltlsafe.verify.check import resolve_all
from ltlsafe.verify.dtmc import DTMC
from ltlsafe.verify.properties import Property
from ltlsafe.verify.start_state import needs_start_state, with_start_state

#: Largest chain written as PRISM-language text (one command per state; docs/design.md, "Model checking").
PM_STATE_LIMIT = 20_000


def prism_text(prop: Property, several_initial: bool) -> str:
    """A resolved property as a line of a ``.props`` file (averaged over ``init`` if needed)."""
    return f'filter(avg, {prop}, "init")' if several_initial else str(prop)


def prism_commands(stem: str, rewards: list[str], with_pm: bool) -> dict[str, str]:
    """The PRISM command lines for the files at ``stem`` (names relative to their folder)."""
    flags = " ".join(FLAGS)
    srew = "".join(f" -importstaterewards {stem}.{name}.srew" for name in rewards)
    out = {
        "explicit": f"prism -importtrans {stem}.tra -importlabels {stem}.lab{srew} "
        f"-dtmc {stem}.props {flags}"
    }
    if with_pm:
        out["pm"] = f"prism {stem}.pm {stem}.props {flags}"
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
    resolved = resolve_all(dtmc, list(props.values()))
    chain = dtmc
    added = needs_start_state(dtmc)
    if added:
        chain, resolved = with_start_state(dtmc, resolved)
    several = chain.initial_states.size > 1
    files = prism_files.write_prism_explicit(chain, stem)
    props_path = stem.parent / f"{stem.name}.props"
    lines = [f"// {name}\n{prism_text(p, several)}\n" for name, p in zip(props, resolved)]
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
        prism_files.write_prism_language(chain, pm, comment=comment)
        out["pm"] = pm.name
    else:
        out["pm"] = None
        out["pm_skipped"] = f"more than {PM_STATE_LIMIT} states: PRISM-language text omitted"
    return out
