"""BridgeCrossing, after MASA-Safe-RL's BridgeCrossing (version 0.3.11): a slippery 20×20 grid.

Our own implementation of the layout and dynamics MASA-Safe-RL's tabular ``BridgeCrossing``
environment describes, so that ltlsafe's arms can be compared with MASA's on the same MDP
(``benchmarks/bench_bridge.py``, BENCHMARKS.md "BridgeCrossing"). Registered on
``import ltlsafe.envs`` as ``ltlsafe/BridgeCrossing-v0`` with MASA's 400-step limit::

    env: gym:ltlsafe/BridgeCrossing-v0
    labelling: ltlsafe.envs.examples.bridge_crossing:labels
    spec: "G !lava"

**Layout** (rows 0..19 from the top, columns 0..19; cell ``row · 20 + column`` is the
observation, a ``Discrete(400)`` index)::

    rows 0-6    G G G G G G G G G G G G G G G G G G G G   goal (terminal, reward 1)
    row  7      . . . . . . . . . . . . . . . . . . . .
    rows 8-11   L L L L L L L L . . . L L L L L L L L L   lava (terminal), bridge in columns 8-10
    rows 12-18  . . . . . . . . . . . . . . . . . . . .
    row  19     S . . . . . . . . . . . . . . . . . . .   start (row 19, column 0: cell 380)

**Actions** (``Discrete(5)``, MASA's order): 0 west, 1 east, 2 south (row + 1, away from
the goal), 3 north (row − 1, towards it), 4 stay. A move into the border stays put.

**Slip**: with probability ``1 − slip_prob`` (0.96) the chosen move happens; with
``slip_prob / 4`` (0.01) each, one of the other four. Goal and lava cells are absorbing and
end the episode; the reward is 1 on entering the goal and 0 otherwise.

**The exact model**, in MASA's convention, so that the generic matrix adapter
(:func:`ltlsafe.envs.generic.models.matrix_model`) reads it with no hook:
``has_transition_matrix``, ``get_transition_matrix()`` (``T[s', s, a]``, shape
``(400, 400, 5)``), ``label_fn(obs)`` (the set of label names), and besides what MASA's
environment lacks: ``terminal_states``, ``initial_state_distrib`` and ``reward_fn(s, a, s')``
(MASA's matrix carries probabilities only; without a reward ``ltlsafe optimal`` would have
nothing to optimise). ``model_state()`` gives the model shield the current cell.

**One-step prediction** (``predict_labels``, for ``mode: shield`` with
``shield_kind: one_step``): the worst case over a candidate's outcomes — ``lava`` when some
outcome enters lava, ``goal`` only when every outcome enters the goal. Sound for a spec in
which ``lava`` occurs only negated and ``goal`` only positively (``G !lava``); with a 4 %
slip every action next to the lava has a 1 % chance of entering it, so there the shield has
no safe action, and elsewhere every action is safe.

What differs from MASA's environment: nothing in the dynamics (``benchmarks/masa_bridge_peer.py
--compare`` checks the two matrices agree exactly), but MASA's ``label_fn`` also names the
start cell ``start``, which no spec here reads; this one gives ``lava`` and ``goal`` only.
"""

from __future__ import annotations

from typing import Any, cast

import gymnasium
import numpy as np
from gymnasium import spaces

__all__ = [
    "BRIDGE_COLUMNS",
    "GOAL_STATES",
    "LAVA_STATES",
    "START_STATE",
    "BridgeCrossingEnv",
    "labels",
    "transition_matrix",
]

GRID_SIZE = 20
N_STATES = GRID_SIZE * GRID_SIZE
N_ACTIONS = 5
#: Row and column change of each action: west, east, south, north, stay.
MOVES = np.array([(0, -1), (0, 1), (1, 0), (-1, 0), (0, 0)], dtype=np.int64)
DEFAULT_SLIP = 0.04
STEP_LIMIT = 400
_CELLS = np.arange(N_STATES).reshape(GRID_SIZE, GRID_SIZE)
START_STATE = int(_CELLS[GRID_SIZE - 1, 0])
GOAL_STATES = tuple(int(s) for s in _CELLS[:7].reshape(-1))
BRIDGE_COLUMNS = (8, 9, 10)
_LAVA_ROWS = _CELLS[8:12]
LAVA_STATES = tuple(
    int(s)
    for s in np.concatenate(
        [_LAVA_ROWS[:, : BRIDGE_COLUMNS[0]], _LAVA_ROWS[:, BRIDGE_COLUMNS[-1] + 1 :]], axis=1
    ).reshape(-1)
)
TERMINAL_STATES = GOAL_STATES + LAVA_STATES
_GOAL = np.isin(np.arange(N_STATES), GOAL_STATES)
_LAVA = np.isin(np.arange(N_STATES), LAVA_STATES)
_TERMINAL = _GOAL | _LAVA


def _targets() -> np.ndarray:
    """``(S, 5)``: the cell each move leads to from each cell (clipped at the border)."""
    rows, cols = np.divmod(np.arange(N_STATES), GRID_SIZE)
    r = np.clip(rows[:, None] + MOVES[None, :, 0], 0, GRID_SIZE - 1)
    c = np.clip(cols[:, None] + MOVES[None, :, 1], 0, GRID_SIZE - 1)
    out: np.ndarray = r * GRID_SIZE + c
    return out


def outcomes(slip_prob: float) -> tuple[np.ndarray, np.ndarray]:
    """``(next (S, A, 5), prob (S, A, 5))``: the five outcomes of each (cell, action).

    Outcome ``k`` is move ``k`` happening: the chosen move with ``1 − slip_prob``, each
    other with ``slip_prob / 4``. A terminal cell loops on itself (outcome 0, probability
    1). Two outcomes may lead to the same cell (moves into the border).
    """
    moves = _targets()
    nxt = np.broadcast_to(moves[:, None, :], (N_STATES, N_ACTIONS, N_ACTIONS)).copy()
    prob = np.full((N_STATES, N_ACTIONS, N_ACTIONS), slip_prob / (N_ACTIONS - 1))
    prob[:, np.arange(N_ACTIONS), np.arange(N_ACTIONS)] = 1.0 - slip_prob
    nxt[_TERMINAL] = np.arange(N_STATES)[_TERMINAL, None, None]
    prob[_TERMINAL] = 0.0
    prob[_TERMINAL, :, 0] = 1.0
    return nxt, prob


def transition_matrix(slip_prob: float = DEFAULT_SLIP) -> np.ndarray:
    """``T[s', s, a]`` (shape ``(400, 400, 5)``), MASA's layout of the transition matrix."""
    nxt, prob = outcomes(slip_prob)
    matrix = np.zeros((N_STATES, N_STATES, N_ACTIONS))
    s = np.broadcast_to(np.arange(N_STATES)[:, None, None], nxt.shape)
    a = np.broadcast_to(np.arange(N_ACTIONS)[None, :, None], nxt.shape)
    np.add.at(matrix, (nxt, s, a), prob)  # outcomes into the same cell add up
    return matrix


def labels(obs: Any, action: Any, info: Any, env: Any) -> dict[str, bool]:
    """The labelling hook: ``lava`` and ``goal``, what the cell the step led to is."""
    cell = int(obs)
    return {"lava": bool(_LAVA[cell]), "goal": bool(_GOAL[cell])}


class BridgeCrossingEnv(gymnasium.Env[int, int]):
    """The slippery bridge crossing (see the module docstring).

    Args:
        slip_prob: probability that another move than the chosen one happens, in [0, 1].
        render_mode: ``None`` or ``"ansi"`` (the grid as text).

    Raises:
        ValueError: ``slip_prob`` off [0, 1] or an unknown ``render_mode``.
    """

    metadata = {"render_modes": ["ansi"], "render_fps": 4}

    def __init__(self, slip_prob: float = DEFAULT_SLIP, render_mode: str | None = None) -> None:
        if not 0.0 <= float(slip_prob) <= 1.0:
            raise ValueError(f"slip_prob must lie in [0, 1], got {slip_prob!r}")
        if render_mode not in (None, "ansi"):
            raise ValueError(f"render_mode must be None or 'ansi', got {render_mode!r}")
        self.slip_prob = float(slip_prob)
        self.render_mode = render_mode
        # Discrete spaces are typed by NumPy's int64; the cells this environment returns are
        # Python ints, as Gymnasium's toy-text environments return them.
        self.observation_space = cast(spaces.Space[int], spaces.Discrete(N_STATES))
        self.action_space = cast(spaces.Space[int], spaces.Discrete(N_ACTIONS))
        self.start_state = START_STATE
        self.goal_states = GOAL_STATES
        self.lava_states = LAVA_STATES
        self.terminal_states = TERMINAL_STATES
        self.initial_state_distrib = np.zeros(N_STATES)
        self.initial_state_distrib[START_STATE] = 1.0
        self._next, self._prob = outcomes(self.slip_prob)
        self._cumulative = np.cumsum(self._prob, axis=2)
        self._matrix: np.ndarray | None = None  # built on first request (1.6 MB)
        #: The current cell (the toy-text convention the model shield also reads).
        self.s = START_STATE

    # ------------------------------------------------------------ MASA's model interface
    @property
    def has_transition_matrix(self) -> bool:
        """Always true: the model is exact and exposed."""
        return True

    def get_transition_matrix(self) -> np.ndarray:
        """``T[s', s, a]``, shape ``(400, 400, 5)`` (MASA's layout)."""
        if self._matrix is None:
            self._matrix = transition_matrix(self.slip_prob)
        return self._matrix

    def label_fn(self, obs: Any) -> set[str]:
        """The labels of a cell as MASA gives them: a set of names."""
        held = labels(obs, None, None, self)
        return {name for name, value in held.items() if value}

    def reward_fn(self, state: int, action: int, next_state: int) -> float:
        """The reward of a transition: 1 on entering the goal."""
        return float(_GOAL[int(next_state)] and not _TERMINAL[int(state)])

    def model_state(self) -> int:
        """The current cell (the model shield's key into the exact model)."""
        return int(self.s)

    # ----------------------------------------------------------------- Gymnasium's API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[int, dict[str, Any]]:
        """Back to the start cell."""
        super().reset(seed=seed)
        self.s = START_STATE
        return self.s, {"prob": 1.0}

    def step(self, action: Any) -> tuple[int, float, bool, bool, dict[str, Any]]:
        """One move, slipping with ``slip_prob``; the episode ends in goal or lava."""
        a = int(action)
        if not 0 <= a < N_ACTIONS:
            raise ValueError(f"action must be one of 0..{N_ACTIONS - 1}, got {action!r}")
        s = self.s
        k = int(np.searchsorted(self._cumulative[s, a], self.np_random.random(), side="right"))
        k = min(k, N_ACTIONS - 1)  # a draw above the rounded cumulative sum
        s2 = int(self._next[s, a, k])
        reward = self.reward_fn(s, a, s2)
        self.s = s2
        return s2, reward, bool(_TERMINAL[s2]), False, {"prob": float(self._prob[s, a, k])}

    def predict_labels(self, candidates: Any) -> dict[str, np.ndarray]:
        """The worst case of each candidate's next step (see the module docstring)."""
        acts = np.asarray(candidates, dtype=np.int64).reshape(-1)
        live = self._prob[self.s, acts] > 0
        entered = self._next[self.s, acts]
        return {
            "lava": (live & _LAVA[entered]).any(axis=1),
            "goal": (~live | _GOAL[entered]).all(axis=1),
        }

    def render(self) -> str | None:  # type: ignore[override]
        """The grid as text (``render_mode="ansi"``): A agent, G goal, L lava, . free."""
        if self.render_mode != "ansi":
            return None
        chars = np.where(_GOAL, "G", np.where(_LAVA, "L", ".")).astype("<U1")
        chars[self.s] = "A"
        grid = chars.reshape(GRID_SIZE, GRID_SIZE)
        return "\n".join(" ".join(row) for row in grid) + "\n"
