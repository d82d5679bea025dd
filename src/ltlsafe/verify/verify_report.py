"""What one verification found: :class:`VerifyReport` (the content of ``verify.json``), its
per-chain :class:`ChainReport`, and the :func:`consistency` check of a chain against the
Monte Carlo estimates of the episodes it was built from.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["CONSISTENCY_TOLERANCE", "ChainReport", "VerifyReport", "consistency"]


@dataclass
class ChainReport:
    """What was built and checked for one DTMC (the trajectory chain or the induced one).

    Attributes:
        dtmc: Facts about the chain (states, transitions, build seconds, …).
        values: Backend → property name → value (``inf`` where infinite).
        check_seconds: Backend → seconds spent checking.
        interval: Interval bounds ``{"bounds": {name: [low, high]}, "seconds", "method"}`` or
            ``{"error": reason}`` (trajectory chains only; ``None`` when not computed).
        skipped: Property name → why it did not resolve on this chain (induced chains).
        files: The PRISM files written (``None`` until written).
    """

    dtmc: dict[str, Any]
    values: dict[str, dict[str, float]]
    check_seconds: dict[str, float]
    interval: dict[str, Any] | None = None
    skipped: dict[str, str] | None = None
    files: dict[str, Any] | None = None

    def bounds(self) -> dict[str, list[float]]:
        """Property name → ``[low, high]`` interval bounds (empty when none were computed)."""
        return dict((self.interval or {}).get("bounds", {}))

    def to_json(self) -> dict[str, Any]:
        """The chain's block of ``verify.json``."""
        out: dict[str, Any] = {
            "dtmc": self.dtmc,
            "values": self.values,
            "check_seconds": self.check_seconds,
        }
        if self.interval is not None:
            out["interval"] = self.interval
        if self.skipped is not None:
            out["skipped"] = self.skipped
        if self.files is not None:
            out["files"] = self.files
        return out


@dataclass
class VerifyReport:
    """The verification of one run (the content of ``verify.json``).

    Attributes:
        run: The run directory.
        env: The environment name (config ``env``).
        spec: The run's LTL spec.
        abstraction: The abstraction of the trajectory DTMC.
        backends: The model checkers used.
        horizon: The step limit (the ``k`` of bounded properties).
        confidence: Level of every interval.
        properties: Name → PRISM text of every checked property, in order.
        skipped: Name → why a property did not resolve on the trajectory DTMC.
        results: Name → ``{"text", "mc", "trajectory": {backend: value, "interval"},
            "induced": {backend: value}}`` (``induced`` only when built).
        monte_carlo: Property name → its Monte Carlo estimate on the recorded episodes
            ``{value, low, high, n, method, confidence}`` (the property's text on each
            episode, :mod:`ltlsafe.verify.properties.trace_check`).
        consistency: Whether the trajectory DTMC's values lie in those intervals
            (:func:`consistency`).
        trajectory: The trajectory chain.
        induced: The exact induced chain, or ``None``.
        timings: ``read_seconds`` and ``total_seconds``.
        ltlsafe_version: The package version that verified.
        solvers: Backend → its precision settings (PRISM's flags, Storm's and builtin's
            stopping rules).
        validation: The abstractions scored on fresh episodes (``--validate N``:
            :func:`ltlsafe.verify.sampling.validation.validate_abstractions`), or ``None``.
        smc: Statistical model checking on fresh episodes (``--smc``:
            :func:`ltlsafe.verify.sampling.smc.run_smc`), or ``None``.
    """

    run: str
    env: str
    spec: str | None
    abstraction: str
    backends: list[str]
    horizon: int
    confidence: float
    properties: dict[str, str]
    skipped: dict[str, str]
    results: dict[str, dict[str, Any]]
    monte_carlo: dict[str, dict[str, Any]]
    trajectory: ChainReport
    consistency: dict[str, Any] = field(default_factory=dict)
    induced: ChainReport | None = None
    timings: dict[str, float] = field(default_factory=dict)
    ltlsafe_version: str = ""
    solvers: dict[str, dict[str, Any]] = field(default_factory=dict)
    validation: dict[str, Any] | None = None
    smc: dict[str, Any] | None = None

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> VerifyReport:
        """The report of a ``verify.json`` document read back (:func:`ltlsafe.rundir.read_json_object`)."""
        fields = dict(data)
        fields["trajectory"] = ChainReport(**fields["trajectory"])
        if fields.get("induced") is not None:
            fields["induced"] = ChainReport(**fields["induced"])
        return cls(**fields)

    def to_json(self) -> dict[str, Any]:
        """The ``verify.json`` document (infinite values stay floats; the writer encodes them)."""
        return {
            "run": self.run,
            "env": self.env,
            "spec": self.spec,
            "abstraction": self.abstraction,
            "backends": self.backends,
            "horizon": self.horizon,
            "confidence": self.confidence,
            "properties": self.properties,
            "skipped": self.skipped,
            "results": self.results,
            "monte_carlo": self.monte_carlo,
            "consistency": self.consistency,
            "trajectory": self.trajectory.to_json(),
            "induced": None if self.induced is None else self.induced.to_json(),
            "timings": self.timings,
            "ltlsafe_version": self.ltlsafe_version,
            "solvers": self.solvers,
            "validation": self.validation,
            "smc": self.smc,
        }


#: Slack of the consistency check, relative to max(1, |value|): the solvers' precision.
CONSISTENCY_TOLERANCE = 1e-6


def consistency(
    values: Mapping[str, Mapping[str, float]], mc: Mapping[str, Any], backend: str
) -> dict[str, Any]:
    """Whether the trajectory DTMC's values lie in the Monte Carlo intervals of the very
    episodes it was built from.

    A chain that restates its sample (every step its own state) gives the sample's own
    values; merging states that behave differently (a non-Markov abstraction) moves
    probabilities off them. A value outside its interval is such a case: the block lists
    them, and ``ltlsafe verify`` prints a warning.
    """
    outside: dict[str, dict[str, float]] = {}
    checked = 0
    for name, value in values.get(backend, {}).items():
        est = mc.get(name)
        if est is None or not np.isfinite(value):
            continue
        checked += 1
        slack = CONSISTENCY_TOLERANCE * max(1.0, abs(value))
        if not est.low - slack <= value <= est.high + slack:
            outside[name] = {"value": value, "low": est.low, "high": est.high}
    return {"backend": backend, "checked": checked, "outside": outside}
