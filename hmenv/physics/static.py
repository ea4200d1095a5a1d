"""Static equilibrium of a rod structure by Newton's method with field continuation.

The thin Python layer over :mod:`hmenv.physics.newton`: it orders the degrees of freedom for a
narrow band (reverse Cuthill-McKee over the node graph), packs the options, calls one compiled
kernel for the whole solve and wraps the arrays into a :class:`SimulationResult`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.sparse as sp
from numba import get_num_threads

from ..design import DesignBatch
from ..layout import CHAIN_COMPONENTS, CHAIN_OUT_OF_PLANE_COMPONENTS
from . import newton
from .kernels import HESSIAN, Rod, assemble, element_workspace
from .prepare import DofMap, design_properties, is_planar, prepared_model, structure_is_planar
from .result import BatchResult, Path, SimulationResult
from .workqueue import thread_pool

if TYPE_CHECKING:
    from ..design import Design
    from ..structure import Structure

REASONS = {
    newton.OK: "",
    newton.MAX_TOTAL: "iteration limit reached before the end of the field ramp "
    "(raise max_total_iterations)",
    newton.NOT_FINITE: "the state became non-finite (lower max_rotation_increment)",
    newton.STALLED: "no equilibrium found: the load increment fell below its minimum "
    "(lower min_load_increment, or cross-check with solver='explicit')",
    newton.SKIPPED: "not attempted: an earlier field step failed",
    newton.LEFT_PLANE: "the planar path lost out-of-plane stability",
    newton.AT_LIMIT: "the rotations-only chain solve reached a limit point (solved again by "
    "the full model, so never returned)",
}
#: Values of ``symmetry``: "auto" solves a problem symmetric about the x-z plane in that plane
#: while it is stable in 3-D, and in full 3-D from where it is not; "planar" keeps it in the
#: plane throughout (the paper's idealisation: its dynamics never leaves the plane); "none" solves
#: in full 3-D from the start. Problems without that symmetry are solved in 3-D by all three.
SYMMETRIES = ("auto", "planar", "none")
#: A returned state has left the x-z plane when a node is this far from it (fraction of the
#: structure's length), or turned this far out of it (rad).
PLANE_DEPARTURE = 1e-6


@dataclass(frozen=True)
class StaticOptions:
    """Options of the static solver (all dimensionless).

    Attributes:
        tolerance: converged when the last Newton step is below this (rad, and fraction of the
            element length for translations); quadratic convergence puts the error far lower.
        path_tolerance: the same for the intermediate increments of a ramp, which only need
            to follow the equilibrium path.
        max_rotation_increment: largest nodal rotation (rad) the continuation predictor may take
            in one load increment; smaller values follow the equilibrium path more closely.
        min_load_increment: smallest load increment, as a fraction of a field step; below it the
            solver treats the failure as a limit point and jumps to the next stable state.
        max_iterations: Newton iterations per load increment before it is cut back.
        max_total_iterations: Newton iterations per field step before giving up.
        max_shifted_iterations: iterations of the damped (shifted) descent after a limit point.
        exit_load_tolerance: where a planar path loses out-of-plane stability, the load (as
            a fraction of the field step) at which it does so is located to within this.
        max_tangent_turn: largest angle (rad) between the path's tangents (the rotation part
            of d(state)/d(load)) at the two ends of a load increment of a 3-D solve; an
            increment that turns more is cut back, as it may have crossed to a neighbouring
            branch (at most newton.TURN_CUTS times per field step). pi: no check.
    """

    tolerance: float = 1e-6
    path_tolerance: float = 0.03
    max_rotation_increment: float = 0.25
    min_load_increment: float = 1e-4
    max_iterations: int = 12
    max_total_iterations: int = 5000
    max_shifted_iterations: int = 2000
    exit_load_tolerance: float = 1e-3
    max_tangent_turn: float = 0.45

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name}: must be a positive finite number, got {value!r}")
        if self.max_tangent_turn > np.pi:
            raise ValueError(
                f"max_tangent_turn: must be at most pi (no check), got {self.max_tangent_turn!r}"
            )

    def as_kernel(self) -> newton.Options:
        """The options as the kernel reads them, by name (all float64)."""
        return newton.Options(**{name: float(getattr(self, name)) for name in _OPTION_NAMES})


_OPTION_NAMES = tuple(StaticOptions.__dataclass_fields__)
if set(_OPTION_NAMES) != set(newton.Options._fields):  # one list of names, checked at import
    raise ImportError(f"StaticOptions {_OPTION_NAMES} and newton.Options differ")


DEFAULT_OPTIONS = StaticOptions()


@lru_cache(maxsize=64)
def _chain_model(structure: Structure) -> newton.Model | None:
    """The kernel :data:`newton.Model` of a planar chain (elements (i, i + 1) in order,
    clamped at node 0 alone, nothing pinned), solved in its rotations alone
    (kernels.assemble_chain); None for any other structure."""
    e = structure.n_elements
    chain = np.array_equal(structure.elements, np.stack([np.arange(e), np.arange(1, e + 1)], 1))
    held = set(np.asarray(structure.clamped).tolist()) | set(np.asarray(structure.pinned).tolist())
    if not (chain and held == {0} and structure_is_planar(structure)):
        return None
    dofs = DofMap.of(structure, planar=True, components=CHAIN_COMPONENTS)
    out = DofMap.of(structure, components=CHAIN_OUT_OF_PLANE_COMPONENTS)
    return prepared_model(structure, True).model._replace(
        dof=dofs.index,
        n=dofs.n_dofs,
        bw=dofs.bandwidth,
        profile=dofs.profile,
        node_index=dofs.node_index,
        node_bw=dofs.node_bandwidth,
        node_profile=dofs.node_profile,
        dof_out=out.index,
        n_out=out.n_dofs,
        bw_out=out.bandwidth,
        profile_out=out.profile,
        chain=True,
    )


def _first_model(structure: Structure, planar: bool, model: newton.Model) -> newton.Model:
    """The model a solve tries first: the chain model of a planar chain, else ``model``."""
    chain = _chain_model(structure) if planar else None
    return model if chain is None else chain


def _plan(
    structure: Structure, designs: Sequence[Design | DesignBatch], symmetry: str
) -> tuple[bool, int]:
    """(planar, certify): whether to solve in the x-z plane, and the kernel's ``certify``."""
    if symmetry not in SYMMETRIES:
        raise ValueError(f"symmetry: expected one of {SYMMETRIES}, got {symmetry!r}")
    if symmetry == "none" or not is_planar(structure, designs):
        return False, newton.NO_CERTIFICATE
    return True, newton.CERTIFY_AND_STOP if symmetry == "auto" else newton.CERTIFY


def left_plane(
    structure: Structure,
    nodes: np.ndarray,
    rotations: np.ndarray,
    designs: Sequence[Design | DesignBatch],
) -> np.ndarray:
    """(..., n_steps) bool: the state has left the x-z plane (by :data:`PLANE_DEPARTURE`).

    ``nodes`` (..., n_steps, n_nodes, 3) m, ``rotations`` (..., n_steps, n_nodes, 3, 3). Always
    False for a problem without the plane's symmetry, which has no plane to leave.
    """
    shape = nodes.shape[:-2]
    if not is_planar(structure, designs):
        return np.zeros(shape, bool)
    length = float(structure.element_lengths().sum())
    off = np.abs(nodes[..., 1]).max(axis=-1) > PLANE_DEPARTURE * length
    # sin of the angle a node's y axis has turned out of y: |R e_y - e_y| to first order.
    turn = np.hypot(rotations[..., 0, 1], rotations[..., 2, 1]).max(axis=-1)
    return off | (turn > PLANE_DEPARTURE)


def solve_one(
    first: newton.Model,
    model: newton.Model,
    model3: newton.Model,
    loads: newton.Loads,
    opts: newton.Options,
    certify: int,
    capacity: int = 0,
) -> tuple[newton.Outputs, newton.PathBuffer, newton.PathBuffer | None]:
    """One design's :func:`newton.solve_queue`: ``first`` then ``model``, and where (with
    CERTIFY_AND_STOP) the planar path lost out-of-plane stability, on in 3-D by ``model3``.
    Records up to ``capacity`` converged increments. Returns (outputs, the planar path, the
    3-D continuation's path or None if there was none)."""
    n_steps, n_nodes = loads.fields.shape[0], loads.x0.shape[0]
    out = _outputs((1,), n_steps, n_nodes)
    buf = _path_buffer(capacity, n_nodes) if capacity else _no_path(n_nodes)
    one = newton.Loads(*(a[None] for a in loads))
    inputs = _kernel_inputs(first, model, model3, one, opts, certify, out)
    _solve_round(inputs, out, buf, in_3d=False)
    single = newton.Outputs(*(a[0] for a in out))
    if certify != newton.CERTIFY_AND_STOP or not np.isfinite(single.exit_load).any():
        return single, buf, None
    room = max(capacity - int(buf.count[0]), 0)
    buf3 = _path_buffer(room, n_nodes) if room else _no_path(n_nodes)
    _solve_round(inputs, out, buf3, in_3d=True)
    return single, buf, buf3


def _kernel_inputs(first, model, model3, loads, opts, certify, out) -> tuple:
    """The leading arguments of :func:`newton.solve_queue` (those of :func:`solve_one`, and
    ``out``), each named tuple as a plain one; ``loads`` and ``out`` with their design axis."""
    plain = tuple(first), tuple(model), tuple(model3), tuple(loads), tuple(opts)
    return (*plain, certify, tuple(out))


def _reference_state(
    structure: Structure, lead: tuple[int, ...] = ()
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x0, r0, b0) of the reference configuration under no field, with leading axes."""
    if not lead:
        return _start(structure)
    n = structure.n_nodes
    x0 = np.broadcast_to(structure.nodes, (*lead, n, 3))
    r0 = np.broadcast_to(np.eye(3), (*lead, n, 3, 3))
    return x0, r0, np.zeros((*lead, 3))


@lru_cache(maxsize=64)
def _start(structure: Structure) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_reference_state` of one design, made once per structure (the kernel reads it
    only). Writable arrays, as a batch's and a 3-D continuation's are: one compilation."""
    n = structure.n_nodes
    return np.array(structure.nodes, float), np.tile(np.eye(3), (n, 1, 1)), np.zeros(3)


def _options(options: StaticOptions | Mapping[str, Any] | None) -> newton.Options:
    if options is None:
        return _DEFAULT_KERNEL_OPTIONS
    if isinstance(options, StaticOptions):
        return options.as_kernel()
    return StaticOptions(**options).as_kernel()


_DEFAULT_KERNEL_OPTIONS = DEFAULT_OPTIONS.as_kernel()


def solve_static(
    structure: Structure,
    design: Design,
    record_path: bool = True,
    max_path_frames: int = 200,
    options: StaticOptions | Mapping[str, Any] | None = None,
    symmetry: str = "auto",
) -> SimulationResult:
    """Equilibria of ``design`` on ``structure`` at the end of each field step.

    Args:
        structure: a :class:`hmenv.Structure` (or Beam).
        design: a :class:`hmenv.Design` fitting the structure.
        record_path: keep the converged load increments (the morphing sequence) in
            ``result.path``.
        max_path_frames: capacity of the path, frames beyond it are dropped.
        options: a :class:`StaticOptions` or a dict of its fields.
        symmetry: one of :data:`SYMMETRIES`. With "auto" (the default) a problem symmetric
            about the x-z plane (see :func:`is_planar`) is solved in that plane while its
            out-of-plane tangent stays positive definite, which is checked at every converged
            increment; where it stops being so, the solve goes on in full 3-D from that state
            and leaves the plane along the unstable mode, as a slightly imperfect beam would.
            Of the two mirror-image branches it takes the one a fixed rule picks: both have the
            same shape error against a planar target. "planar" stays in the plane (the paper's
            idealisation); its ``stable`` tells whether each step's end state is stable in 3-D
            (checked there only, so ``exit_load`` stays NaN); "none" solves in 3-D from the start.
    """
    design.check_fits(structure)
    opts = _options(options)
    planar, certify = _plan(structure, [design], symmetry)
    model, props = prepared_model(structure, planar)
    props = design_properties(structure, design, props)
    cap = int(max_path_frames) if record_path else 0
    loads = _loads(props, design, *_reference_state(structure))
    first = _first_model(structure, planar, model)
    model3 = prepared_model(structure, False).model if certify == newton.CERTIFY_AND_STOP else model
    out, buf, buf3 = solve_one(first, model, model3, loads, opts, certify, cap)
    parts = [(0, 0.0, buf)]
    statuses = out.status.tolist()  # a list: a tenth of the time of array tests on a few steps
    # A planar solve keeps y = 0 and rotations about y exactly: only a 3-D one can leave.
    in_plane = planar and buf3 is None
    if buf3 is not None:  # it went on in 3-D from where the plane was lost
        k = int(np.argmax(np.isfinite(out.exit_load)))
        parts.append((k, float(out.exit_load[k]), buf3))
    path = _path(parts, design.fields) if record_path else None
    converged = out.status == newton.OK
    return SimulationResult(
        nodes=out.x,
        rotations=out.r,
        converged=converged,
        stable=out.stable & converged,
        jumped=out.jumped,
        iterations=out.iterations,
        residual=out.residual,
        reason=tuple(REASONS[s] for s in statuses),
        path=path,
        solver="static",
        left_plane=(
            np.zeros(design.n_steps, bool)
            if in_plane
            else left_plane(structure, out.x, out.r, [design])
        ),
        exit_load=out.exit_load,
    )


def _loads(
    props: np.ndarray, design: Design, x0: np.ndarray, r0: np.ndarray, b0: np.ndarray
) -> newton.Loads:
    return newton.Loads(props, design.magnetization, design.fields, x0, r0, b0)


def _path_buffer(capacity: int, n_nodes: int) -> newton.PathBuffer:
    return newton.PathBuffer(
        x=np.empty((capacity, n_nodes, 3)),
        r=np.empty((capacity, n_nodes, 3, 3)),
        step=np.empty(capacity, np.int64),
        load=np.empty(capacity),
        count=np.zeros(1, np.int64),
    )


@lru_cache(maxsize=64)
def _no_path(n_nodes: int) -> newton.PathBuffer:
    """A :data:`newton.PathBuffer` of capacity 0, made once (the kernel writes only its count,
    0)."""
    return _path_buffer(0, n_nodes)


def _path(parts: list[tuple[int, float, newton.PathBuffer]], fields: np.ndarray) -> Path:
    """One :class:`Path` from the kernel's buffers: ``parts`` = [(first step, its start load,
    buffer)], a continuation's loads rescaled to the whole ramp of its first step."""
    steps, loads, xs, rs = [], [], [], []
    for first, start_load, buf in parts:
        f = int(buf.count[0])
        step = buf.step[:f] + first
        load = buf.load[:f].copy()
        head = step == first
        load[head] = start_load + (1.0 - start_load) * load[head]
        steps.append(step)
        loads.append(load)
        xs.append(buf.x[:f])
        rs.append(buf.r[:f])
    step = np.concatenate(steps)
    load = np.concatenate(loads)
    starts = np.vstack([np.zeros((1, 3)), fields[:-1]])
    field = starts[step] + load[:, None] * (fields[step] - starts[step])
    return Path(step, load, field, np.concatenate(xs), np.concatenate(rs))


def _outputs(lead: tuple[int, ...], n_steps: int, n_nodes: int) -> newton.Outputs:
    """Empty :data:`newton.Outputs` with leading axes ``lead`` (a tuple) before n_steps."""
    shape = (*lead, n_steps)
    return newton.Outputs(
        x=np.empty((*shape, n_nodes, 3)),
        r=np.empty((*shape, n_nodes, 3, 3)),
        status=np.empty(shape, np.int64),
        iterations=np.empty(shape, np.int64),
        stable=np.empty(shape, np.bool_),
        jumped=np.empty(shape, np.bool_),
        residual=np.empty(shape),
        exit_load=np.empty(shape),
    )


def solve_static_batch(
    structure: Structure,
    designs: DesignBatch | Sequence[Design],
    options: StaticOptions | Mapping[str, Any] | None = None,
    symmetry: str = "auto",
) -> BatchResult:
    """:func:`solve_static` for many designs, in parallel over all cores (no paths).

    ``designs``: a :class:`~hmenv.design.DesignBatch` (stacked arrays, as a population decodes
    to) or a sequence of :class:`~hmenv.design.Design` with the same number of field steps.
    """
    batch = designs if isinstance(designs, DesignBatch) else DesignBatch.of(designs)
    if batch.magnetization.shape[1] != structure.n_elements:
        raise ValueError(
            f"designs: magnetization has {batch.magnetization.shape[1]} elements, the structure "
            f"{structure.n_elements}"
        )
    n_steps = batch.n_steps
    if len(batch) == 1:  # no thread pool to wake: several times faster for one design
        one = solve_static(structure, batch[0], False, options=options, symmetry=symmetry)
        return BatchResult(
            nodes=one.nodes[None],
            rotations=one.rotations[None],
            converged=one.converged[None],
            stable=one.stable[None],
            jumped=one.jumped[None],
            iterations=one.iterations[None],
            left_plane=one.left_plane[None],
            solver="static",
        )
    opts = _options(options)
    planar, certify = _plan(structure, [batch], symmetry)
    model, default = prepared_model(structure, planar)
    # Designs that lose the plane go on in 3-D inside the same parallel loop.
    model3 = prepared_model(structure, False).model if certify == newton.CERTIFY_AND_STOP else model
    n_designs = len(batch)
    if batch.shear_modulus is None:
        props = np.repeat(default[None], n_designs, axis=0)
    else:
        props = np.stack([structure.element_properties(g) for g in batch.shear_modulus])
    props.setflags(write=False)  # read-only, as a single solve's: one compilation for both
    out = _outputs((n_designs,), n_steps, structure.n_nodes)
    x0, r0, b0 = (np.ascontiguousarray(a) for a in _reference_state(structure, (n_designs,)))
    loads = newton.Loads(props, batch.magnetization, np.ascontiguousarray(batch.fields), x0, r0, b0)
    first = _first_model(structure, planar, model)
    _solve_many(_kernel_inputs(first, model, model3, loads, opts, certify, out), out, certify)
    converged = out.status == newton.OK
    return BatchResult(
        nodes=out.x,
        rotations=out.r,
        converged=converged,
        stable=out.stable & converged,
        jumped=out.jumped,
        iterations=out.iterations,
        left_plane=left_plane(structure, out.x, out.r, [batch]),
        solver="static",
    )


def _solve_many(inputs: tuple, out: newton.Outputs, certify: int) -> None:
    """Solve every design of the :func:`_kernel_inputs` ``inputs`` into ``out`` on
    ``numba.get_num_threads()`` threads, each running :func:`newton.solve_queue` without the
    GIL. With CERTIFY_AND_STOP the designs whose planar path lost out-of-plane stability go on
    in 3-D in a second round, the longest continuation handed out first
    (:func:`newton.continuation_order`): they are a few designs in ten but most of the work,
    and one of them drawn last would keep one thread busy alone."""
    path = _no_path(out.x.shape[-2])
    _solve_round(inputs, out, path, in_3d=False)
    if certify == newton.CERTIFY_AND_STOP:
        _solve_round(inputs, out, path, in_3d=True)


def _solve_round(inputs: tuple, out: newton.Outputs, path: newton.PathBuffer, in_3d: bool) -> None:
    """One round of :func:`newton.solve_queue` over every design of ``out``, or (``in_3d``)
    over the 3-D continuations, on up to ``numba.get_num_threads()`` threads; ``path`` records
    the increments of a round of one design."""
    which = newton.continuation_order(out) if in_3d else np.arange(out.status.shape[0])
    n_workers = min(get_num_threads(), len(which))
    args = (*inputs, tuple(path), which, in_3d, np.zeros(1, np.int64))
    if n_workers <= 1:
        newton.solve_queue(*args)
        return
    pool = thread_pool(n_workers)
    workers = [pool.submit(newton.solve_queue, *args) for _ in range(n_workers)]
    for worker in workers:
        worker.result()


def tangent_stiffness(
    structure: Structure,
    design: Design,
    nodes: np.ndarray,
    rotations: np.ndarray,
    field: np.ndarray,
    planar: bool = False,
) -> tuple[np.ndarray, sp.csr_matrix, DofMap]:
    """Gradient (n,) and tangent (n, n) sparse CSR of the total energy at a given state.

    ``nodes`` (n_nodes, 3) m and ``rotations`` (n_nodes, 3, 3) describe the state (e.g. one step
    of a result), ``field`` (3,) T. DOFs follow :class:`DofMap` (translations in N, rotations in
    N m); ``planar`` keeps only the x-z plane's components. At an equilibrium the gradient
    vanishes and the tangent is the stiffness an adjoint sensitivity analysis needs.
    Returns (gradient, tangent, dofmap).
    """
    dofs = DofMap.of(structure, planar=planar)
    n, bw = dofs.n_dofs, dofs.bandwidth
    grad = np.empty(n)
    band = np.empty((n, bw + 1))
    rod = Rod(
        structure.elements, structure.frames, structure.element_properties(design.shear_modulus),
        design.magnetization, dofs.index, planar, False,
    )  # fmt: skip
    assemble(
        np.ascontiguousarray(nodes, float), np.ascontiguousarray(rotations, float), rod,
        np.ascontiguousarray(field, float), HESSIAN, grad, band, element_workspace(),
    )  # fmt: skip
    rows, offsets = np.nonzero(band)
    lower = sp.coo_matrix((band[rows, offsets], (rows, rows - offsets)), shape=(n, n))
    upper = sp.coo_matrix((band[rows, offsets], (rows - offsets, rows)), shape=(n, n))
    diag = sp.diags(band[:, 0])
    return grad, (lower + upper - diag).tocsr(), dofs
