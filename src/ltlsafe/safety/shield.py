"""Shield mode: replace an action that would violate the spec by the closest safe action.

A post-posed shield (Alshiekh et al. 2018) sits between the policy and the environment. For
each copy it asks the environment which labels a candidate joint action would produce
(``predict_labels``, state unchanged) and steps the monitor on a *copy* of its state; an
action is unsafe when that step would count a violation. An unsafe action is replaced by the
safe candidate that changes the fewest sub-actions (robots); among candidates at the same
distance the one the policy finds most probable wins when per-sub-action probabilities are
given, otherwise the first in a fixed order (sub-action offsets ``+1, +2, …`` modulo the
sub-action count, robots in index order). When no joint action is safe the proposed action is
kept and a *shield failure* is recorded.

Which actions are safe comes from the one-step check above, or an *allowed-set source*
(``source``: :class:`~ltlsafe.safety.model_shield.ModelShield`, the model-based shield, or
:class:`~ltlsafe.safety.lookahead.LookaheadShield`, the k-step search on simulated copies;
their allowed sets are never empty and they report their own failures). Candidate order
and tie-break are the same for all.

Everything is vectorised over copies and candidates: candidates at Hamming distance ``d`` are
``(a + Δ) mod nvec`` for the precomputed offset table ``Δ_d`` of offsets with exactly ``d``
non-zero entries, so the whole check is a handful of numpy calls. The proposed actions are
checked first; single changes only for the copies that need them, and so on (for Serving
Robots: 1, 21, 147, then 343 of the 512 joint actions).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ltlsafe.errors import ConfigError
from ltlsafe.safety.constraint import CostMonitor

#: ``predict_labels(actions (N, K, m)) -> name → (N, K)`` (the batched cores' shield hook).
PredictLabels = Callable[[np.ndarray], Mapping[str, np.ndarray]]


@dataclass(frozen=True)
class ShieldResult:
    """What the shield did to one batch of actions.

    Attributes:
        actions: ``(N, m)`` actions to execute (the proposed ones where safe or hopeless).
        intervened: ``(N,)`` bool, the shield replaced the proposed action.
        failed: ``(N,)`` bool, no safe action existed; the proposed action was kept (the
            model shield: no action met ``δ``; the least risky ones were allowed).
        risk: ``(N,)`` the model shield's least achievable risk in each copy's state
            (``None`` for the one-step shield).
    """

    actions: np.ndarray
    intervened: np.ndarray
    failed: np.ndarray
    risk: np.ndarray | None = None


def offset_tables(nvec: Sequence[int]) -> list[np.ndarray]:
    """Offsets ``Δ_d`` (``d = 0 … m``): every ``(m,)`` offset with exactly ``d`` non-zeros.

    Ordered by the changed positions (robots in index order), then by offset value.
    """
    m = len(nvec)
    tables: list[np.ndarray] = []
    for d in range(m + 1):
        rows: list[tuple[int, ...]] = []
        for positions in itertools.combinations(range(m), d):
            ranges = [range(1, int(nvec[p])) for p in positions]
            for values in itertools.product(*ranges):
                row = [0] * m
                for p, v in zip(positions, values):
                    row[p] = v
                rows.append(tuple(row))
        tables.append(np.asarray(rows, dtype=np.int64).reshape(len(rows), m))
    return tables


class Shield:
    """The vectorised shield over ``N`` copies of an environment with ``MultiDiscrete`` actions.

    Args:
        nvec: Sub-action counts (``MultiDiscrete.nvec``), e.g. ``[8, 8, 8]``.
        predict_labels: The environment's label predictor for candidate actions.
        monitor: The shared cost monitor (its current state is read, never changed).
        source: An allowed-set source (``unsafe(candidates, rows)``, ``status()``,
            ``observe(cost, verdict)``, ``reset_where(mask)``) used instead of the one-step
            check; ``predict_labels`` is then not needed.
    """

    def __init__(
        self,
        nvec: Sequence[int] | np.ndarray,
        predict_labels: PredictLabels | None,
        monitor: CostMonitor,
        source: Any = None,
    ) -> None:
        self.source = source
        if predict_labels is None and source is None:
            raise ConfigError(
                "mode 'shield' needs the environment to predict the labels of candidate "
                "actions (a predict_labels(actions) method, as the built-in batched cores "
                "have); this environment has none — use mode 'penalty' or 'lagrangian', or "
                "give the wrapper a predict_labels function"
            )
        self.nvec = np.asarray(nvec, dtype=np.int64).reshape(-1)
        self.predict_labels = predict_labels
        self.monitor = monitor
        self.tables = offset_tables(self.nvec.tolist())

    def violations(self, candidates: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """``(N, K)`` violations the candidates ``(N, K, m)`` would count at the next step.

        With ``rows`` and a predictor that takes them (``predict_rows``: each candidate
        costs it a simulated step), only those copies are predicted; the others count as
        unsafe, which the caller ignores (they are not pending).
        """
        if self.source is not None:
            out_source: np.ndarray = self.source.unsafe(candidates, rows)
            return out_source
        predict = self.predict_labels
        assert predict is not None  # checked at construction when there is no source
        if rows is None or not getattr(predict, "predict_rows", False):
            return self.monitor.peek(predict(candidates))
        out = np.ones(candidates.shape[:2], dtype=np.int64)
        if rows.size:
            labels = predict(candidates[rows], rows=rows)  # type: ignore[call-arg]
            out[rows] = self.monitor.peek(labels, state=self.monitor.state[rows])
        return out

    def filter(
        self,
        actions: np.ndarray,
        probs: Sequence[np.ndarray] | Callable[[], Sequence[np.ndarray] | None] | None = None,
    ) -> ShieldResult:
        """Make the proposed actions safe where possible.

        Args:
            actions: ``(N, m)`` proposed joint actions.
            probs: Optional per-sub-action probabilities, ``m`` arrays of shape
                ``(N, nvec[j])`` (the policy's factorised distribution); used to break ties
                between safe candidates at the same distance. May be a function returning
                them, called only when some proposed action is unsafe.

        Returns:
            The :class:`ShieldResult`.
        """
        a = np.asarray(actions, dtype=np.int64).reshape(-1, len(self.nvec))
        n = a.shape[0]
        out = a.copy()
        intervened = np.zeros(n, dtype=bool)
        unsafe = self.violations(a[:, None, :])[:, 0] > 0
        if not unsafe.any():
            failed, risk = self._status(n)
            return ShieldResult(out, intervened, failed, risk)
        if callable(probs):
            probs = probs()
        logp = None
        if probs is not None:
            logp = [np.log(np.clip(np.asarray(p, dtype=np.float64), 1e-300, None)) for p in probs]
        pending = unsafe.copy()
        for table in self.tables[1:]:
            cand = (a[:, None, :] + table[None, :, :]) % self.nvec  # (N, K, m)
            safe = self.violations(cand, np.flatnonzero(pending)) == 0  # (N, K)
            found = pending & safe.any(axis=1)
            if found.any():
                if logp is None:
                    score = safe.astype(np.float64)  # argmax picks the first safe: fixed order
                else:
                    score = np.zeros(safe.shape, dtype=np.float64)
                    for j, lp in enumerate(logp):
                        score += np.take_along_axis(lp, cand[:, :, j], axis=1)
                    score = np.where(safe, score, -np.inf)
                best = np.argmax(score, axis=1)
                chosen = cand[np.arange(n), best]
                out[found] = chosen[found]
                intervened |= found
                pending &= ~found
            if not pending.any():
                break
        failed, risk = self._status(n)
        return ShieldResult(out, intervened, pending | failed, risk)

    def _status(self, n: int) -> tuple[np.ndarray, np.ndarray | None]:
        """The source's ``(failed, risk)``, asked *after* the candidates were judged: the
        lookahead source knows a copy has no safe action only once it has searched them."""
        if self.source is None:
            return np.zeros(n, dtype=bool), None
        failed, risk = self.source.status()
        return np.asarray(failed, dtype=bool).copy(), risk

    def observe(self, cost: np.ndarray, verdict: np.ndarray) -> None:
        """Tell the allowed-set source what the step counted (after the monitor stepped)."""
        if self.source is not None:
            self.source.observe(cost, verdict)

    def reset_where(self, mask: np.ndarray) -> None:
        """Tell the allowed-set source which copies start new episodes."""
        if self.source is not None:
            self.source.reset_where(mask)
