"""hmenv: inverse design of hard-magnetic soft beams.

The forward model (a 3-D hard-magnetic Kirchhoff rod), the paper's shape error, design spaces,
tasks and the ``HardMagBeam-v0`` Gymnasium environment (registered by ``import hmenv``).

The public names and the subpackages (``hmenv.tasks``, ``hmenv.agents``, ``hmenv.suites``,
``hmenv.fabrication``, ...) are imported on first use (PEP 562); type checkers see them
through the ``TYPE_CHECKING`` imports below.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ._startup import start_up
from ._version import __version__

with start_up():  # gymnasium and numpy: most of a second of the command's start-up
    from .envs import register_envs

    register_envs()

if TYPE_CHECKING:
    from . import agents as agents
    from . import amortized as amortized
    from . import benchmark as benchmark
    from . import callbacks as callbacks
    from . import designio as designio
    from . import envs as envs
    from . import fabrication as fabrication
    from . import formula as formula
    from . import makeable as makeable
    from . import materials as materials
    from . import measured as measured
    from . import objective as objective
    from . import paper as paper
    from . import physics as physics
    from . import planted as planted
    from . import plotting as plotting
    from . import rerun_log as rerun_log
    from . import robots as robots
    from . import robust as robust
    from . import spaces as spaces
    from . import suites as suites
    from . import targets as targets
    from . import taskfile as taskfile
    from . import tasks as tasks
    from . import torch as torch
    from . import validation as validation
    from .design import Design
    from .objective import relative_error, total_error
    from .physics import (
        BatchResult,
        Path,
        PreparedModel,
        SimulationResult,
        simulate,
        simulate_batch,
    )
    from .physics.adjoint import DesignGradient, adjoint
    from .physics.simulate import prepare
    from .structure import Beam, Structure

__all__ = [
    "__version__",
    "Beam",
    "BatchResult",
    "DesignGradient",
    "Design",
    "Path",
    "PreparedModel",
    "SimulationResult",
    "Structure",
    "adjoint",
    "prepare",
    "relative_error",
    "register_envs",
    "robots",
    "simulate",
    "simulate_batch",
    "spaces",
    "targets",
    "tasks",
    "total_error",
]

#: The public names defined below the root: name -> its module, imported on first use.
_LAZY_NAMES = {
    "BatchResult": "physics",
    "Beam": "structure",
    "Design": "design",
    "DesignGradient": "physics.adjoint",
    "Path": "physics",
    "PreparedModel": "physics",
    "SimulationResult": "physics",
    "Structure": "structure",
    "adjoint": "physics.adjoint",
    "prepare": "physics.simulate",  # hmenv.physics.prepare is a module
    "relative_error": "objective",
    "simulate": "physics",
    "simulate_batch": "physics",
    "total_error": "objective",
}
#: Subpackages and modules reached as attributes of ``hmenv`` on first use.
_LAZY_SUBMODULES = frozenset(
    {
        "agents",
        "amortized",
        "benchmark",
        "callbacks",
        "designio",
        "envs",
        "fabrication",
        "formula",
        "makeable",
        "materials",
        "measured",
        "objective",
        "paper",
        "physics",
        "planted",
        "plotting",
        "rerun_log",
        "robots",
        "robust",
        "spaces",
        "suites",
        "taskfile",
        "targets",
        "tasks",
        "torch",
        "validation",
    }
)


def __getattr__(name: str) -> Any:
    if name in _LAZY_SUBMODULES:
        return importlib.import_module(f"{__name__}.{name}")
    if name in _LAZY_NAMES:
        value = getattr(importlib.import_module(f"{__name__}.{_LAZY_NAMES[name]}"), name)
        globals()[name] = value  # found once; later look-ups do not come here
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | _LAZY_SUBMODULES | set(_LAZY_NAMES))
