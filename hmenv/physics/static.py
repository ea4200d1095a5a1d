"""Static equilibrium of a rod structure by Newton's method with field continuation.

The thin Python layer over :mod:`hmenv.physics.newton`: it orders the degrees of freedom for a
narrow band (reverse Cuthill-McKee over the node graph), packs the options, calls one compiled
kernel for the whole solve and wraps the arrays into a :class:`SimulationResult`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse as sp
from numba import parallel_chunksize
from scipy.sparse.csgraph import reverse_cuthill_mckee

from . import newton
from .kernels import Rod, assemble, element_workspace
from .layout import PLANAR_COMPONENTS
from .result import BatchResult, Path, SimulationResult

REASONS = {
    newton.OK: "",
    newton.MAX_TOTAL: "iteration limit reached before the end of the field ramp",
    newton.NOT_FINITE: "the state became non-finite",
    newton.STALLED: "no equilibrium found: the load increment fell below its minimum",
    newton.SKIPPED: "not attempted: an earlier field step failed",
}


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
    """

    tolerance: float = 1e-6
    path_tolerance: float = 0.03
    max_rotation_increment: float = 0.25
    min_load_increment: float = 1e-4
    max_iterations: int = 12
    max_total_iterations: int = 3000
    max_shifted_iterations: int = 2000

    def __post_init__(self):
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name}: must be a positive finite number, got {value!r}")

    def as_kernel(self) -> newton.Options:
        """The options as the kernel reads them, by name (all float64)."""
        return newton.Options(**{name: float(getattr(self, name)) for name in _OPTION_NAMES})


_OPTION_NAMES = tuple(StaticOptions.__dataclass_fields__)
if set(_OPTION_NAMES) != set(newton.Options._fields):  # one list of names, checked at import
    raise ImportError(f"StaticOptions {_OPTION_NAMES} and newton.Options differ")


DEFAULT_OPTIONS = StaticOptions()


@dataclass(frozen=True, eq=False)
class DofMap:
    """Free-DOF numbering: ``index[node, c]`` is the equation of component c of ``node``
    (0-2: translations, N; 3-5: rotations, N m), or -1 where it is held (a clamp, a pin's
    translations, or the symmetry of a planar problem). Nodes are ordered by reverse
    Cuthill-McKee for a narrow band; ``node_index`` numbers the nodes that can move (-1: fixed
    in place) in the same order.
    """

    index: np.ndarray
    n_dofs: int
    bandwidth: int
    planar: bool
    node_index: np.ndarray
    node_bandwidth: int

    @classmethod
    def of(cls, structure, planar=False) -> DofMap:
        conn = structure.elements
        adj = sp.coo_matrix(
            (np.ones(conn.shape[0]), (conn[:, 0], conn[:, 1])), shape=(structure.n_nodes,) * 2
        )
        order = reverse_cuthill_mckee((adj + adj.T).tocsr(), symmetric_mode=True)
        if order[0] > order[-1]:
            order = order[::-1]  # a chain keeps its natural order (same bandwidth)
        active = np.ones((structure.n_nodes, 6), bool)
        if planar:
            active[:, [c for c in range(6) if c not in PLANAR_COMPONENTS]] = False
        active[structure.pinned, :3] = False
        active[structure.clamped] = False
        index = -np.ones((structure.n_nodes, 6), np.int64)
        ordered = active[order]
        index[order] = np.where(ordered, np.cumsum(ordered).reshape(ordered.shape) - 1, -1)
        ends = index[conn].reshape(conn.shape[0], 12).astype(float)
        ends[ends < 0] = np.nan
        spread = np.nanmax(ends, axis=1) - np.nanmin(ends, axis=1)
        bandwidth = int(np.nanmax(spread, initial=0)) if np.any(np.isfinite(spread)) else 0
        movable = active[:, :3].any(axis=1)
        node_index = -np.ones(structure.n_nodes, np.int64)
        node_index[order[movable[order]]] = np.arange(int(movable.sum()))
        both = (node_index[conn[:, 0]] >= 0) & (node_index[conn[:, 1]] >= 0)
        node_spread = np.abs(node_index[conn[both, 0]] - node_index[conn[both, 1]])
        return cls(
            index=index,
            n_dofs=int(active.sum()),
            bandwidth=bandwidth,
            planar=planar,
            node_index=node_index,
            node_bandwidth=int(node_spread.max(initial=0)),
        )


def is_planar(structure, designs) -> bool:
    """True if the problem is symmetric about the x-z plane: nodes at y = 0, every element's
    width axis d2 along y, and all magnetizations and fields in the x-z plane. Such a problem's
    equilibrium path stays in the plane (the paper's explicit dynamics keeps it there exactly)."""
    return _structure_is_planar(structure) and all(
        not d.magnetization[:, 1].any() and not d.fields[:, 1].any() for d in designs
    )


@lru_cache(maxsize=64)
def _structure_is_planar(structure) -> bool:
    return not structure.nodes[:, 1].any() and bool(
        np.allclose(np.abs(structure.frames[:, 1, 1]), 1.0, rtol=0, atol=1e-12)
    )


@lru_cache(maxsize=64)
def _prepared(structure, planar):
    """The kernel :data:`newton.Model` and the default element constants (structures are
    immutable, so both are made once per structure)."""
    dofs = DofMap.of(structure, planar=planar)
    model = newton.Model(
        nodes0=structure.nodes,
        conn=structure.elements,
        frames=structure.frames,
        dof=dofs.index,
        n=dofs.n_dofs,
        bw=dofs.bandwidth,
        planar=dofs.planar,
        node_index=dofs.node_index,
        node_bw=dofs.node_bandwidth,
        inv_len=newton.inverse_node_lengths(structure.nodes, structure.elements),
    )
    return model, structure.element_properties()


def _kernel_inputs(structure, designs, symmetry):
    if symmetry not in ("auto", "none"):
        raise ValueError(f"symmetry: expected 'auto' or 'none', got {symmetry!r}")
    planar = symmetry == "auto" and is_planar(structure, designs)
    return _prepared(structure, planar)


def _properties(structure, design, default):
    if design.shear_modulus is None:
        return default
    return structure.element_properties(design.shear_modulus)


def _options(options) -> newton.Options:
    if options is None:
        return _DEFAULT_KERNEL_OPTIONS
    if isinstance(options, StaticOptions):
        return options.as_kernel()
    return StaticOptions(**options).as_kernel()


_DEFAULT_KERNEL_OPTIONS = DEFAULT_OPTIONS.as_kernel()


def solve_static(
    structure, design, record_path=True, max_path_frames=200, options=None, symmetry="auto"
):
    """Equilibria of ``design`` on ``structure`` at the end of each field step.

    Args:
        structure: a :class:`hmenv.Structure` (or Beam).
        design: a :class:`hmenv.Design` fitting the structure.
        record_path: keep the converged load increments (the morphing sequence) in
            ``result.path``.
        max_path_frames: capacity of the path, frames beyond it are dropped.
        options: a :class:`StaticOptions` or a dict of its fields.
        symmetry: "auto" solves a problem symmetric about the x-z plane (see
            :func:`is_planar`) in that plane, as the paper's dynamics would; "none" always
            solves in full 3-D, where a planar path may lose stability out of the plane.
    """
    design.check_fits(structure)
    opts = _options(options)
    model, props = _kernel_inputs(structure, [design], symmetry)
    out = _outputs((), design.n_steps, structure.n_nodes)
    cap = int(max_path_frames) if record_path else 0
    n_nodes = structure.n_nodes
    buf = newton.PathBuffer(
        x=np.empty((cap, n_nodes, 3)),
        r=np.empty((cap, n_nodes, 3, 3)),
        step=np.empty(cap, np.int64),
        load=np.empty(cap),
        count=np.zeros(1, np.int64),
    )
    loads = newton.Loads(_properties(structure, design, props), design.magnetization, design.fields)
    newton.solve(model, loads, opts, out, buf)
    path = None
    if record_path:
        f = int(buf.count[0])
        steps = buf.step[:f]
        starts = np.vstack([np.zeros((1, 3)), design.fields[:-1]])
        load = buf.load[:f]
        fields = starts[steps] + load[:, None] * (design.fields[steps] - starts[steps])
        path = Path(steps, load, fields, buf.x[:f], buf.r[:f])
    converged = out.status == newton.OK
    return SimulationResult(
        nodes=out.x,
        rotations=out.r,
        converged=converged,
        stable=out.stable & converged,
        jumped=out.jumped,
        iterations=out.iterations,
        residual=out.residual,
        reason=tuple(REASONS[int(s)] for s in out.status),
        path=path,
        solver="static",
    )


def _outputs(lead, n_steps, n_nodes) -> newton.Outputs:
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
    )


def solve_static_batch(structure, designs, options=None, symmetry="auto") -> BatchResult:
    """:func:`solve_static` for a list of designs, in parallel over all cores (no paths)."""
    designs = list(designs)
    if not designs:
        raise ValueError("designs: at least one design is needed")
    n_steps = designs[0].n_steps
    for i, d in enumerate(designs):
        d.check_fits(structure)
        if d.n_steps != n_steps:
            raise ValueError(f"designs: design {i} has {d.n_steps} field steps, not {n_steps}")
    if len(designs) == 1:  # no thread pool to wake: several times faster for one design
        one = solve_static(structure, designs[0], False, options=options, symmetry=symmetry)
        return BatchResult(
            nodes=one.nodes[None],
            converged=one.converged[None],
            stable=one.stable[None],
            jumped=one.jumped[None],
            iterations=one.iterations[None],
        )
    opts = _options(options)
    model, default = _kernel_inputs(structure, designs, symmetry)
    loads = newton.Loads(
        props=np.stack([_properties(structure, d, default) for d in designs]),
        mag=np.stack([d.magnetization for d in designs]),
        fields=np.stack([d.fields for d in designs]),
    )
    out = _outputs((len(designs),), n_steps, structure.n_nodes)
    with parallel_chunksize(1):  # designs differ in cost: hand them to threads one at a time
        newton.solve_many(model, loads, opts, out)
    converged = out.status == newton.OK
    return BatchResult(
        nodes=out.x,
        converged=converged,
        stable=out.stable & converged,
        jumped=out.jumped,
        iterations=out.iterations,
    )


def tangent_stiffness(structure, design, nodes, rotations, field, planar=False):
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
        design.magnetization, dofs.index, planar,
    )  # fmt: skip
    assemble(
        np.ascontiguousarray(nodes, float), np.ascontiguousarray(rotations, float), rod,
        np.ascontiguousarray(field, float), 2, grad, band, element_workspace(),
    )  # fmt: skip
    rows, offsets = np.nonzero(band)
    lower = sp.coo_matrix((band[rows, offsets], (rows, rows - offsets)), shape=(n, n))
    upper = sp.coo_matrix((band[rows, offsets], (rows - offsets, rows)), shape=(n, n))
    diag = sp.diags(band[:, 0])
    return grad, (lower + upper - diag).tocsr(), dofs
