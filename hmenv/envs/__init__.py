"""The Gymnasium environment ``HardMagBeam-v0``, its registration and its Rerun recording
wrappers."""

from __future__ import annotations

import gymnasium as gym

from .hardmag import HardMagBeamEnv, HardMagBeamVectorEnv
from .record import RecordRerun, RecordRerunVector

ENV_ID = "HardMagBeam-v0"

__all__ = [
    "ENV_ID",
    "HardMagBeamEnv",
    "HardMagBeamVectorEnv",
    "RecordRerun",
    "RecordRerunVector",
    "register_envs",
]


def register_envs() -> None:
    """Register ``HardMagBeam-v0`` (single and vector entry points) once; ``import hmenv`` calls it.

    No ``max_episode_steps``: an episode is one step and ends with ``terminated=True``.
    """
    if ENV_ID in gym.registry:
        return
    gym.register(
        id=ENV_ID,
        entry_point="hmenv.envs.hardmag:HardMagBeamEnv",
        vector_entry_point="hmenv.envs.hardmag:HardMagBeamVectorEnv",
    )
