"""Compile (or load from numba's on-disk cache) the solvers' kernels before timing anything.

Each :data:`~hmenv.physics.compilecache.KERNEL_GROUPS` group is compiled by solving a tiny
structure: a 4-element cantilever (10 mm, 1 mm square, G = 100 kPa) with M = 100 kA/m along +x
under B = 10 mT along +z. :func:`warm_up` pays for the groups a run needs up front, e.g. before
a progress bar's clock starts; ``hmenv compile`` (:func:`compile_groups`) for all of them.
"""

from __future__ import annotations

import logging
import subprocess
import sys
import time
from collections.abc import Callable, Iterable

import numpy as np

from ..design import Design
from ..structure import Beam
from .compilecache import SOLVER_GROUPS, KernelGroup, announce_compile, expect_compile, groups
from .explicit import ExplicitOptions
from .result import SimulationResult
from .simulate import check_solver, simulate, simulate_batch

log = logging.getLogger(__name__)

#: The explicit warm-up's simulated time per field step, s (100 time steps of 1e-5 s).
_EXPLICIT_DURATION = 1e-3

#: ``progress(i, n, group, seconds)``: before group i of n (``seconds`` None), and after it.
Progress = Callable[[int, int, KernelGroup, "float | None"], None]


def _cantilever() -> tuple[Beam, Design]:
    beam = Beam.cantilever(10e-3, 1e-3, 1e-3, 4, 100e3)
    design = Design(np.tile([100e3, 0.0, 0.0], (beam.n_elements, 1)), np.array([[0.0, 0.0, 10e-3]]))
    return beam, design


def _static() -> None:
    beam, design = _cantilever()
    simulate(beam, design, record_path=False)  # planar, with the 3-D certificate
    simulate(beam, design, symmetry="none")  # full 3-D, with its path


def _batch() -> None:
    beam, design = _cantilever()
    simulate_batch(beam, [design, design])


def _at_rest(beam: Beam) -> tuple[Design, SimulationResult]:
    """The cantilever's design under a zero field and its static result, made by hand: the
    reference state, the equilibrium of any magnetization without a field. The adjoint's
    warm-up so needs no static solve, and compiles in a lane of its own."""
    design = Design(np.tile([100e3, 0.0, 0.0], (beam.n_elements, 1)), np.zeros((1, 3)))
    steps = np.zeros(1, np.bool_)
    result = SimulationResult(
        nodes=beam.nodes[None].copy(),
        rotations=np.tile(np.eye(3), (1, beam.n_nodes, 1, 1)),
        converged=~steps, stable=~steps, jumped=steps.copy(), iterations=np.zeros(1, np.int64),
        residual=np.zeros(1), reason=("",), path=None, solver="static",
        left_plane=steps.copy(), exit_load=np.full(1, np.nan),
    )  # fmt: skip
    return design, result


def _adjoint() -> None:
    from .adjoint import adjoint
    from .gap import EquilibriumGap

    beam, _ = _cantilever()
    design, result = _at_rest(beam)
    in_plane = np.ones_like(result.nodes)
    in_plane[..., 1] = 0.0
    for dloss in (in_plane, np.ones_like(result.nodes)):  # the planar tangent, and the 3-D one
        adjoint(beam, design, result, dloss)
    # The inverse agent's proposals: the equilibrium gap to a target shape.
    EquilibriumGap(beam, result.nodes)


def _explicit() -> None:
    beam, design = _cantilever()
    for element in ("paper", "rod"):
        # A given imperfection (0) keeps the static solve, which decides the default one under
        # symmetry="auto", out of this group: it is the static group's.
        options = ExplicitOptions(duration=_EXPLICIT_DURATION, element=element, imperfection=0.0)
        simulate(beam, design, "explicit", record_path=False, options=options)


#: The solve that compiles each kernel group.
RUNS = {"static": _static, "batch": _batch, "adjoint": _adjoint, "explicit": _explicit}


def compile_groups(names: Iterable[str], progress: Progress | None = None, jobs: int = 1) -> None:
    """Compile (or load) the kernel groups ``names``, in
    :data:`~hmenv.physics.compilecache.KERNEL_GROUPS` order, in up to ``jobs`` processes.

    Groups that need none of the others (``KernelGroup.needs``) start a lane each, and every
    other group joins the lane of what it needs; the longest lane compiles in this process and
    the others each in a child process beside it (numba's cache takes concurrent writers), so
    two idle cores compile the static solver in one and the explicit one and the adjoint in
    the other.
    """
    todo = groups(names)
    expect_compile()
    lanes = _lanes(todo, max(1, jobs))
    children = [
        (lane, subprocess.Popen([sys.executable, "-c", _CHILD.format([g.name for g in lane])]))
        for lane in lanes[1:]
    ]
    done = 0
    t0 = time.perf_counter()
    for group in lanes[0]:
        done += 1
        if progress is not None:
            progress(done, len(todo), group, None)
        t = time.perf_counter()
        RUNS[group.name]()
        if progress is not None:
            progress(done, len(todo), group, time.perf_counter() - t)
    for lane, child in children:
        if child.wait():
            failed = [g.name for g in lane]
            raise RuntimeError(f"compiling {failed} failed (exit {child.returncode})")
        for group in lane:  # each child's groups, reported with its wall time since the start
            done += 1
            if progress is not None:
                progress(done, len(todo), group, None)
                progress(done, len(todo), group, time.perf_counter() - t0)


#: What a child process of :func:`compile_groups` runs.
_CHILD = "from hmenv.physics.warmup import compile_groups; compile_groups({})"


def _lanes(todo: list[KernelGroup], jobs: int) -> list[list[KernelGroup]]:
    """``todo`` split into at most ``jobs`` lanes, the longest (by ``cold_seconds``) first."""
    if jobs == 1:
        return [todo]
    names = {group.name for group in todo}
    roots: dict[str, list[KernelGroup]] = {}
    for group in todo:
        root = next((need for need in group.needs if need in names), group.name)
        roots.setdefault(root, []).append(group)

    def length(lane: list[KernelGroup]) -> float:
        return -sum(group.cold_seconds for group in lane)

    lanes = sorted(roots.values(), key=length)
    while len(lanes) > jobs:  # merge the two shortest
        shortest = lanes.pop()
        lanes[-1] += shortest
        lanes.sort(key=length)
    return lanes


def _log_progress(i: int, n: int, group: KernelGroup, seconds: float | None) -> None:
    if seconds is None:
        log.info("compiling kernels %d/%d: %s (about %.0f s)", i, n, group.description,
                 group.cold_seconds)  # fmt: skip


def warm_up(solver: str = "static", gradient: bool = False) -> None:
    """Compile, or load from numba's cache, every kernel a run of ``solver`` needs: its
    :data:`~hmenv.physics.compilecache.SOLVER_GROUPS`, and with ``gradient`` the adjoint's.

    A cold cache compiles once per installation: a WARNING gives the measured estimate
    (:func:`~hmenv.physics.compilecache.announce_compile`) and an INFO line counts the kernel
    groups as each starts. A warm cache takes about a second, the first time in a process.
    """
    check_solver(solver)
    names = SOLVER_GROUPS[solver] + (("adjoint",) if gradient and solver == "static" else ())
    compile_groups(names, _log_progress if announce_compile(solver, names) else None)
