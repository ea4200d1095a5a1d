"""Compile (or load from numba's on-disk cache) the solvers' kernels before timing anything.

Each :data:`~hmenv.physics.compilecache.KERNEL_GROUPS` group is compiled by solving a tiny
structure: a 4-element cantilever (10 mm, 1 mm square, G = 100 kPa) with M = 100 kA/m along +x
under B = 10 mT along +z, or (the static solver's ``parts``, ``assembly`` and ``rate``) by
calling its kernels on it with the solver's own argument types. :func:`warm_up` pays for the
groups a run needs up front, e.g. before a progress bar's clock starts; ``hmenv compile``
(:func:`compile_groups`) for all of them.
"""

from __future__ import annotations

import logging
import signal
import time
from collections.abc import Callable, Iterable

import numpy as np

from ..design import Design
from ..structure import Beam
from . import banded, compilecache, kernels, newton
from .childlanes import DONE, ChildLane, waiting_for
from .compilecache import (
    SOLVER_GROUPS,
    KernelGroup,
    announce_compile,
    compile_jobs,
    expect_compile,
    groups,
    lanes,
)
from .explicit import ExplicitOptions
from .prepare import kernel_rod, prepared_model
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


class _AtRest:
    """The cantilever's planar kernel inputs at rest, of the types the static solver passes
    its kernels (its rod from :func:`kernel_rod`, contiguous float64 and int64 arrays), so that
    a kernel called here is the one the solver links in, loaded from numba's cache."""

    def __init__(self) -> None:
        beam, design = _cantilever()
        model, props = prepared_model(beam, True)
        self.model = model
        self.rod = kernel_rod(beam, props, design.magnetization, model.dof, True)
        self.rod_out = kernel_rod(beam, props, design.magnetization, model.dof_out, True)
        self.x = beam.nodes.copy()
        self.r = np.tile(np.eye(3), (beam.n_nodes, 1, 1))
        self.field = np.array([0.0, 0.0, 1e-3])
        self.grad = np.zeros(model.n)
        self.band = np.zeros((model.n, model.bw + 1))
        self.ws = kernels.element_workspace()

    def identity(self) -> np.ndarray:
        """The n x n identity in the solver's band storage (column 0: the diagonal)."""
        band = np.zeros_like(self.band)
        band[:, 0] = 1.0
        return band


def _parts() -> None:
    """The solver's kernels that need no assembly: the banded factor and its solves, the
    increment and the chord fit that follows it, the out-of-plane certificate, the chain's
    positions."""
    s = _AtRest()
    n, profile = s.model.n, s.model.profile.copy()
    band = s.identity()
    banded.cholesky_shifted_into(band, np.empty_like(band), profile, np.ones(n), 1.0)
    banded.cholesky_inplace(band, profile)
    b1, b2 = np.ones(n), np.ones(n)
    banded.cholesky_solve_inplace(band, profile, b1)
    banded.cholesky_solve2_inplace(band, profile, b1, b2)
    rot = np.empty((3, 3))
    kernels.apply_increment(s.x, s.r, s.model.dof.copy(), np.zeros(n), 1.0, rot, rot.copy())
    out = np.zeros((s.model.n_out, s.model.bw_out + 1))
    block = (out, s.model.profile_out, np.empty((6, 6)), np.zeros(6), np.zeros(s.model.n_out))
    newton.out_of_plane_stable(s.x, s.r, s.rod_out, s.field, *block)
    _, conn, node_index, node_profile, lap, lap_rhs = newton._chords(s.model)
    newton._follow_rotations(
        s.x, s.x.copy(), s.model.dof, np.zeros(n), 1.0, conn, node_index, node_profile, lap,
        lap_rhs, rot,
    )  # fmt: skip
    kernels.kirchhoff_positions(s.x, s.r, conn, s.model.frames, s.rod.props)


def _assembly() -> None:
    """The element assembly, planar and 3-D."""
    s = _AtRest()
    kernels.assemble(s.x, s.r, s.rod, s.field, kernels.HESSIAN, s.grad, s.band, s.ws)


def _rate() -> None:
    """The magnetic load's gradient, the assembly with its rate under the load, the load
    tangent and the corrector with the load free (:func:`newton._correct_on_plane`)."""
    s = _AtRest()
    kernels.magnetic_gradient(s.r, s.rod, s.field, s.grad, s.ws)
    n, profile = s.model.n, s.model.profile
    rate = np.zeros(n)
    kernels.assemble_with_rate(s.x, s.r, s.rod, s.field, s.field, s.grad, rate, s.band, s.ws)
    factor = s.identity()
    newton._load_tangent(s.r, s.rod, s.field, factor, n, profile, rate, s.ws)
    # The solver's system (rod, inv_len, diag, n, profile) and scratch tuples (newton.solve).
    system = (s.rod, s.model.inv_len, np.ones(n), n, profile)
    rot = np.empty((3, 3))
    scratch = (
        s.grad, s.band, factor, np.empty(n), s.x.copy(), s.r.copy(), s.ws, rot, rot.copy()
    )  # fmt: skip
    newton._correct_on_plane(
        s.x, s.r, np.zeros(3), s.field, 0.0, np.ones(n), 1e-6, 1, system, scratch,
        (rate, np.empty(3)),
    )  # fmt: skip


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
RUNS = {
    "parts": _parts,
    "assembly": _assembly,
    "rate": _rate,
    "static": _static,
    "batch": _batch,
    "adjoint": _adjoint,
    "explicit": _explicit,
}


def compile_groups(
    names: Iterable[str], progress: Progress | None = None, jobs: int | None = None
) -> None:
    """Compile (or load) the kernel groups ``names``, in
    :data:`~hmenv.physics.compilecache.KERNEL_GROUPS` order, in up to ``jobs`` processes
    (default :func:`~hmenv.physics.compilecache.compile_jobs`: two where two cores are free).

    The groups are split into lanes (:func:`~hmenv.physics.compilecache.lanes`): the lane of
    the costliest group compiles in this process and the others each in a child process
    beside it (numba's cache takes concurrent writers). A kernel that this lane links in and
    a child compiles (``KernelGroup.entries``) is waited for and then loaded from the cache
    (:func:`~hmenv.physics.childlanes.waiting_for`). On two cores the static solver's parts
    and then its continuation compile here while the other process compiles the element
    assembly and the load rate that the continuation links in, then the adjoint and the
    explicit solver. ``progress`` reports this lane's groups as they go and the children's
    when they end, each with its own compile time.
    """
    todo = groups(names)
    expect_compile()
    planned = lanes([g.name for g in todo], compile_jobs() if jobs is None else max(1, jobs))
    here, children = list(planned[0]), []
    for lane in planned[1:]:
        try:
            children.append(ChildLane(lane, _CHILD))
        except OSError:  # no child process can start here: this one compiles the lane too
            here += lane
    done = 0
    try:
        with waiting_for(children):
            for group in here:
                done += 1
                if progress is not None:
                    progress(done, len(todo), group, None)
                t = time.perf_counter()
                RUNS[group.name]()
                if progress is not None:
                    progress(done, len(todo), group, time.perf_counter() - t)
    except BaseException:  # an error, Ctrl-C or a stop signal here: no child goes on alone
        for child in children:
            child.stop()
        raise
    for child in children:
        child.wait()
        for group in child.lane:  # each child's groups, with the times that it reported
            done += 1
            if progress is not None:
                progress(done, len(todo), group, None)
                progress(done, len(todo), group, child.seconds[group.name])


def run_lane(names: Iterable[str]) -> None:
    """Compile the groups ``names`` in order, in a child process of :func:`compile_groups`:
    a line on stdout as each is done (:data:`~hmenv.physics.childlanes.DONE`). Ctrl-C at a
    terminal reaches the child too: it leaves the decision to its parent, which stops it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    expect_compile()
    for name in names:
        t = time.perf_counter()
        RUNS[name]()
        print(f"{DONE}{name} {time.perf_counter() - t:.3f}", flush=True)


#: What a child process of :func:`compile_groups` runs.
_CHILD = "from hmenv.physics.warmup import run_lane; run_lane({})"


def _log_progress(i: int, n: int, group: KernelGroup, seconds: float | None) -> None:
    if seconds is None:
        log.info("compiling kernels %d/%d: %s (about %.0f s)", i, n, group.description,
                 group.cold_seconds)  # fmt: skip


def warm_up(solver: str = "static", gradient: bool = False) -> None:
    """Compile, or load from numba's cache, every kernel a run of ``solver`` needs: its
    :data:`~hmenv.physics.compilecache.SOLVER_GROUPS`, and with ``gradient`` the adjoint's.

    A cold cache compiles once per installation, in two processes where two cores are free
    (:func:`compile_groups`): a WARNING gives the measured estimate
    (:func:`~hmenv.physics.compilecache.announce_compile`) and an INFO line counts the kernel
    groups as each starts. A warm cache takes about a second, the first time in a process.
    """
    check_solver(solver)
    names = SOLVER_GROUPS[solver] + (("adjoint",) if gradient and solver == "static" else ())
    jobs = compile_jobs() if not compilecache.kernels_cached(names) else 1
    announced = announce_compile(solver, names, jobs)
    compile_groups(names, _log_progress if announced else None, jobs)
