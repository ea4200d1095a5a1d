"""The paper's explicit solver (Appendix A): damped rod dynamics by central differences.

:func:`solve_explicit` runs each field step of a design as a damped dynamic run and returns the
state it ends in; :class:`ExplicitOptions` holds the solver's settings, and
:func:`critical_time_step` the largest stable time step. The compiled time loop is in
``explicit_kernels``. The scheme, and the choices the paper leaves open (damping, density,
magnetic loads, residual, stability, jumps, internal forces), are described in docs/model.md,
section "The explicit scheme".
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from ..design import Design, as_design
from ..layout import P_AREA, P_EI2, P_EI3, P_LENGTH
from ..structure import Structure
from ..validation import boolean, bounded, check_cost
from . import explicit_kernels as ek
from .result import BatchResult, Path, SimulationResult
from .static import SYMMETRIES, is_planar, left_plane, solve_static

_log = logging.getLogger(__name__)
#: s, the paper's time step (Appendix A).
PAPER_TIME_STEP = 1e-5

#: kg/m^3, default mass density.
DEFAULT_DENSITY = 2000.0
#: Residual (docs/model.md, "The explicit scheme") below which a step counts as converged.
DEFAULT_TOLERANCE = 1e-6
#: Default threshold on (largest kinetic energy / magnetic energy scale) for ``jumped``.
DEFAULT_JUMP_ENERGY = 0.02
DAMPING_MODELS = ("mass", "absolute")
#: Internal force models: "auto" (the paper's element where the problem is symmetric about the
#: x-z plane, the rod model's otherwise), the rod model's energy, the paper's incremental element.
ELEMENTS = ("auto", "rod", "paper")
#: Out-of-plane field part (fraction of each step's |B|, along +y or -y) that
#: ``symmetry="auto"`` and ``"none"`` give a problem symmetric about the x-z plane unless
#: ``ExplicitOptions.imperfection`` says otherwise (:func:`resolve_imperfection`;
#: docs/model.md, "The explicit scheme").
DEFAULT_IMPERFECTION = 1e-4


def _scalar(name, value):
    """A finite float > 0, else ValueError naming ``name``."""
    if isinstance(value, bool):
        raise ValueError(f"{name}: expected a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name}: must be positive and finite, got {v}")
    return v


def _element_density(structure, density):
    """(e,) kg/m^3: ``density`` times each element's rigidity factor, so that a stiffened
    (rigid-body) element keeps the vibration frequencies, hence the time-step limit, of the
    unscaled one."""
    return density * structure.rigidity


def _element_rotary_inertia(structure, props, density):
    """(e, 3) kg m^2: each node's share (rho l0 / 2) (I2 + I3, I2, I3) about d1, d2, d3."""
    w, h = structure.width, structure.thickness
    i2, i3 = w * h**3 / 12.0, h * w**3 / 12.0
    rho = _element_density(structure, density)
    return 0.5 * (rho * props[:, P_LENGTH])[:, None] * np.stack([i2 + i3, i2, i3], axis=1)


def _lumped(structure, props, density):
    """Node masses (n,) kg and rotary inertias (n, 3, 3) kg m^2 in reference axes."""
    half = 0.5 * _element_density(structure, density) * props[:, P_LENGTH] * props[:, P_AREA]
    diag = _element_rotary_inertia(structure, props, density)
    elem_j = np.einsum("eik,ek,ejk->eij", structure.frames, diag, structure.frames)
    mass = np.zeros(structure.n_nodes)
    inertia = np.zeros((structure.n_nodes, 3, 3))
    for end in (0, 1):
        np.add.at(mass, structure.elements[:, end], half)
        np.add.at(inertia, structure.elements[:, end], elem_j)
    return mass, inertia


def critical_time_step(
    structure: Structure, design: Design, *, density=DEFAULT_DENSITY, element: str = "auto"
) -> float:
    """s, the largest stable central-difference time step (a lower bound on 2 / omega_max).

    By the element eigenvalue bound, omega_max^2 of the lumped system is at most the largest
    over elements of the free element's 12 x 12 stiffness (axial EA/l0, torsion GJ/l0, cubic
    bending about d2 and d3: the cubic element for ``element="paper"``, the rod model's
    EI psi^2 / (2 l0) with its Kirchhoff shear penalty k_s for ``"rod"``) against its share of
    the lumped mass and rotary inertia, with the magnetic couple's load stiffness
    (A l0 / 2) |M| max|B| added on every rotation. For the paper's beam it lies about 10 % below
    the exact limit; the limit is set by rotary inertia. Left out: the geometric stiffness of
    axial forces, small under magnetic couples.
    """
    design.check_fits(structure)
    density = _scalar("density", density)
    element = resolve_element(structure, design, element)
    props = structure.element_properties(design.shear_modulus)
    l0, ea, gj, ei2, ei3, shear, area = props.T
    n_el = structure.n_elements
    k = np.zeros((n_el, 12, 12))
    for p, q, c in ((0, 6, ea / l0), (3, 9, gj / l0)):
        k[:, p, p] += c
        k[:, q, q] += c
        k[:, p, q] -= c
        k[:, q, p] -= c
    # Bending on (w_A, rot_A, w_B, rot_B), rot = dw/ds; a sign flip of rot in both blocks
    # does not change the eigenvalues.
    scale = np.stack([np.ones(n_el), l0, np.ones(n_el), l0], axis=1)
    if element == "paper":  # the cubic element
        beam = np.array([[12, 6, -12, 6], [6, 4, -6, 2], [-12, -6, 12, -6], [6, 2, -6, 4]], float)
        blocks = [beam[None] * scale[:, :, None] * scale[:, None, :] * (ei / l0**3)[:, None, None]
                  for ei in (ei2, ei3)]  # fmt: skip
    else:  # EI (rot_B - rot_A)^2 / (2 l0) + k_s l0 gamma^2 / 2, gamma = dw/ds - mean rot
        turn = np.array([0.0, -1.0, 0.0, 1.0])
        half = np.full(n_el, -0.5)
        g = np.stack([-1.0 / l0, half, 1.0 / l0, half], axis=1)
        penalty = (shear * l0)[:, None, None] * g[:, :, None] * g[:, None, :]
        blocks = [(ei / l0)[:, None, None] * np.outer(turn, turn) + penalty for ei in (ei2, ei3)]
    for dofs, block in zip(((2, 4, 8, 10), (1, 5, 7, 11)), blocks, strict=True):
        k[:, np.array(dofs)[:, None], np.array(dofs)[None, :]] += block
    b_max = np.linalg.norm(design.fields, axis=1).max()
    k_mag = 0.5 * area * l0 * np.linalg.norm(design.magnetization, axis=1) * b_max
    for d in (3, 4, 5, 9, 10, 11):
        k[:, d, d] += k_mag
    m_t = 0.5 * _element_density(structure, density) * area * l0
    rot = _element_rotary_inertia(structure, props, density)
    m = np.concatenate([np.repeat(m_t[:, None], 3, 1), rot, np.repeat(m_t[:, None], 3, 1), rot], 1)
    inv = 1.0 / np.sqrt(m)
    lam = np.linalg.eigvalsh(k * inv[:, :, None] * inv[:, None, :]).max()
    return float(2.0 / math.sqrt(lam))


@dataclass(frozen=True)
class ExplicitOptions:
    """Options of the explicit solver (the paper's Appendix A settings by default; ``element``
    picks the internal forces).

    Attributes:
        duration: s of simulated time per field step (paper: 2), rounded to whole time steps;
            the field ramps over the first half and is held over the second.
        time_step: s, in ``RANGES["time_step"]`` ([1e-12, 1] s). None takes the paper's
            1e-5 s where it is stable, and otherwise 0.9 of :func:`critical_time_step`, with a
            logged warning; a time step given above the limit raises ValueError.
        damping: zeta (paper: 20); 1/s for ``damping_model="mass"`` (f = zeta m v), N s/m
            and N m s for ``"absolute"`` (f = zeta v, m = zeta omega); see docs/model.md,
            "The explicit scheme".
        density: kg/m^3 of the lumped mass and rotary inertia.
        record_every: s of simulated time between recorded frames of ``result.path``
            (rounded to whole time steps; each step's last state is always recorded).
        damping_model: "mass" (default) or "absolute".
        axial_magnetic_force: add Eq. 13's axial force -A B1 M1 along each element.
        tolerance: a step is ``converged`` when its end residual is below this.
        jump_energy: threshold of the jump rule (docs/model.md, "The explicit scheme").
        element: the internal forces: "rod", the rod model's energy (the discrete rod the
            static solver uses, ``kernels.element_terms``), "paper", the paper's incremental
            co-rotational element, or "auto" (default): "paper" for a problem symmetric about
            the x-z plane (the imperfection included) solved with ``symmetry`` "auto" or
            "planar", "rod" otherwise (docs/model.md, "The explicit scheme").
        imperfection: an out-of-plane field part along +y, as a fraction of each step's |B|
            (dimensionless): the small imperfection that lets a beam symmetric about the x-z
            plane leave it where the plane is unstable, as a real beam would (the perfect
            dynamics never does). None (default) takes it from the solve's ``symmetry``
            (:func:`resolve_imperfection`): :data:`DEFAULT_IMPERFECTION` (1e-4 |B|, signed
            towards the static solve's side) under "auto" from the first field step where
            the static solver's certificate finds the plane lost (none where it stays
            stable), under "none" on every step; 0 for "planar" and for a problem without
            the plane's symmetry. A number (0 keeps the paper's fields) is applied along +y on
            every step whatever ``symmetry`` says.
        force: run even if duration / time_step exceeds ``COSTS["explicit_steps"]``
            (5,000,000 time steps per field step; the paper's runs take 200,000), which
            otherwise raises ValueError before any time step.
    """

    duration: float = 2.0
    time_step: float | None = None
    damping: float = 20.0
    density: float = DEFAULT_DENSITY
    record_every: float = 1e-3
    damping_model: str = "mass"
    axial_magnetic_force: bool = False
    tolerance: float = DEFAULT_TOLERANCE
    jump_energy: float = DEFAULT_JUMP_ENERGY
    element: str = "auto"
    imperfection: float | None = None
    force: bool = False

    def __post_init__(self):
        for name in ("duration", "damping", "density", "tolerance", "jump_energy",
                     "record_every"):  # fmt: skip
            object.__setattr__(self, name, _scalar(name, getattr(self, name)))
        if self.time_step is not None:
            object.__setattr__(self, "time_step", bounded("time_step", self.time_step))
        if self.imperfection is not None:
            imperfection = float(self.imperfection)
            if not math.isfinite(imperfection) or imperfection < 0:
                raise ValueError(
                    f"imperfection: expected None or a finite number >= 0, got {imperfection!r}"
                )
            object.__setattr__(self, "imperfection", imperfection)
        if self.damping_model not in DAMPING_MODELS:
            raise ValueError(
                f"damping_model: expected one of {DAMPING_MODELS}, got {self.damping_model!r}"
            )
        for name in ("axial_magnetic_force", "force"):
            object.__setattr__(self, name, boolean(name, getattr(self, name)))
        if self.element not in ELEMENTS:
            raise ValueError(f"element: expected one of {ELEMENTS}, got {self.element!r}")


def resolve_element(
    structure: Structure, design: Design, element: str = "auto", symmetry: str = "auto"
) -> str:
    """ "rod" or "paper": ``element`` (one of :data:`ELEMENTS`) with "auto" resolved for
    ``design`` (fields as applied, imperfection included) on ``structure`` under ``symmetry``
    ("none" always takes "rod")."""
    if element not in ELEMENTS:
        raise ValueError(f"element: expected one of {ELEMENTS}, got {element!r}")
    if element == "auto":
        return "paper" if symmetry != "none" and is_planar(structure, [design]) else "rod"
    return element


def resolve_imperfection(
    structure: Structure, design: Design, options: ExplicitOptions, symmetry: str = "auto"
) -> np.ndarray:
    """(n_steps,): the out-of-plane field part along y (a signed fraction of the step's |B|)
    each field step of a solve of ``design`` on ``structure`` under ``symmetry`` applies
    (docs/model.md, "The explicit scheme").

    ``options.imperfection`` on every step where it is given (along +y). Otherwise 0 for
    "planar" and for a problem without the x-z plane's symmetry. For "auto" and "none" the
    static solver's default (planar with the out-of-plane certificate, 3-D where the plane is
    lost; milliseconds beside the dynamic run) decides: :data:`DEFAULT_IMPERFECTION`, signed so
    that the imperfect field favours the mirror side the static solve took (see
    :func:`_static_side`). "auto" applies it from the first step whose static solve left the
    plane or lost the plane's stability along its ramp, and none at all where the plane stayed
    stable throughout (the paper's planar run); "none" on every step.
    """
    if symmetry not in SYMMETRIES:
        raise ValueError(f"symmetry: expected one of {SYMMETRIES}, got {symmetry!r}")
    steps = np.zeros(design.n_steps)
    if options.imperfection is not None:
        return steps + options.imperfection
    if symmetry == "planar" or not is_planar(structure, [design]):
        return steps
    static = solve_static(structure, design, record_path=False, symmetry="auto")
    lost = static.left_plane | np.isfinite(static.exit_load)
    if symmetry == "auto" and not lost.any():
        return steps
    first = 0 if symmetry == "none" else int(np.argmax(lost))
    steps[first:] = _static_side(structure, design, static) * DEFAULT_IMPERFECTION
    return steps


def _static_side(structure: Structure, design: Design, static: SimulationResult) -> float:
    """+1 or -1: the sign of the y field part that lowers the magnetic energy
    -sum_e A l0 (R M)_e . B of the static end state of the first step that left the plane
    (R M the mean of the element's two nodal m = R M), i.e. the sign of sum_e A l0 (R M)_e,y.
    Near the bifurcation that energy is the imperfection's work along the unstable mode, so this
    sign makes the imperfect dynamics leave to the static solve's side of a mirror pair; +1
    where no step ended out of the plane."""
    left = np.flatnonzero(static.left_plane)
    if not len(left):
        return 1.0
    rot = static.rotations[left[0]]
    a, b = structure.elements[:, 0], structure.elements[:, 1]
    m = 0.5 * np.einsum("eij,ej->ei", rot[a] + rot[b], design.magnetization)
    props = structure.element_properties(design.shear_modulus)
    moment = float((props[:, P_AREA] * props[:, P_LENGTH] * m[:, 1]).sum())
    return -1.0 if moment < 0.0 else 1.0


def solve_explicit(
    structure: Structure,
    design: Design,
    options: ExplicitOptions | None = None,
    *,
    record_path: bool = True,
    symmetry: str = "auto",
) -> SimulationResult:
    """Equilibria of ``design`` on ``structure`` by the paper's explicit dynamics (Appendix A).

    Args:
        structure: the rod network; clamped nodes keep their reference position and R = I,
            pinned nodes their position.
        design: magnetization (n_elements, 3) A/m and fields (n_steps, 3) T.
        options: an :class:`ExplicitOptions` (default: the paper's settings).
        record_path: record ``result.path``; False leaves it None (faster, less memory).
        symmetry: "auto" (default): a problem symmetric about the x-z plane whose plane the
            static solver's certificate finds lost gets the out-of-plane imperfection
            :data:`DEFAULT_IMPERFECTION` from that field step on (unless ``options`` gives
            one), so that it leaves the plane as the static default does; one whose plane
            stays stable runs the paper's planar scheme. "none": the imperfection on every
            step and the rod model's forces. "planar": the paper's perfect fields, held in
            the plane by symmetry. See :func:`resolve_imperfection` and docs/model.md, "The
            explicit scheme".

    Returns:
        A :class:`SimulationResult` with solver "explicit": ``iterations`` counts time steps,
        ``residual`` is the scaled out-of-balance at the end of each step, ``stable`` equals
        ``converged``, and ``path.time`` is simulated time from the start of step 0 (s).
    """
    if not isinstance(structure, Structure):
        raise ValueError(f"structure: expected a Structure, got {type(structure).__name__}")
    as_design("design", design, structure)
    if options is None:
        options = ExplicitOptions()
    elif not isinstance(options, ExplicitOptions):
        raise ValueError(f"options: expected ExplicitOptions, got {type(options).__name__}")
    applied = _with_imperfection(design, resolve_imperfection(structure, design, options, symmetry))
    element = resolve_element(structure, applied, options.element, symmetry)
    if options.axial_magnetic_force and element != "paper":
        raise ValueError(
            "axial_magnetic_force: Eq. 13's axial force belongs to element='paper' (the rod "
            f"model's magnetic energy has none); element {options.element!r} is 'rod' here"
        )
    time_step, n_time = _time_stepping(structure, applied, options, element)
    props = np.ascontiguousarray(structure.element_properties(applied.shear_modulus))
    stride = max(1, int(round(options.record_every / time_step))) if record_path else 0
    model = _kernel_model(structure, applied, props, options, element, time_step, n_time, stride)
    outputs = _kernel_outputs(structure.n_nodes, applied.n_steps, n_time, stride)
    ek.solve(model, _rest_state(structure), outputs)
    stats = outputs.stats
    residual = np.maximum(stats[:, ek.FORCE], stats[:, ek.MOMENT])
    status = stats[:, ek.STATUS].astype(int)
    converged = (status == ek.OK) & (residual < options.tolerance)
    path = None
    if stride:
        ends = stats[:, ek.FRAME_END].astype(int)
        path = _path(applied.fields, ends, stride, n_time, time_step, outputs)
    return SimulationResult(
        nodes=outputs.out_pos,
        rotations=outputs.out_rot,
        converged=converged,
        stable=converged.copy(),
        jumped=_jumped(applied, props, stats, options.jump_energy),
        iterations=stats[:, ek.STEPS].astype(np.int64),
        residual=residual,
        reason=_reasons(stats, converged, residual, options.tolerance, n_time * time_step),
        path=path,
        solver="explicit",
        left_plane=left_plane(structure, outputs.out_pos, outputs.out_rot, [design]),
        exit_load=np.full(applied.n_steps, np.nan),
    )


def _with_imperfection(design: Design, imperfection: np.ndarray) -> Design:
    """``design`` with an out-of-plane field part along y of ``imperfection`` (n_steps,)
    (signed: > 0 along +y) times each step's |B| (the design itself where all are 0)."""
    if not imperfection.any():
        return design
    tilt = imperfection * np.linalg.norm(design.fields, axis=1)
    return Design(
        design.magnetization, design.fields + tilt[:, None] * [0.0, 1.0, 0.0], design.shear_modulus
    )


def _time_stepping(
    structure: Structure, design: Design, options: ExplicitOptions, element: str
) -> tuple[float, int]:
    """(time step s, time steps per field step): ``options.time_step``, or the paper's where
    it is stable and 0.9 of the stability limit otherwise (with a logged warning); ValueError
    for a duration shorter than two time steps or a time step above the limit."""
    dt_crit = critical_time_step(structure, design, density=options.density, element=element)
    time_step = options.time_step
    if time_step is None:
        time_step = PAPER_TIME_STEP if PAPER_TIME_STEP <= dt_crit else 0.9 * dt_crit
        if time_step != PAPER_TIME_STEP:
            _log.warning(
                "explicit solver: the paper's time step %.3g s is above this structure's "
                "stability limit %.3g s; using %.3g s", PAPER_TIME_STEP, dt_crit, time_step,
            )  # fmt: skip
    n_time = int(round(options.duration / time_step))
    what = f"time steps per field step ({options.duration:g} s / {time_step:.3g} s)"
    check_cost("time_step", n_time, "explicit_steps", what, options.force)
    if n_time < 2:
        raise ValueError(
            f"duration: {options.duration} s is shorter than two time steps ({time_step} s)"
        )
    if time_step > dt_crit:
        raise ValueError(
            f"time_step: {time_step:.3g} s is above the stability limit; the largest stable "
            f"time step for this structure at density {options.density:g} kg/m^3 is "
            f"{dt_crit:.3g} s"
        )
    return time_step, n_time


def _kernel_model(structure, design, props, options, element, time_step, n_time, stride):
    """The :data:`explicit_kernels.ExplicitModel` of one run: ``props`` (e, 7) the element
    properties, ``element`` resolved ("rod" or "paper"), ``stride`` time steps between
    recorded frames (0: none)."""
    mass, inertia = _lumped(structure, props, options.density)
    turns = mass > 0.0  # nodes whose rotation is free
    turns[structure.clamped] = False
    free = turns.copy()  # nodes whose position is free
    free[structure.pinned] = False
    trans_coef, rot_coef = _update_coefficients(
        mass, inertia, free, turns, options.damping, options.damping_model, time_step
    )
    return ek.ExplicitModel(
        conn=structure.elements,
        props=props,
        frames=structure.frames,
        mag=design.magnetization,
        trans_coef=trans_coef,
        rot_coef=rot_coef,
        mass=np.where(free, mass, 0.0),
        inertia=inertia,
        fields=design.fields,
        time_step=time_step,
        n_time=n_time,
        rod_model=element == "rod",
        axial_magnetic=bool(options.axial_magnetic_force),
        record_stride=stride,
        node_scale=_residual_scales(structure, props),
    )


def _rest_state(structure: Structure):
    """The :data:`explicit_kernels.ExplicitState` of ``structure`` in its reference
    configuration, at rest and unloaded."""
    n = structure.n_nodes
    return ek.ExplicitState(
        pos=structure.nodes.copy(),
        vel=np.zeros((n, 3)),
        rot=np.repeat(np.eye(3)[None], n, axis=0),
        omega=np.zeros((n, 3)),
        elem_frame=structure.frames.copy(),
        elem_force=np.zeros((structure.n_elements, 6)),
    )


def _kernel_outputs(n: int, n_steps: int, n_time: int, stride: int):
    """Empty :data:`explicit_kernels.ExplicitOutputs` for ``n`` nodes and ``n_steps`` field
    steps of ``n_time`` time steps, with room for a frame every ``stride`` time steps."""
    per_step = 0 if stride == 0 else -(-n_time // stride)
    return ek.ExplicitOutputs(
        out_pos=np.empty((n_steps, n, 3)),
        out_rot=np.empty((n_steps, n, 3, 3)),
        stats=np.zeros((n_steps, ek.N_STATS)),
        rec_pos=np.zeros((n_steps * per_step, n, 3)),
        rec_rot=np.zeros((n_steps * per_step, n, 3, 3)),
    )


def _jumped(design: Design, props, stats, jump_energy: float):
    """(k,) bool: the steps that ran whose largest kinetic energy exceeds ``jump_energy`` times
    the magnetic energy scale sum_e A l0 |M_e| |B| (|B| the larger of the step's start and end
    fields)."""
    b_norm = np.linalg.norm(design.fields, axis=1)
    b_scale = np.maximum(b_norm, np.concatenate([[0.0], b_norm[:-1]]))
    volume = props[:, P_AREA] * props[:, P_LENGTH]
    e_mag = (volume * np.linalg.norm(design.magnetization, axis=1)).sum()
    status = stats[:, ek.STATUS].astype(int)
    return (status == ek.OK) & (stats[:, ek.KINETIC] > jump_energy * e_mag * b_scale)


def _reasons(stats, converged, residual, tolerance: float, duration: float) -> tuple[str, ...]:
    """Why each step did not converge ("" where it did), from the kernel's ``stats``."""
    reasons = []
    for k, status in enumerate(stats[:, ek.STATUS].astype(int)):
        if status == ek.BLEW_UP:
            reasons.append(
                f"the state became non-finite; returned the last finite state, "
                f"{stats[k, ek.STATE_TIME]:.4g} s into the step"
            )
        elif status == ek.NOT_RUN:
            reasons.append("not run: an earlier step blew up; the last finite state is returned")
        elif not converged[k]:
            reasons.append(
                f"residual {residual[k]:.3g} is not below the tolerance {tolerance:.3g} "
                f"after {duration:.4g} s"
            )
        else:
            reasons.append("")
    return tuple(reasons)


def _residual_scales(structure, props):
    """(n, 2): l0^2 / EI and l0 / EI per node (the residual's scales: docs/model.md, "The
    explicit scheme")."""
    ei = np.zeros(structure.n_nodes)
    for end in (0, 1):
        np.maximum.at(ei, structure.elements[:, end], props[:, [P_EI2, P_EI3]].min(axis=1))
    l0 = props[:, P_LENGTH].mean()
    inv = np.divide(1.0, ei, out=np.zeros_like(ei), where=ei > 0)  # 0: a node of no element
    return np.stack([l0**2 * inv, l0 * inv], axis=1)


def _update_coefficients(mass, inertia, free, turns, damping, damping_model, time_step):
    """Central-difference coefficients with damping folded in, for :func:`ek.node_update`.

    Translation: v+ = (m - dt c / 2) / (m + dt c / 2) v- + dt / (m + dt c / 2) f; rotation the
    same with the inertia tensor J and damping tensor C. ``free`` (n,) and ``turns`` (n,) bool:
    the nodes whose translation, and whose rotation, is free; held ones get zeros.
    """
    if damping_model == "mass":
        c_t, c_r = damping * mass, damping * inertia
    else:
        c_t = np.full_like(mass, damping)
        c_r = np.broadcast_to(damping * np.eye(3), inertia.shape)
    trans_coef = np.zeros((mass.shape[0], 2))
    rot_coef = np.zeros((mass.shape[0], 2, 3, 3))
    m, c = mass[free], 0.5 * time_step * c_t[free]
    trans_coef[free, 0] = (m - c) / (m + c)
    trans_coef[free, 1] = time_step / (m + c)
    j, c = inertia[turns], 0.5 * time_step * c_r[turns]
    inv = np.linalg.inv(j + c)
    rot_coef[turns, 0] = inv @ (j - c)
    rot_coef[turns, 1] = time_step * inv
    return trans_coef, rot_coef


def _path(fields, ends, stride, n_time, time_step, outputs):
    """The recorded frames as a :class:`Path`; ``ends`` (k,) is one past each step's last."""
    per_step = -(-n_time // stride)
    counts = np.diff(np.concatenate([[0], ends]))
    local = np.minimum((np.arange(per_step) + 1) * stride, n_time) * time_step
    step = np.repeat(np.arange(fields.shape[0]), counts)
    local_t = np.concatenate([local[:c] for c in counts])
    load = np.minimum(local_t / (0.5 * n_time * time_step), 1.0)
    starts = np.vstack([np.zeros((1, 3)), fields[:-1]])
    return Path(
        step=step,
        load=load,
        fields=starts[step] + load[:, None] * (fields - starts)[step],
        nodes=outputs.rec_pos[: ends[-1]],
        rotations=outputs.rec_rot[: ends[-1]],
        time=step * (n_time * time_step) + local_t,
    )


def solve_explicit_batch(
    structure: Structure,
    designs: Iterable[Design],
    options: ExplicitOptions | None = None,
    *,
    symmetry: str = "auto",
) -> BatchResult:
    """:func:`solve_explicit` for each of ``designs`` (same number of field steps), in threads.

    The compiled solve releases the GIL, so the designs run in parallel on all cores.
    ``options`` is an :class:`ExplicitOptions` (default: the paper's settings) and
    ``symmetry`` that of :func:`solve_explicit`; no path is recorded.
    """
    batch = list(designs)
    if not batch:
        raise ValueError("designs: expected at least one design")
    if len({d.n_steps for d in batch}) != 1:
        raise ValueError("designs: every design needs the same number of field steps")

    def solve(design: Design) -> SimulationResult:
        return solve_explicit(structure, design, options, record_path=False, symmetry=symmetry)

    with ThreadPoolExecutor(max_workers=min(len(batch), os.cpu_count() or 1)) as pool:
        results = list(pool.map(solve, batch))
    return BatchResult(
        nodes=np.stack([r.nodes for r in results]),
        rotations=np.stack([r.rotations for r in results]),
        converged=np.stack([r.converged for r in results]),
        stable=np.stack([r.stable for r in results]),
        jumped=np.stack([r.jumped for r in results]),
        iterations=np.stack([r.iterations for r in results]),
        left_plane=np.stack([r.left_plane for r in results]),
        solver="explicit",
    )
