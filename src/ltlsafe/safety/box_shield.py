"""Shield mode for ``Box`` (continuous) actions: the closest safe candidate around the proposal.

A continuous action space has no finite set of alternatives to enumerate, so the shield
samples them. For each copy whose proposed action would count a violation (the same check as
the discrete shield: the predicted labels of the action, stepped through a copy of the
monitor's state), it builds candidates:

1. the output of the optional ``shield_projection`` hook (``(obs, actions) -> actions``:
   the user's own repair of an unsafe action, e.g. a clipped velocity command);
2. the output of the optional ``safe_action`` hook (``(obs, actions) -> actions``: a known
   fallback, e.g. zero torque);
3. :data:`TOWARD_CENTRE` points on the segment from the proposal to the centre of the box
   (a smaller command: the usual repair of "too much");
4. ``candidates`` Gaussian perturbations of the proposal at growing scales (from 5 % to
   100 % of each entry's half range), clipped to the bounds, drawn from a generator seeded
   once (``seed``), so a run's shield is reproducible.

All are checked in one ``predict_labels`` call, and the safe candidate nearest the proposal
(Euclidean distance) is executed. When none is safe the proposal is kept and a *shield
failure* is recorded, as with discrete actions. Soundness is that of the predictor: with
``shield_simulate`` on a stochastic environment a simulated outcome is one sample.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ltlsafe.safety.constraint import CostMonitor
from ltlsafe.safety.shield import PredictLabels, ShieldResult

#: ``(obs (R, d), actions (R, m)) -> (R, m)``: a projection or fallback hook.
ActionHook = Callable[[np.ndarray, np.ndarray], np.ndarray]

#: Default number of sampled candidates per unsafe copy and step.
DEFAULT_CANDIDATES = 32
#: Fractions of the way from the proposal to the box's centre tried as candidates.
TOWARD_CENTRE = (0.1, 0.2, 0.35, 0.5, 0.75, 1.0)


class BoxShield:
    """The shield over ``N`` copies of an environment with ``Box`` actions.

    Args:
        low: Lower bounds ``(m,)`` of the flattened action.
        high: Upper bounds ``(m,)``.
        predict_labels: The environment's label predictor for candidates ``(R, K, m)``.
        monitor: The shared cost monitor (its state is read, never changed).
        observe: The current observations ``(N, d)``, for the hooks.
        projection: Optional ``shield_projection`` hook.
        safe_action: Optional ``safe_action`` hook.
        candidates: Sampled candidates per unsafe copy.
        seed: Seed of the candidates' generator.
    """

    def __init__(
        self,
        low: np.ndarray,
        high: np.ndarray,
        predict_labels: PredictLabels,
        monitor: CostMonitor,
        *,
        observe: Callable[[], np.ndarray] | None = None,
        projection: ActionHook | None = None,
        safe_action: ActionHook | None = None,
        candidates: int = DEFAULT_CANDIDATES,
        seed: int = 0,
    ) -> None:
        self.low = np.asarray(low, dtype=np.float64).reshape(-1)
        self.high = np.asarray(high, dtype=np.float64).reshape(-1)
        finite = np.isfinite(self.low) & np.isfinite(self.high)
        self.half_range = np.where(finite, (self.high - self.low) / 2.0, 1.0)
        self.centre = np.where(finite, (self.high + self.low) / 2.0, 0.0)
        self.predict_labels = predict_labels
        self.monitor = monitor
        self.current_obs = observe
        self.hooks = [h for h in (projection, safe_action) if h is not None]
        self.k = int(candidates)
        self.scales = np.geomspace(0.05, 1.0, self.k) if self.k else np.zeros(0)
        self.rng = np.random.default_rng(seed)

    #: The Box shield has no allowed-set source (the model shield is for finite actions).
    source = None

    def observe(self, cost: np.ndarray, verdict: np.ndarray) -> None:
        """The layer's per-step notice (the discrete shield's interface); nothing to track."""

    def reset_where(self, mask: np.ndarray) -> None:
        """The layer's episode-start notice (the discrete shield's interface); nothing to reset."""

    def _violations(self, cand: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """``(R, K)`` violations of candidates ``(R, K, m)`` for the copies ``rows``."""
        if getattr(self.predict_labels, "predict_rows", False):
            labels = self.predict_labels(cand, rows=rows)  # type: ignore[call-arg]
            return np.asarray(self.monitor.peek(labels, state=self.monitor.state[rows]))
        # A predictor for every copy: the other copies repeat their own first candidate.
        n = self.monitor.state.shape[0]
        full = np.repeat(cand[:1], n, axis=0) if len(cand) != n else cand.copy()
        full[rows] = cand
        return np.asarray(self.monitor.peek(self.predict_labels(full)))[rows]

    def _candidates(self, a: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """``(R, K', m)``: the hooks' actions, then perturbations at growing scales."""
        parts = []
        if self.hooks:
            obs = (
                self.current_obs()[rows]
                if self.current_obs is not None
                else np.zeros((len(rows), 0))
            )
            for hook in self.hooks:
                out = np.asarray(hook(obs, a[rows]), dtype=np.float64).reshape(len(rows), 1, -1)
                parts.append(out)
        fractions = np.asarray(TOWARD_CENTRE)[None, :, None]
        parts.append(a[rows][:, None, :] + fractions * (self.centre - a[rows])[:, None, :])
        if self.k:
            noise = self.rng.standard_normal((len(rows), self.k, a.shape[1]))
            step = noise * self.scales[None, :, None] * self.half_range[None, None, :]
            parts.append(a[rows][:, None, :] + step)
        cand = np.concatenate(parts, axis=1)
        return np.clip(cand, self.low, self.high)

    def filter(
        self,
        actions: np.ndarray,
        probs: Sequence[np.ndarray] | Callable[[], object] | None = None,
    ) -> ShieldResult:
        """Make the proposed actions ``(N, m)`` safe where a candidate is (``probs`` unused)."""
        a = np.asarray(actions, dtype=np.float64).reshape(-1, len(self.low))
        n = a.shape[0]
        out = a.copy()
        every = np.arange(n)
        unsafe = self._violations(a[:, None, :], every)[:, 0] > 0
        intervened = np.zeros(n, dtype=bool)
        if not unsafe.any():
            return ShieldResult(out.astype(np.float32), intervened, intervened.copy())
        rows = np.flatnonzero(unsafe)
        cand = self._candidates(a, rows)
        safe = self._violations(cand, rows) == 0  # (R, K')
        distance = np.linalg.norm(cand - a[rows][:, None, :], axis=2)
        best = np.argmin(np.where(safe, distance, np.inf), axis=1)
        found = safe.any(axis=1)
        out[rows[found]] = cand[found, best[found]]
        intervened[rows[found]] = True
        failed = np.zeros(n, dtype=bool)
        failed[rows[~found]] = True
        return ShieldResult(out.astype(np.float32), intervened, failed)
