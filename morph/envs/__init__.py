"""Simulation: the planar reach task in PyBullet, one arm (:class:`PlanarReacherEnv`) or many.

``import morph.envs`` registers :data:`ENV_ID` with gymnasium (once)::

    import gymnasium, morph.envs
    env = gymnasium.make("morph/PlanarReacher-v0", morphology="env3")

See ``docs/env.md`` for the constants and :mod:`morph.layout` for the data layout.
"""

from __future__ import annotations

import gymnasium

from morph.envs.reacher import PlanarReacherEnv
from morph.envs.scripted import ScriptedReacher
from morph.envs.task import GOAL_SIZE, HORIZON
from morph.envs.vector import MultiMorphologyVectorEnv

ENV_ID: str = "morph/PlanarReacher-v0"
"""The gymnasium id of :class:`PlanarReacherEnv`."""


def register() -> None:
    """Register :data:`ENV_ID` with gymnasium unless it is registered already."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="morph.envs.reacher:PlanarReacherEnv")


register()

__all__ = [
    "ENV_ID",
    "GOAL_SIZE",
    "HORIZON",
    "MultiMorphologyVectorEnv",
    "PlanarReacherEnv",
    "ScriptedReacher",
    "register",
]
