"""ltlsafe's temporal logic: parse LTL, evaluate it on finite traces, monitor it vectorised.

``parse(text) -> Formula`` (Spot/PRISM syntax, numeric predicates), ``evaluate(f, trace)``
(the reference finite-trace semantics of docs/logic.md), and ``compile(formula) -> Monitor`` (minimal DFAs
stepped for N environments with numpy, three-valued :class:`Verdict`).
"""

from ltlsafe.logic.monitor import Monitor, RobustnessTracker, Run, Verdict, compile
from ltlsafe.logic.parser import LTLSyntaxError, parse
from ltlsafe.logic.semantics import evaluate
from ltlsafe.logic.syntax import Formula

__all__ = [
    "Formula",
    "LTLSyntaxError",
    "Monitor",
    "RobustnessTracker",
    "Run",
    "Verdict",
    "compile",
    "evaluate",
    "parse",
]
