"""The two case-study environments, registered with Gymnasium on import.

``import ltlsafe.envs`` registers ``ltlsafe/ServingRobots-v0`` and ``ltlsafe/NuclearPlant-v0``
(each with a ``vector_entry_point``, so ``gymnasium.make_vec`` uses the batched core), and
the worked example ``ltlsafe/BridgeCrossing-v0`` (after MASA-Safe-RL's BridgeCrossing,
:mod:`ltlsafe.envs.examples.bridge_crossing`; a plain Gymnasium environment with a
transition matrix, read through the generic profile).
The batched cores are importable from here: ``from ltlsafe.envs import ServingRobotsCore``.
Each environment's :class:`~ltlsafe.envs.profile.EnvProfile` (what the generic layers read)
is registered here too: ``get_profile("serving")``; any other Gymnasium environment gets a
profile on first use (``get_profile("gym:MiniGrid-LavaGapS7-v0")``, :mod:`ltlsafe.envs.generic`).
"""

from __future__ import annotations

from typing import Any

import gymnasium

from ltlsafe.envs.generic.profile import gym_profile
from ltlsafe.envs.nuclear.profile import NUCLEAR
from ltlsafe.envs.profile import (
    EnvProfile,
    get_profile,
    profile_names,
    register_profile,
    register_resolver,
)
from ltlsafe.envs.serving.profile import SERVING

SERVING_ID = SERVING.gym_id
NUCLEAR_ID = NUCLEAR.gym_id
#: The BridgeCrossing example (string entry point: registering imports nothing).
BRIDGE_ID = "ltlsafe/BridgeCrossing-v0"


def _register() -> None:
    registered = gymnasium.envs.registry
    if SERVING_ID not in registered:
        gymnasium.register(
            id=SERVING_ID,
            entry_point="ltlsafe.envs.serving.env:ServingRobotsEnv",
            vector_entry_point="ltlsafe.envs.serving.vector:ServingRobotsVectorEnv",
        )
    if NUCLEAR_ID not in registered:
        gymnasium.register(
            id=NUCLEAR_ID,
            entry_point="ltlsafe.envs.nuclear.env:NuclearPlantEnv",
            vector_entry_point="ltlsafe.envs.nuclear.vector:NuclearPlantVectorEnv",
        )
    if BRIDGE_ID not in registered:
        gymnasium.register(
            id=BRIDGE_ID,
            entry_point="ltlsafe.envs.examples.bridge_crossing:BridgeCrossingEnv",
            max_episode_steps=400,  # MASA's BridgeCrossing config
        )


_register()
register_profile(SERVING)
register_profile(NUCLEAR)
# Any other Gymnasium environment (``env: gym:ID``): its profile is built on first use.
register_resolver(gym_profile)

_LAZY = {
    "ServingRobotsCore": "ltlsafe.envs.serving.core",
    "NuclearPlantCore": "ltlsafe.envs.nuclear.core",
}


def __getattr__(name: str) -> Any:
    # Lazy so that registering the ids does not import every environment's dependencies.
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'ltlsafe.envs' has no attribute {name!r}")


__all__ = [
    "BRIDGE_ID",
    "NUCLEAR_ID",
    "SERVING_ID",
    "EnvProfile",
    "NuclearPlantCore",
    "ServingRobotsCore",
    "get_profile",
    "profile_names",
    "register_profile",
]
