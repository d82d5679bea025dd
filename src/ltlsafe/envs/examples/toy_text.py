"""Labelling hooks for Gymnasium's toy-text environments (FrozenLake).

Config (a slippery FrozenLake with the spec "never fall into a hole")::

    env: gym:FrozenLake-v1
    env_kwargs: {is_slippery: true, map_name: 8x8}
    labelling: ltlsafe.envs.examples.toy_text:frozen_lake
    spec: "G !hole"

The observation of these environments is the index of the agent's cell, so the labels of a
step are read off the cell it led to. :func:`frozen_lake_moves` adds the move the step asked
for, for specs about the agent's actions (``G !hole & G (left -> X down)``: a left move is
followed by a down move).
"""

from __future__ import annotations

from typing import Any


def frozen_lake(obs: Any, action: Any, info: Any, env: Any) -> dict[str, Any]:
    """``hole`` and ``goal``: what the cell the step led to is (``desc`` letters H and G)."""
    letter = env.desc.reshape(-1)[int(obs)]
    return {"hole": bool(letter == b"H"), "goal": bool(letter == b"G")}


#: FrozenLake's actions, by index.
MOVES = ("left", "down", "right", "up")


def frozen_lake_moves(obs: Any, action: Any, info: Any, env: Any) -> dict[str, Any]:
    """:func:`frozen_lake`'s labels plus one per move (``left``, ``down``, ``right``, ``up``):
    the one the step asked for (on slippery ice, not always the one it made)."""
    labels = frozen_lake(obs, action, info, env)
    return {**labels, **{move: int(action) == i for i, move in enumerate(MOVES)}}
