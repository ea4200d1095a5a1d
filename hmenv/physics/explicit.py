"""The paper's explicit solver (Appendix A): damped rod dynamics by central differences.

Each field step is a damped dynamic run of ``duration`` seconds: the field ramps linearly from
the previous step's field (zero before step 0) over the first half and is held over the second,
starting from the state the previous step ended in. What counts is the state at the end.

Choices the paper leaves open (all keyword arguments of :func:`solve_explicit`):

* **Damping.** The paper writes ``f_dmp = zeta x'``, ``m_dmp = zeta theta'`` with zeta = 20.
  Read as an absolute coefficient (N s/m) on the paper's beam at a real density (nodes of
  1.3e-6 kg), zeta / m = 1.5e7 1/s: the motion becomes a gradient flow whose first bending
  mode relaxes with a time constant of about 4000 s, and 2 s barely move the beam. Read as
  mass-proportional damping, ``f_dmp = zeta m x'`` and
  ``m_dmp = zeta J omega`` with zeta in 1/s, every mode decays as exp(-zeta t / 2); the
  paper's beam has damping ratio 0.16 on its first bending mode (61.7 rad/s at 2000 kg/m^3)
  and the 1 s hold shrinks any transient by exp(-10) ~ 5e-5. That is the default
  (``damping_model="mass"``); ``"absolute"`` keeps the literal reading. Damping uses central
  velocities, so it never limits the time step.
* **Density** (default 2000 kg/m^3): a silicone matrix (about 1070 kg/m^3) carrying the
  paper's 22 vol% of NdFeB (7600 kg/m^3, |M| = 114 of 513 kA/m) weighs about 2500 kg/m^3;
  2000 kg/m^3 keeps the paper's time step at half the stability limit of its beam. Mass is a
  numerical parameter: it changes the path, not the equilibrium. Nodes carry lumped mass
  rho A l0 / 2 and rotary inertia (rho l0 / 2) diag(I2 + I3, I2, I3) (element axes) from each
  element. An element of a rigid body (``Structure.rigidity`` f > 1: stiffness times f) gets
  density f rho, so its frequencies, and the critical time step, are unchanged.
* **Magnetic loads** (``element="paper"``). Each element gives each of its two nodes the
  couple (A l0 / 2) (R_i M) x B (R_i that node's rotation): the trapezoidal rule. (The rod
  model adds the rule's O(h^2) end correction; on the paper's cases the two differ by < 1e-3 L
  at 20 elements, and the difference falls as h^2.) The small axial force of Eq. 13 (first
  line), -A B1 M1 along d1, is off unless ``axial_magnetic_force=True``.
* **Residual.** At the end of each step: the largest out-of-balance force on a free node over
  EI / l0^2 and the largest moment over EI / l0 (whichever is larger), with l0 the mean
  element length and EI the node's own bending scale: the largest, over the node's elements,
  of the element's smaller bending stiffness (one value for a uniform beam). A rigid body's
  nodes are thus measured against its own stiffness, where the round-off of its large
  internal forces would otherwise read as an out-of-balance. Inertia and damping are
  not counted, so a residual near zero means static equilibrium.
* **Stability.** A damped central-difference step on a free node settles only at a stable
  equilibrium, so ``stable`` is ``converged``. (A perfectly symmetric state, such as a
  straight beam under an exactly antiparallel field, can rest on an unstable branch: no
  perturbation is ever created.)
* **Jumps.** A step ``jumped`` when the largest kinetic energy during it exceeds
  ``jump_energy`` times the magnetic energy scale sum_e A l0 |M_e| |B| (|B| the larger of the
  step's start and end fields). A snap-through releases a fixed fraction of the magnetic
  energy whatever the ramp rate; a quasi-static ramp's kinetic energy falls as 1 / ramp
  time^2. With the paper's 2 s steps the paper's designs and random hybrid designs stay below
  2e-3, steep but continuous passages (a field reversed onto M with a 5 degree tilt, 30 to 100
  mT) near 5e-3, a snap off a vanishing branch near 0.16; the default threshold is 0.02.
  Much shorter steps can flag fast continuous passages. At a snap the solver follows the
  damped dynamic path and lands on whichever stable branch the motion settles on.

Internal forces (``element``). The paper's co-rotational element (Eq. 18-26, ``"paper"``)
updates its triad and its local forces incrementally: it adds up rotation increments, which
commute only about a fixed axis. Planar paths, such as all of the paper's beam cases, are
exact. A 3-D path leaves a path-dependent error: the element triads drift in twist against
their nodes (0.2 to 0.3 rad on a bent and twisted table3 beam at 30 mT, local moments off by
their own size), so 3-D equilibria land 2 to 45 % of L from the static solver's, whatever the
ramp time and the imperfection. ``"rod"`` takes the forces from the rod model's
energy (``kernels.element_terms``: bending and twist through log(D_A^T D_B), stretch, the
Kirchhoff shear penalty, the magnetic potential with its end correction), a function of the
state alone. The dynamics is then that of the discrete rod the static solver solves, and the
state it settles in is one of the static solver's equilibria, picked by damped dynamics: on
3-D designs the two agree to 1e-12 L, in the plane the two elements to < 2e-3 L (20
elements). The default, ``"auto"``, takes ``"paper"`` where the problem is symmetric about the
x-z plane (``static.is_planar``, no ``imperfection``: the motion stays in the plane, where the
paper's element is exact and about 8 times cheaper per time step) and ``"rod"`` otherwise.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from ..design import Design
from ..layout import P_AREA, P_EI2, P_EI3, P_LENGTH
from ..structure import Structure
from . import explicit_kernels as ek
from .result import BatchResult, Path, SimulationResult
from .static import is_planar, left_plane

_log = logging.getLogger(__name__)
#: s, the paper's time step (Appendix A).
PAPER_TIME_STEP = 1e-5

#: kg/m^3, default mass density.
DEFAULT_DENSITY = 2000.0
#: Residual (see module docstring) below which a step counts as converged.
DEFAULT_TOLERANCE = 1e-6
#: Default threshold on (largest kinetic energy / magnetic energy scale) for ``jumped``.
DEFAULT_JUMP_ENERGY = 0.02
DAMPING_MODELS = ("mass", "absolute")
#: Internal force models: "auto" (the paper's element where the problem is symmetric about the
#: x-z plane, the rod model's otherwise), the rod model's energy, the paper's incremental element.
ELEMENTS = ("auto", "rod", "paper")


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
        time_step: s. None takes the paper's 1e-5 s where it is stable, and otherwise 0.9 of
            :func:`critical_time_step`, with a logged warning; a time step given above the
            limit raises ValueError.
        damping: zeta (paper: 20); 1/s for ``damping_model="mass"`` (f = zeta m v), N s/m
            and N m s for ``"absolute"`` (f = zeta v, m = zeta omega). See the module docstring.
        density: kg/m^3 of the lumped mass and rotary inertia.
        record_every: s of simulated time between recorded frames of ``result.path``
            (rounded to whole time steps; each step's last state is always recorded).
        damping_model: "mass" (default) or "absolute".
        axial_magnetic_force: add Eq. 13's axial force -A B1 M1 along each element.
        tolerance: a step is ``converged`` when its end residual is below this.
        jump_energy: threshold of the jump rule (module docstring).
        element: the internal forces: "rod", the rod model's energy (the discrete rod the
            static solver uses, ``kernels.element_terms``), "paper", the paper's incremental
            co-rotational element, or "auto" (default): "paper" for a problem symmetric about
            the x-z plane, "rod" otherwise (module docstring, Internal forces).
        imperfection: an out-of-plane field part along +y, as a fraction of each step's |B|
            (e.g. 1e-4): the small imperfection that lets a beam symmetric about the x-z plane
            leave it where the plane is unstable, as a real beam would (the perfect dynamics
            never does). 0 keeps the paper's fields.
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
    imperfection: float = 0.0

    def __post_init__(self):
        for name in ("duration", "damping", "density", "tolerance", "jump_energy",
                     "record_every"):  # fmt: skip
            object.__setattr__(self, name, _scalar(name, getattr(self, name)))
        if self.time_step is not None:
            object.__setattr__(self, "time_step", _scalar("time_step", self.time_step))
        imperfection = float(self.imperfection)
        if not math.isfinite(imperfection) or imperfection < 0:
            raise ValueError(f"imperfection: expected a finite number >= 0, got {imperfection!r}")
        object.__setattr__(self, "imperfection", imperfection)
        if self.damping_model not in DAMPING_MODELS:
            raise ValueError(
                f"damping_model: expected one of {DAMPING_MODELS}, got {self.damping_model!r}"
            )
        object.__setattr__(self, "axial_magnetic_force", bool(self.axial_magnetic_force))
        if self.element not in ELEMENTS:
            raise ValueError(f"element: expected one of {ELEMENTS}, got {self.element!r}")


def resolve_element(structure: Structure, design: Design, element: str = "auto") -> str:
    """ "rod" or "paper": ``element`` (one of :data:`ELEMENTS`) with "auto" resolved for
    ``design`` (fields as applied, imperfection included) on ``structure``."""
    if element not in ELEMENTS:
        raise ValueError(f"element: expected one of {ELEMENTS}, got {element!r}")
    if element == "auto":
        return "paper" if is_planar(structure, [design]) else "rod"
    return element


def explicit_options(options=None, **keywords) -> ExplicitOptions:
    """An :class:`ExplicitOptions` from ``options`` (one, or None) with ``keywords`` (its
    fields) on top; an unknown keyword raises ValueError naming it."""
    base = ExplicitOptions() if options is None else options
    if not isinstance(base, ExplicitOptions):
        raise ValueError(f"options: expected ExplicitOptions, got {type(base).__name__}")
    unknown = set(keywords) - set(ExplicitOptions.__dataclass_fields__)
    if unknown:
        raise ValueError(
            f"options: unknown explicit solver option(s) {sorted(unknown)}; known: "
            f"{sorted(ExplicitOptions.__dataclass_fields__)}"
        )
    return dataclasses.replace(base, **keywords) if keywords else base


def solve_explicit(
    structure: Structure,
    design: Design,
    options: ExplicitOptions | None = None,
    *,
    record_path: bool = True,
    **keywords,
) -> SimulationResult:
    """Equilibria of ``design`` on ``structure`` by the paper's explicit dynamics (Appendix A).

    Args:
        structure: the rod network; clamped nodes keep their reference position and R = I,
            pinned nodes their position.
        design: magnetization (n_elements, 3) A/m and fields (n_steps, 3) T.
        options: an :class:`ExplicitOptions` (default: the paper's settings).
        record_path: record ``result.path``; False leaves it None (faster, less memory).
        **keywords: fields of :class:`ExplicitOptions`, on top of ``options``.

    Returns:
        A :class:`SimulationResult` with solver "explicit": ``iterations`` counts time steps,
        ``residual`` is the scaled out-of-balance at the end of each step, ``stable`` equals
        ``converged``, and ``path.time`` is simulated time from the start of step 0 (s).
    """
    if not isinstance(structure, Structure):
        raise ValueError(f"structure: expected a Structure, got {type(structure).__name__}")
    if not isinstance(design, Design):
        raise ValueError(f"design: expected a Design, got {type(design).__name__}")
    design.check_fits(structure)
    opts = explicit_options(options, **keywords)
    duration, density = opts.duration, opts.density
    tolerance, jump_energy = opts.tolerance, opts.jump_energy
    perfect = design
    if opts.imperfection:
        tilt = opts.imperfection * np.linalg.norm(design.fields, axis=1)
        design = Design(design.magnetization, design.fields + tilt[:, None] * [0.0, 1.0, 0.0],
                        design.shear_modulus)  # fmt: skip
    element = resolve_element(structure, design, opts.element)
    if opts.axial_magnetic_force and element != "paper":
        raise ValueError(
            "axial_magnetic_force: Eq. 13's axial force belongs to element='paper' (the rod "
            f"model's magnetic energy has none); element {opts.element!r} is 'rod' here"
        )
    dt_crit = critical_time_step(structure, design, density=density, element=element)
    time_step = opts.time_step
    if time_step is None:
        time_step = PAPER_TIME_STEP if PAPER_TIME_STEP <= dt_crit else 0.9 * dt_crit
        if time_step != PAPER_TIME_STEP:
            _log.warning(
                "explicit solver: the paper's time step %.3g s is above this structure's "
                "stability limit %.3g s; using %.3g s", PAPER_TIME_STEP, dt_crit, time_step,
            )  # fmt: skip
    n_time = int(round(duration / time_step))
    if n_time < 2:
        raise ValueError(f"duration: {duration} s is shorter than two time steps ({time_step} s)")
    if time_step > dt_crit:
        raise ValueError(
            f"time_step: {time_step:.3g} s is above the stability limit; the largest stable "
            f"time step for this structure at density {density:g} kg/m^3 is {dt_crit:.3g} s"
        )
    damping, damping_model = opts.damping, opts.damping_model
    record_every, axial_magnetic_force = opts.record_every, opts.axial_magnetic_force

    props = np.ascontiguousarray(structure.element_properties(design.shear_modulus))
    mass, inertia = _lumped(structure, props, density)
    turns = mass > 0.0  # nodes whose rotation is free
    turns[structure.clamped] = False
    free = turns.copy()  # nodes whose position is free
    free[structure.pinned] = False
    trans_coef, rot_coef = _update_coefficients(
        mass, inertia, free, turns, damping, damping_model, time_step
    )

    n, n_steps = structure.n_nodes, design.n_steps
    stride = max(1, int(round(record_every / time_step))) if record_path else 0
    per_step = 0 if stride == 0 else -(-n_time // stride)
    rec_pos = np.zeros((n_steps * per_step, n, 3))
    rec_rot = np.zeros((n_steps * per_step, n, 3, 3))
    pos = structure.nodes.copy()
    rot = np.repeat(np.eye(3)[None], n, axis=0)
    out_pos = np.empty((n_steps, n, 3))
    out_rot = np.empty((n_steps, n, 3, 3))
    stats = np.zeros((n_steps, ek.N_STATS))
    ek.solve(
        pos, np.zeros((n, 3)), rot, np.zeros((n, 3)), structure.frames.copy(),
        np.zeros((structure.n_elements, 6)), structure.elements, props, structure.frames,
        design.magnetization, trans_coef, rot_coef, np.where(free, mass, 0.0), inertia,
        design.fields, time_step, n_time, element == "rod",
        bool(axial_magnetic_force), stride, _residual_scales(structure, props), out_pos, out_rot,
        stats, rec_pos, rec_rot,
    )  # fmt: skip

    residual = np.maximum(stats[:, ek.FORCE], stats[:, ek.MOMENT])
    status = stats[:, ek.STATUS].astype(int)
    converged = (status == ek.OK) & (residual < tolerance)
    b_norm = np.linalg.norm(design.fields, axis=1)
    b_scale = np.maximum(b_norm, np.concatenate([[0.0], b_norm[:-1]]))
    volume = props[:, P_AREA] * props[:, P_LENGTH]
    e_mag = (volume * np.linalg.norm(design.magnetization, axis=1)).sum()
    jumped = (status == ek.OK) & (stats[:, ek.KINETIC] > jump_energy * e_mag * b_scale)
    reasons = []
    for k in range(n_steps):
        if status[k] == ek.BLEW_UP:
            reasons.append(
                f"the state became non-finite; returned the last finite state, "
                f"{stats[k, ek.STATE_TIME]:.4g} s into the step"
            )
        elif status[k] == ek.NOT_RUN:
            reasons.append("not run: an earlier step blew up; the last finite state is returned")
        elif not converged[k]:
            reasons.append(
                f"residual {residual[k]:.3g} is not below the tolerance {tolerance:.3g} "
                f"after {n_time * time_step:.4g} s"
            )
        else:
            reasons.append("")

    path = None
    if stride:
        ends = stats[:, ek.FRAME_END].astype(int)
        path = _path(design.fields, ends, stride, n_time, time_step, rec_pos, rec_rot)
    return SimulationResult(
        nodes=out_pos,
        rotations=out_rot,
        converged=converged,
        stable=converged.copy(),
        jumped=jumped,
        iterations=stats[:, ek.STEPS].astype(np.int64),
        residual=residual,
        reason=tuple(reasons),
        path=path,
        solver="explicit",
        left_plane=left_plane(structure, out_pos, out_rot, [perfect]),
        exit_load=np.full(n_steps, np.nan),
    )


def _residual_scales(structure, props):
    """(n, 2): l0^2 / EI and l0 / EI per node (see the module docstring, Residual)."""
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


def _path(fields, ends, stride, n_time, time_step, rec_pos, rec_rot):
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
        nodes=rec_pos[: ends[-1]],
        rotations=rec_rot[: ends[-1]],
        time=step * (n_time * time_step) + local_t,
    )


def solve_explicit_batch(structure: Structure, designs, **options) -> BatchResult:
    """:func:`solve_explicit` for each of ``designs`` (same number of field steps), in threads.

    The compiled solve releases the GIL, so the designs run in parallel on all cores.
    ``options`` are the keywords of :func:`solve_explicit` (no path is recorded).
    """
    designs = list(designs)
    if not designs:
        raise ValueError("designs: expected at least one design")
    if len({d.n_steps for d in designs}) != 1:
        raise ValueError("designs: every design needs the same number of field steps")
    options["record_path"] = False
    with ThreadPoolExecutor(max_workers=min(len(designs), os.cpu_count() or 1)) as pool:
        results = list(pool.map(lambda d: solve_explicit(structure, d, **options), designs))
    return BatchResult(
        nodes=np.stack([r.nodes for r in results]),
        converged=np.stack([r.converged for r in results]),
        stable=np.stack([r.stable for r in results]),
        jumped=np.stack([r.jumped for r in results]),
        iterations=np.stack([r.iterations for r in results]),
        left_plane=np.stack([r.left_plane for r in results]),
    )
