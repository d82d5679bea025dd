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

Every candidate is clipped to the bounds, so the environment (and the simulated copies)
only ever receive in-bounds actions. A hook's output with a NaN or infinite entry is an
:class:`~ltlsafe.errors.ActionError` naming the hook, the copy and the step
(:func:`refuse_non_finite`, also what the VecEnv runs on the policy's actions), before any
copy is stepped with it: clipping would turn an infinity into a bound, and a NaN would
pass a simulated check and be executed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ltlsafe.errors import ActionError, ConfigError
from ltlsafe.safety.constraint import CostMonitor
from ltlsafe.safety.shield import PredictLabels, ShieldResult

#: ``(obs (R, d), actions (R, m)) -> (R, m)``: a projection or fallback hook.
ActionHook = Callable[[np.ndarray, np.ndarray], np.ndarray]


def refuse_non_finite(
    actions: np.ndarray,
    who: str,
    steps: Callable[[], np.ndarray] | None = None,
    *,
    rows: np.ndarray | None = None,
    advice: str = "",
) -> None:
    """Raise :class:`~ltlsafe.errors.ActionError` when an action has a NaN or infinite entry.

    One ``np.isfinite(...).all()`` per call; the first bad row is found only on the error path.

    Args:
        actions: ``(R, m)`` actions.
        who: Who produced them, for the message (``the policy``, ``shield_projection mod:fn``).
        steps: The episode step each copy is about to take, ``(N,)`` (1 = an episode's first).
        rows: The copy of each row (default row ``i`` is copy ``i``).
        advice: What to do, appended to the message.
    """
    a = np.asarray(actions)
    if np.isfinite(a).all():
        return
    bad = int(np.flatnonzero(~np.isfinite(a.reshape(len(a), -1)).all(axis=1))[0])
    copy = bad if rows is None else int(np.asarray(rows)[bad])
    where = (
        f"copy {copy}"
        if steps is None
        else f"copy {copy}, step {int(steps()[copy])} of its episode"
    )
    shown = np.array2string(a[bad].reshape(-1), precision=4, separator=", ", max_line_width=10**6)
    raise ActionError(
        f"{who} gave the action {shown}, with NaN or infinite values ({where}); the "
        f"environment cannot execute it{'; ' + advice if advice else ''}"
    )


def _hook_name(kind: str, hook: ActionHook) -> str:
    """``shield_projection mod:fn``: the config field and the function, for messages."""
    module, name = getattr(hook, "__module__", None), getattr(hook, "__qualname__", None)
    return f"{kind} {module}:{name}" if module and name else f"{kind} {type(hook).__name__}"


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
        steps: The episode step each copy is about to take (the layer's
            ``episode_steps``), for the message of a hook's non-finite action.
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
        steps: Callable[[], np.ndarray] | None = None,
    ) -> None:
        self.low = np.asarray(low, dtype=np.float64).reshape(-1)
        self.high = np.asarray(high, dtype=np.float64).reshape(-1)
        finite = np.isfinite(self.low) & np.isfinite(self.high)
        self.half_range = np.where(finite, (self.high - self.low) / 2.0, 1.0)
        self.centre = np.where(finite, (self.high + self.low) / 2.0, 0.0)
        self.predict_labels = predict_labels
        self.monitor = monitor
        self.current_obs = observe
        self.hooks = [
            (_hook_name(kind, h), h)
            for kind, h in (("shield_projection", projection), ("safe_action", safe_action))
            if h is not None
        ]
        self.steps = steps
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
            for name, hook in self.hooks:
                parts.append(self._hook_actions(name, hook(obs, a[rows]), rows))
        fractions = np.asarray(TOWARD_CENTRE)[None, :, None]
        parts.append(a[rows][:, None, :] + fractions * (self.centre - a[rows])[:, None, :])
        if self.k:
            noise = self.rng.standard_normal((len(rows), self.k, a.shape[1]))
            step = noise * self.scales[None, :, None] * self.half_range[None, None, :]
            parts.append(a[rows][:, None, :] + step)
        cand = np.concatenate(parts, axis=1)
        return np.clip(cand, self.low, self.high)

    def _hook_actions(self, name: str, output: object, rows: np.ndarray) -> np.ndarray:
        """A hook's actions as ``(R, 1, m)`` candidates; a wrong size or a non-finite entry
        is refused naming the hook (clipping comes after, with every candidate)."""
        out = np.asarray(output, dtype=np.float64)
        m = len(self.low)
        if out.size != len(rows) * m:
            raise ConfigError(
                f"{name} returned shape {out.shape} for {len(rows)} observation(s); expected "
                f"({len(rows)}, {m}): one action per row"
            )
        out = out.reshape(len(rows), m)
        refuse_non_finite(
            out,
            name,
            self.steps,
            rows=rows,
            advice="return finite actions (they are clipped to the bounds)",
        )
        return out[:, None, :]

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
