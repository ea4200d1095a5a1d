"""The forward model: numba kernels at the bottom, thin Python above."""

from .result import BatchResult, Path, SimulationResult
from .simulate import simulate, simulate_batch
from .warmup import warm_up

__all__ = ["BatchResult", "Path", "SimulationResult", "simulate", "simulate_batch", "warm_up"]
