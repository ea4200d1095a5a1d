"""Static equilibrium of a rod structure by Newton's method with field continuation.

The thin Python layer over :mod:`hmenv.physics.newton`: it orders the degrees of freedom for a
narrow band (reverse Cuthill-McKee over the node graph), packs the options, calls one compiled
kernel for the whole solve and wraps the arrays into a :class:`SimulationResult`. A
:class:`StaticSolver` (one per structure, options and symmetry: :func:`static_solver`) makes
what does not depend on the design once, so that a solve does only what its design needs.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache, partial
from typing import TYPE_CHECKING, Any

import numba
import numpy as np
import scipy.sparse as sp
from numba import get_num_threads

from ..design import DesignBatch
from ..layout import CHAIN_COMPONENTS, CHAIN_OUT_OF_PLANE_COMPONENTS
from . import newton
from .kernels import HESSIAN, assemble, element_workspace
from .prepare import DofMap, is_planar, kernel_rod, prepared_model, structure_is_planar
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
    one = tuple(a[None] for a in loads)
    plain = tuple(first), tuple(model), tuple(model3)
    return _solve_one(plain, one, tuple(opts), certify, capacity)


def _solve_one(
    models: tuple[tuple, tuple, tuple],
    loads: tuple,
    opts: tuple,
    certify: int,
    capacity: int,
) -> tuple[newton.Outputs, newton.PathBuffer, newton.PathBuffer | None]:
    """:func:`solve_one` from the kernel's plain tuples: ``models`` (first, model, model3)
    and ``loads`` (with the design axis, of length 1), ``opts``. Returns outputs without the
    design axis."""
    x0 = loads[3]
    n_steps, n_nodes = loads[2].shape[1], x0.shape[1]
    out = _outputs((1,), n_steps, n_nodes)
    buf = _path_buffer(capacity, n_nodes) if capacity else _no_path(n_nodes)
    inputs = (*models, loads, opts, certify, tuple(out))
    # One design on the calling thread: solve_queue straight away (what _solve_round does
    # for one design, without asking numba for its thread count).
    newton.solve_queue(*inputs, tuple(buf), _ONE, False, np.zeros(1, np.int64))
    single = newton.Outputs(*(a[0] for a in out))
    if certify != newton.CERTIFY_AND_STOP or not np.isfinite(single.exit_load).any():
        return single, buf, None
    room = max(capacity - int(buf.count[0]), 0)
    buf3 = _path_buffer(room, n_nodes) if room else _no_path(n_nodes)
    _solve_round(inputs, out, buf3, in_3d=True)
    return single, buf, buf3


#: ``which`` of a solve of one design (the kernel reads it only).
_ONE = np.arange(1)
#: newton.OK as a 0-d array: ``status == _OK`` takes half the time of ``status == 0``.
_OK = np.array(newton.OK, np.int64)
if newton.OK != 0:  # a single solve counts the nonzero statuses to tell that all converged
    raise ImportError(f"newton.OK is {newton.OK}, not 0")


def _entry_point(args: tuple) -> Callable[..., None]:
    """The compiled :func:`newton.solve_queue` for the types of ``args`` (those of a single
    solve that has just run through the dispatcher), called without the dispatcher.

    Every argument of a case's single solves has the same type (its models, the read-only
    element constants, outputs and buffers made here), but for the design's arrays, which a
    :class:`Design` makes C-contiguous, aligned, writable float64 ones (:func:`_plain`). The
    dispatcher finds the compiled function by typing every argument, tuples of arrays
    included: about a twentieth of a 20-element planar solve, which this skips. Where numba
    keeps no such entry (another version), the dispatcher's own call.
    """
    try:
        compiled = newton.solve_queue.overloads[tuple(numba.typeof(a) for a in args)]
        return compiled.entry_point  # type: ignore[attr-defined]  # numba's CompileResult
    except (AttributeError, KeyError):
        return newton.solve_queue


def _plain(array: np.ndarray) -> bool:
    """Whether ``array`` is what a :class:`Design` makes (the type :func:`_entry_point`'s
    entry was compiled for): a C-contiguous, aligned, writable float64 ndarray."""
    if type(array) is not np.ndarray or array.dtype is not _FLOAT64:
        return False
    flags = array.flags
    return flags.c_contiguous and flags.aligned and flags.writeable


_FLOAT64 = np.dtype(np.float64)
_INT64 = np.dtype(np.int64)

try:  # numpy's count in C, without np.count_nonzero's dispatch: 0.8 µs less per call
    from numpy._core.multiarray import count_nonzero as _count_nonzero
except ImportError:  # numpy < 2
    from numpy.core.multiarray import count_nonzero as _count_nonzero  # type: ignore[no-redef]


def _single_field(out: tuple, left: tuple | None, name: str) -> np.ndarray:
    """A per-step field of a single solve's :class:`SimulationResult`, made from the kernel's
    outputs when first read (``SimulationResult.of``'s ``lazy``, a partial of this): a view of
    ``out`` (:data:`newton.Outputs` with the design axis of 1), or ``converged``, ``stable``
    or ``left_plane`` (n_steps,) bool. ``left``: None where no step can have left the plane,
    else (structure, design) for :func:`left_plane`."""
    if name in _AS_OUTPUT:
        return out[_AT[name]][0]
    status = out[_STATUS][0]
    if name == "left_plane":
        if left is None:
            return np.zeros(status.shape, np.bool_)
        structure, design = left
        return left_plane(structure, out[_X][0], out[_R][0], [design])
    converged = status == _OK
    return converged if name == "converged" else out[_STABLE][0] & converged


#: Each of :data:`newton.Outputs`' names -> its index in the tuple; the result fields that are
#: those outputs as they are.
_AT = {name: i for i, name in enumerate(newton.Outputs._fields)}
_AS_OUTPUT = frozenset({"jumped", "iterations", "residual", "exit_load"})
_X, _R, _STATUS, _EXIT_LOAD, _STABLE, _JUMPED, _ITERATIONS = (
    _AT[name] for name in ("x", "r", "status", "exit_load", "stable", "jumped", "iterations")
)


class _Converged(dict):
    """n_steps -> the ``reason`` of a solve whose every step converged ("" each), made once."""

    def __missing__(self, n_steps: int) -> tuple[str, ...]:
        self[n_steps] = reasons = (REASONS[newton.OK],) * n_steps
        return reasons


_ALL_CONVERGED = _Converged()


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

    The same as ``static_solver(structure, options, symmetry).solve(design, ...)``
    (:class:`StaticSolver`, made once per structure, options and symmetry).
    """
    design.check_fits(structure)
    solver = static_solver(structure, options, symmetry)
    return solver.solve(design, record_path, max_path_frames)


def static_solver(
    structure: Structure,
    options: StaticOptions | Mapping[str, Any] | None = None,
    symmetry: str = "auto",
) -> StaticSolver:
    """The :class:`StaticSolver` of ``structure`` under ``options`` (a :class:`StaticOptions`,
    a dict of its fields or None for the defaults) and ``symmetry`` (one of
    :data:`SYMMETRIES`, else ValueError naming it), made once and shared."""
    if symmetry not in SYMMETRIES:
        raise ValueError(f"symmetry: expected one of {SYMMETRIES}, got {symmetry!r}")
    if options is not None and not isinstance(options, StaticOptions):
        options = StaticOptions(**options)
    return _static_solver(structure, options, symmetry)


@lru_cache(maxsize=64)
def _static_solver(
    structure: Structure, options: StaticOptions | None, symmetry: str
) -> StaticSolver:
    return StaticSolver(structure, options, symmetry)


@dataclass(frozen=True, eq=False)
class _Case:
    """What every solve of one case of a :class:`StaticSolver` hands the kernel: in the x-z
    plane (``planar``) or in 3-D. ``models`` are :func:`newton.solve_queue`'s first three
    arguments (first, model, model3) as plain tuples, ``model`` the named one; ``properties``
    (n_elements, 7) the default element constants (read-only); ``single`` the loads of one
    design that do not depend on it, with the design axis: ``properties``, x0, r0, b0."""

    planar: bool
    certify: int  # newton.NO_CERTIFICATE, ... (numpy integers)
    model: newton.Model
    models: tuple[tuple, tuple, tuple]
    properties: np.ndarray
    single: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


class StaticSolver:
    """The static solves of one structure under one :class:`StaticOptions` and ``symmetry``.

    What does not depend on the design (the options as the kernel reads them, the DOF
    numbering and models of the plane and of 3-D, the default element constants, the
    reference state, each as the plain tuples the kernel takes) is made once, so that a
    solve does only what its design needs: :meth:`solve` gives what :func:`solve_static` gives,
    to the bit, and :meth:`solve_batch` what :func:`solve_static_batch` gives. Made by
    :func:`static_solver`; ``structure``, ``options`` and ``symmetry`` are not checked here.
    """

    def __init__(
        self, structure: Structure, options: StaticOptions | None = None, symmetry: str = "auto"
    ) -> None:
        self.structure = structure
        self.options = DEFAULT_OPTIONS if options is None else options
        self.symmetry = symmetry
        self._opts = tuple(_options(options))
        #: Whether a design without out-of-plane parts is solved in the x-z plane.
        self._in_plane = symmetry != "none" and structure_is_planar(structure)
        self._cases: dict[bool, _Case] = {}
        #: n_steps -> :meth:`_shape`.
        self._shapes: dict[int, tuple[tuple[int, ...], tuple[int, ...], tuple[int, ...]]] = {}
        self._no_path = tuple(_no_path(structure.n_nodes))  # the kernel writes its count only
        #: planar -> :func:`_entry_point` of this case's single solves (made by the first).
        self._entries: dict[bool, Callable[..., None]] = {}

    def _case(self, planar: bool) -> _Case:
        """The :class:`_Case` of a solve in the plane (``planar``) or in 3-D, made once."""
        case = self._cases.get(planar)
        if case is None:
            structure = self.structure
            certify = newton.NO_CERTIFICATE
            if planar:
                certify = newton.CERTIFY_AND_STOP if self.symmetry == "auto" else newton.CERTIFY
            model, props = prepared_model(structure, planar)
            first = _first_model(structure, planar, model)
            model3 = (
                prepared_model(structure, False).model
                if certify == newton.CERTIFY_AND_STOP
                else model
            )
            x0, r0, b0 = _start(structure)
            case = self._cases[planar] = _Case(
                planar=planar,
                certify=certify,
                model=model,
                models=(tuple(first), tuple(model), tuple(model3)),
                properties=props,
                single=(props[None], x0[None], r0[None], b0[None]),
            )
        return case

    def solve(
        self, design: Design, record_path: bool = True, max_path_frames: int = 200
    ) -> SimulationResult:
        """:func:`solve_static` of ``design`` (which must fit the structure: not checked).

        The result is built from views of the kernel's outputs (:meth:`_run`), with no copy;
        its per-step fields (``converged``, ``iterations``, ...) are made when first read
        (:func:`_single_field`).
        """
        cap = int(max_path_frames) if record_path else 0
        out, buf, buf3, planar, all_ok = self._run(design, cap)
        status, fields = out[_STATUS], design.fields
        path = None
        if record_path:
            parts = [(0, 0.0, buf)]
            if buf3 is not None:  # it went on in 3-D from where the plane was lost
                exit_load = out[_EXIT_LOAD]
                k = int(np.argmax(np.isfinite(exit_load[0])))
                parts.append((k, float(exit_load[0, k]), buf3))
            path = _path(parts, fields)
        # A planar solve keeps y = 0 and rotations about y exactly: only a 3-D one can leave.
        left = None if planar and buf3 is None else (self.structure, design)
        return SimulationResult.of(
            {
                "nodes": out[_X][0],
                "rotations": out[_R][0],
                "reason": (
                    _ALL_CONVERGED[fields.shape[0]]
                    if all_ok
                    else tuple(REASONS[c] for c in status[0].tolist())
                ),
                "path": path,
                "solver": "static",
            },
            lazy=partial(_single_field, out, left),
        )

    def _run(
        self, design: Design, cap: int
    ) -> tuple[tuple[np.ndarray, ...], newton.PathBuffer, newton.PathBuffer | None, bool, bool]:
        """The kernel's solve of one design, recording up to ``cap`` converged increments.

        Returns (the :data:`newton.Outputs` as a plain tuple, with the design axis of 1; the
        path buffer; the 3-D continuation's, or None where the solve stayed in the plane or
        was 3-D from the start; whether it was solved in the plane's model; whether every step
        converged). Every numpy call here is a few per cent of a 20-element planar solve, so
        each array is made once, in the shape the kernel takes.
        """
        mag, fields = design.magnetization, design.fields
        # is_planar's test of the design, inline (its structure half is self._in_plane).
        planar = (
            self._in_plane and not _count_nonzero(mag[:, 1]) and not _count_nonzero(fields[:, 1])
        )
        case = self._cases.get(planar) or self._case(planar)
        props, x0, r0, b0 = case.single
        if design.shear_modulus is not None:
            props = self.structure.element_properties(design.shear_modulus)[None]
        out = self._single_outputs(fields.shape[0])
        status = out[_STATUS]
        n_nodes = out[_X].shape[2]
        buf = _path_buffer(cap, n_nodes) if cap else _no_path(n_nodes)
        loads = (props, mag[None], fields[None], x0, r0, b0)
        inputs = (*case.models, loads, self._opts, case.certify, out)
        args = (*inputs, tuple(buf) if cap else self._no_path, _ONE, False, np.zeros(1, np.int64))
        entry = self._entries.get(planar)
        if entry is not None and _plain(mag) and _plain(fields):
            entry(*args)
        else:
            newton.solve_queue(*args)
            if entry is None:
                self._entries[planar] = _entry_point(args)
        all_ok = not _count_nonzero(status)  # newton.OK is 0
        buf3 = None
        # Where a certified planar path lost the plane (status LEFT_PLANE, at a finite exit
        # load), on in 3-D.
        if (
            not all_ok
            and case.certify == newton.CERTIFY_AND_STOP
            and newton.LEFT_PLANE in status[0].tolist()
        ):
            room = max(cap - int(buf.count[0]), 0)
            buf3 = _path_buffer(room, n_nodes) if room else _no_path(n_nodes)
            _solve_round(inputs, newton.Outputs(*out), buf3, in_3d=True)
            all_ok = not _count_nonzero(status)
        return out, buf, buf3, planar, all_ok

    def _single_outputs(self, n_steps: int) -> tuple[np.ndarray, ...]:
        """Empty :data:`newton.Outputs` of a single solve over ``n_steps`` steps, as the plain
        tuple the kernel takes (with its design axis of 1), from shapes made once per step
        count. The six per-step arrays are three arrays of pairs: a view of a first axis is as
        C-contiguous as an array of its own, and cheaper to make."""
        x_shape, r_shape, step_shape = self._shapes.get(n_steps) or self._shape(n_steps)
        ints, bools = np.empty(step_shape, _INT64), np.empty(step_shape, np.bool_)
        floats = np.empty(step_shape)
        return (
            np.empty(x_shape), np.empty(r_shape), ints[0], ints[1], bools[0], bools[1],
            floats[0], floats[1],
        )  # fmt: skip

    def _shape(self, n_steps: int) -> tuple[tuple[int, ...], tuple[int, ...], tuple[int, ...]]:
        """The shapes of a single solve's outputs over ``n_steps`` steps (with the kernel's
        design axis of 1), made once: nodes, rotations, and a pair of per-step arrays."""
        n_nodes = self.structure.n_nodes
        shapes = (1, n_steps, n_nodes, 3), (1, n_steps, n_nodes, 3, 3), (2, 1, n_steps)
        self._shapes[n_steps] = shapes
        return shapes

    def solve_batch(self, designs: DesignBatch | Sequence[Design]) -> BatchResult:
        """:func:`solve_static_batch` of ``designs``."""
        structure = self.structure
        batch = designs if isinstance(designs, DesignBatch) else DesignBatch.of(designs)
        if batch.magnetization.shape[1] != structure.n_elements:
            raise ValueError(
                f"designs: magnetization has {batch.magnetization.shape[1]} elements, the "
                f"structure {structure.n_elements}"
            )
        n_steps = batch.n_steps
        if len(batch) == 1:  # no thread pool to wake: several times faster for one design
            design = batch[0]
            out, _, buf3, planar, _ = self._run(design, 0)
            converged = out[_STATUS] == _OK
            if planar and buf3 is None:  # see solve: only a 3-D solve can leave the plane
                left = np.zeros(converged.shape, np.bool_)
            else:
                left = left_plane(structure, out[_X], out[_R], [design])
            return BatchResult(
                nodes=out[_X],
                rotations=out[_R],
                converged=converged,
                stable=out[_STABLE] & converged,
                jumped=out[_JUMPED],
                iterations=out[_ITERATIONS],
                left_plane=left,
                solver="static",
            )
        case = self._case(self._in_plane and is_planar(structure, [batch]))
        # Designs that lose the plane go on in 3-D inside the same parallel loop.
        n_designs = len(batch)
        if batch.shear_modulus is None:
            props = np.repeat(case.properties[None], n_designs, axis=0)
        else:
            props = np.stack([structure.element_properties(g) for g in batch.shear_modulus])
        props.setflags(write=False)  # read-only, as a single solve's: one compilation for both
        out = _outputs((n_designs,), n_steps, structure.n_nodes)
        x0, r0, b0 = (np.ascontiguousarray(a) for a in _reference_state(structure, (n_designs,)))
        loads = (props, batch.magnetization, np.ascontiguousarray(batch.fields), x0, r0, b0)
        inputs = (*case.models, loads, self._opts, case.certify, tuple(out))
        _solve_many(inputs, out, case.certify)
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
    return static_solver(structure, options, symmetry).solve_batch(designs)


def _solve_many(inputs: tuple, out: newton.Outputs, certify: int) -> None:
    """Solve every design of the :func:`_kernel_inputs` ``inputs`` into ``out`` on
    ``numba.get_num_threads()`` threads, each running :func:`newton.solve_queue` without the
    GIL. With CERTIFY_AND_STOP the designs whose planar path lost out-of-plane stability go on
    in 3-D in a second round, the longest continuation handed out first
    (:func:`continuation_order`): they are a few designs in ten but most of the work,
    and one of them drawn last would keep one thread busy alone."""
    path = _no_path(out.x.shape[-2])
    _solve_round(inputs, out, path, in_3d=False)
    if certify == newton.CERTIFY_AND_STOP:
        _solve_round(inputs, out, path, in_3d=True)


def continuation_order(out: newton.Outputs) -> np.ndarray:
    """(m,) int64 indices of the designs of ``out`` that stopped with LEFT_PLANE, the longest
    3-D path first: by the step the plane was lost at, then by the load fraction of that step
    it was lost at (ties in design order)."""
    left = out.status == newton.LEFT_PLANE
    lost = left.any(axis=1)
    step = left.argmax(axis=1)
    lost_at = np.where(lost, step + out.exit_load[np.arange(step.size), step], np.inf)
    return np.argsort(lost_at, kind="stable")[: np.count_nonzero(lost)]


def _solve_round(inputs: tuple, out: newton.Outputs, path: newton.PathBuffer, in_3d: bool) -> None:
    """One round of :func:`newton.solve_queue` over every design of ``out``, or (``in_3d``)
    over the 3-D continuations, on up to ``numba.get_num_threads()`` threads; ``path`` records
    the increments of a round of one design."""
    which = continuation_order(out) if in_3d else np.arange(out.status.shape[0])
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
    props = structure.element_properties(design.shear_modulus)
    rod = kernel_rod(structure, props, design.magnetization, dofs.index, planar)
    assemble(
        np.ascontiguousarray(nodes, float), np.ascontiguousarray(rotations, float), rod,
        np.ascontiguousarray(field, float), HESSIAN, grad, band, element_workspace(),
    )  # fmt: skip
    rows, offsets = np.nonzero(band)
    lower = sp.coo_matrix((band[rows, offsets], (rows, rows - offsets)), shape=(n, n))
    upper = sp.coo_matrix((band[rows, offsets], (rows - offsets, rows)), shape=(n, n))
    diag = sp.diags(band[:, 0])
    return grad, (lower + upper - diag).tocsr(), dofs
