"""The Gymnasium environment ``HardMagBeam-v0``, its registration and its Rerun recording
wrappers."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

import gymnasium as gym

if TYPE_CHECKING:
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


#: Where each class lives; imported on first use (PEP 562), so that registering the env, which
#: ``import hmenv`` does, loads neither the solver nor Rerun.
_LAZY = {
    "HardMagBeamEnv": "hardmag",
    "HardMagBeamVectorEnv": "hardmag",
    "RecordRerun": "record",
    "RecordRerunVector": "record",
}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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
