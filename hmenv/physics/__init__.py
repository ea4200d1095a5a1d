"""The forward model: numba kernels at the bottom, thin Python above.

``hmenv.prepare`` lives in :mod:`hmenv.physics.simulate` and is not re-exported here, where its
name would hide the module :mod:`hmenv.physics.prepare`.
"""

from .cachestamp import drop_stale_kernels
from .explicit import ExplicitOptions
from .result import BatchResult, Path, SimulationResult
from .simulate import PreparedModel, simulate, simulate_batch
from .static import StaticOptions
from .warmup import warm_up

drop_stale_kernels()  # before any kernel runs: numba misses a change to a kernel's callee

__all__ = [
    "BatchResult",
    "ExplicitOptions",
    "Path",
    "PreparedModel",
    "SimulationResult",
    "StaticOptions",
    "simulate",
    "simulate_batch",
    "warm_up",
]
