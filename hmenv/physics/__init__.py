"""The forward model: numba kernels at the bottom, thin Python above."""

from .explicit import ExplicitOptions
from .result import BatchResult, Path, SimulationResult
from .simulate import PreparedModel, prepare, simulate, simulate_batch
from .static import StaticOptions
from .warmup import warm_up

__all__ = [
    "BatchResult",
    "ExplicitOptions",
    "Path",
    "PreparedModel",
    "SimulationResult",
    "StaticOptions",
    "prepare",
    "simulate",
    "simulate_batch",
    "warm_up",
]
