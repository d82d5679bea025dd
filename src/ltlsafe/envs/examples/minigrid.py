"""The MiniGrid example's hooks: ``G !lava & F goal`` on ``MiniGrid-LavaGapS7-v0``.

Config (``configs/minigrid_lavagap.yaml``)::

    env: gym:MiniGrid-LavaGapS7-v0
    wrappers: [minigrid.wrappers:ImgObsWrapper]     # the 7x7x3 view, flattened to 147 numbers
    labelling: ltlsafe.envs.examples.minigrid:labels
    abstraction: ltlsafe.envs.examples.minigrid:cell_and_direction
    spec: "G !lava & F goal"

MiniGrid's observation is the agent's egocentric view, in which its own cell is drawn empty,
and its ``info`` is empty: "the agent stands on lava" is only in the environment's state,
which is why :func:`labels` takes ``env`` (the unwrapped environment).
"""

from __future__ import annotations

from typing import Any

import numpy as np


def labels(obs: Any, action: Any, info: Any, env: Any) -> dict[str, Any]:
    """The labels of the step just taken: what the agent stands on, and where it is.

    ``lava`` and ``goal`` are Boolean atoms; ``agent_x``, ``agent_y``, ``agent_dir`` and
    ``gap_x``, ``gap_y`` (where this episode's lava wall has its gap: LavaGap draws it anew
    each episode) are numeric signals, recorded as ``label:agent_x`` … for
    :func:`cell_and_direction`.
    """
    x, y = (int(v) for v in env.agent_pos)
    cell = env.grid.get(x, y)
    kind = cell.type if cell is not None else "empty"
    gap = getattr(env, "gap_pos", None)
    gap_x, gap_y = (float(v) for v in gap) if gap is not None else (-1.0, -1.0)
    return {
        "lava": kind == "lava",
        "goal": kind == "goal",
        "agent_x": float(x),
        "agent_y": float(y),
        "agent_dir": float(env.agent_dir),
        "gap_x": gap_x,
        "gap_y": gap_y,
    }


def cell_and_direction(df: Any) -> np.ndarray:
    """One DTMC state per (layout, cell, direction) the agent is in before a step: the
    table → keys.

    Labels are recorded after each step, so a row's state is where the *previous* step led
    (an episode's first row gets a start key of its own, -1); the lava and goal cells are
    states of their own. The layout (the gap in the lava wall) is part of the state: the
    agent's view, and so its policy, depends on it, and a chain that merged the layouts
    would let an episode walk from one layout's safe cell into another's lava (without it,
    P(no violation) came out 0.34 on a run whose 100 episodes gave 0.92). Tables recorded
    before the gap labels existed get the layout-free keys.
    """
    x = df["label:agent_x"].to_numpy().astype(np.int64)
    y = df["label:agent_y"].to_numpy().astype(np.int64)
    d = df["label:agent_dir"].to_numpy().astype(np.int64)
    key = (x * 64 + y) * 4 + d
    if "label:gap_x" in df:
        gx = df["label:gap_x"].to_numpy().astype(np.int64) + 1  # -1 (no gap) → 0
        gy = df["label:gap_y"].to_numpy().astype(np.int64) + 1
        key = key + (gx * 64 + gy) * (64 * 64 * 4)
    episode = df["episode"].to_numpy()
    before = np.empty_like(key)
    before[1:] = key[:-1]
    first = np.r_[True, episode[1:] != episode[:-1]]
    before[first] = -1
    return before
