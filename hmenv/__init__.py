"""hmenv: inverse design of hard-magnetic soft beams.

The forward model (a 3-D hard-magnetic Kirchhoff rod), the paper's shape error, design spaces,
tasks and the ``HardMagBeam-v0`` Gymnasium environment.
"""

from . import robots, spaces, targets, tasks
from .design import Design
from .envs import register_envs
from .objective import relative_error, total_error
from .physics import BatchResult, Path, SimulationResult, simulate, simulate_batch
from .physics.adjoint import DesignGradient, adjoint
from .structure import Beam, Structure

__all__ = [
    "Beam",
    "BatchResult",
    "DesignGradient",
    "Design",
    "Path",
    "SimulationResult",
    "Structure",
    "adjoint",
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

register_envs()
__version__ = "0.1.0"
