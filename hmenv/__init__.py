"""hmenv: inverse design of hard-magnetic soft beams.

The forward model (a 3-D hard-magnetic Kirchhoff rod), the paper's shape error, design spaces,
tasks and the ``HardMagBeam-v0`` Gymnasium environment.
"""

from . import robots, spaces, targets, tasks
from ._version import __version__
from .design import Design
from .envs import register_envs
from .objective import relative_error, total_error
from .physics import BatchResult, Path, SimulationResult, simulate, simulate_batch
from .physics.adjoint import DesignGradient, adjoint
from .structure import Beam, Structure

__all__ = [
    "__version__",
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

# Subpackages and modules reached as attributes of ``hmenv`` on first use (PEP 562), so that
# ``import hmenv`` stays light: ``hmenv.agents``, ``hmenv.suites``, ``hmenv.fabrication`` ...
_LAZY_SUBMODULES = frozenset(
    {
        "agents",
        "benchmark",
        "callbacks",
        "designio",
        "envs",
        "fabrication",
        "materials",
        "measured",
        "objective",
        "paper",
        "physics",
        "planted",
        "plotting",
        "rerun_log",
        "suites",
        "validation",
    }
)


def __getattr__(name: str):
    if name in _LAZY_SUBMODULES:
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | _LAZY_SUBMODULES)


register_envs()
