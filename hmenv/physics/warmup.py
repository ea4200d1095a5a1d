"""Compile (or load from numba's on-disk cache) a solver's kernels before timing anything.

numba compiles each kernel on its first call in a fresh checkout (minutes, once: the machine
code is cached in ``__pycache__``) and loads it from that cache on its first call in a process
(about a second). :func:`warm_up` pays either cost up front, e.g. before a progress bar's clock
starts, by solving a tiny structure.
"""

from __future__ import annotations

import importlib
import logging
from pathlib import Path

import numpy as np

from ..design import Design
from ..structure import Beam
from .explicit import ExplicitOptions
from .simulate import check_solver, simulate, simulate_batch

log = logging.getLogger(__name__)

#: The compiled modules of hmenv.physics each solver needs.
SOLVER_MODULES = {
    "static": ("banded", "kernels", "newton", "rotations"),
    "explicit": ("explicit_kernels", "kernels", "rotations"),  # kernels: the rod element
}
#: The explicit warm-up's simulated time per field step, s (100 time steps of 1e-5 s).
_EXPLICIT_DURATION = 1e-3


def kernels_cached(solver: str = "static") -> bool:
    """Whether numba's on-disk cache holds up-to-date compiled kernels for ``solver``.

    A heuristic on the cache index files (``MODULE.*.nbi`` where numba keeps that module's
    cache: its ``__pycache__``, or a user-wide or ``NUMBA_CACHE_DIR`` folder): each module
    ``solver`` needs has an index newer than its source.
    """
    check_solver(solver)
    for name in SOLVER_MODULES[solver]:
        module = importlib.import_module(f"{__package__}.{name}")
        source = Path(module.__file__ or "")
        folders = {
            Path(path)
            for value in vars(module).values()
            if (path := getattr(getattr(value, "_cache", None), "_cache_path", None))
        } or {source.parent / "__pycache__"}
        stamp = source.stat().st_mtime
        if not any(f.stat().st_mtime >= stamp for d in folders for f in d.glob(f"{name}.*.nbi")):
            return False
    return True


def warm_up(solver: str = "static") -> None:
    """Compile, or load from numba's cache, every kernel ``solver`` runs.

    It solves a 4-element cantilever (10 mm, 1 mm square, G = 100 kPa, M = 100 kA/m along
    +x, B = 10 mT along +z, ``symmetry="auto"``):

    - ``"static"``: one design alone (:func:`~hmenv.physics.simulate`) and two in the
      parallel batch (:func:`~hmenv.physics.simulate_batch`): the rod element's energy,
      gradient and Hessian assembly, the banded Cholesky and the Newton continuation
      (modules ``kernels``, ``banded``, ``newton``, ``rotations``);
    - ``"explicit"``: 1 ms of the explicit dynamics with each internal-force element
      (``"paper"`` and ``"rod"``; modules ``explicit_kernels``, ``kernels``, ``rotations``).

    A cold cache compiles, once per checkout and logged at INFO first: minutes, not seconds (the
    Quick start's first run took 7.6 min of CPU on 2 cores for this release). A warm cache
    takes about a second, the first time in a process.
    """
    check_solver(solver)
    if not kernels_cached(solver):
        log.info("compiling kernels for the %s solver (once; minutes on 2 cores)", solver)
    beam = Beam.cantilever(10e-3, 1e-3, 1e-3, 4, 100e3)
    design = Design(np.tile([100e3, 0.0, 0.0], (beam.n_elements, 1)), np.array([[0.0, 0.0, 10e-3]]))
    if solver == "static":
        simulate(beam, design, record_path=False)
        simulate_batch(beam, [design, design])
    else:
        for element in ("paper", "rod"):
            options = ExplicitOptions(duration=_EXPLICIT_DURATION, element=element)
            simulate(beam, design, "explicit", record_path=False, options=options)
