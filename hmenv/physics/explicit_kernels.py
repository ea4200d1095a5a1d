"""numba kernels of the explicit solver: the paper's Appendix A on flat float64 arrays.

Internal forces either from the rod model's energy (:func:`rod_forces`, the discrete rod of
``kernels``) or from the paper's incremental co-rotational two-node elements (Eq. 18-26, linear
Euler-Bernoulli stiffness in the co-rotated frame, :func:`element_forces`); lumped nodal mass
and rotary inertia, velocity damping (Eq. 28) and central differences (Eq. 30). Nothing here
allocates inside the time loop. :func:`solve` takes an :data:`ExplicitModel`, an
:data:`ExplicitState` and :data:`ExplicitOutputs`.

Shapes (n nodes, e elements, k field steps, F recorded frames):
    pos (n, 3) m, vel (n, 3) m/s: node positions and velocities (velocities at half steps).
    rot (n, 3, 3): node rotations from the reference configuration.
    omega (n, 3) rad/s: node angular velocities in the node's reference (body) frame,
        so that dR/dt = R [omega]x.
    dth (n, 3) rad: each node's spatial rotation increment over the last time step,
        R_new = exp([dth]x) R_old.
    elem_frame (e, 3, 3): the co-rotated element triads, columns d1 (along the chord), d2, d3.
    elem_force (e, 6): local element forces [N, T, M_Ay, M_By, M_Az, M_Bz] (N, N m): axial
        force, torque, and the bending moments about d2 and d3 at nodes A and B.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from ..layout import P_AREA, P_EA, P_EI2, P_EI3, P_GJ, P_LENGTH
from .arrays import copy_into
from .kernels import GRADIENT, element_terms, element_workspace, magnetic_couple
from .rotations import exp_into

#: LLVM fast-math flags: reassociation and fused multiply-add, but NaN and inf stay honest
#: (the blow-up check relies on them; error_model="numpy" lets x / 0 give inf, not raise).
_FAST = {"nsz", "arcp", "contract", "reassoc"}
#: Time steps between two snapshots of the state (the last finite state is returned on blow-up).
CHECK_STRIDE = 1000

#: Status codes written to ``stats[:, STATUS]``.
OK, BLEW_UP, NOT_RUN = 0, 1, 2
#: Columns of ``stats``: largest scaled free-node force and moment at the end of the step,
#: largest kinetic energy during the step (J), time steps taken, status, index one past the
#: step's last recorded frame, and the simulated time (s) into the step of the returned state.
FORCE, MOMENT, KINETIC, STEPS, STATUS, FRAME_END, STATE_TIME = range(7)
N_STATS = 7

#: What a run of :func:`solve` reads and never changes (n nodes, e elements, k field steps).
#: The kernels unpack it once at their top (numba passes named tuples between compiled
#: functions more slowly than plain arguments, and reads their fields more slowly in a loop).
ExplicitModel = namedtuple(
    "ExplicitModel",
    [
        "conn",  # (e, 2) int: the node indices of each element
        "props",  # (e, 7): element constants, columns layout.PROPERTY_COLUMNS
        "frames",  # (e, 3, 3): reference triads, columns d1 (along the element), d2, d3
        "mag",  # (e, 3) A/m: reference magnetization
        "trans_coef",  # (n, 2): v_new = c0 v_old + c1 f (c1 = 0: position held), node_update
        "rot_coef",  # (n, 2, 3, 3): omega_new = A omega_old + B (...) (B = 0: rotation held)
        "mass",  # (n,) kg: lumped mass of the free nodes (0 where the position is held)
        "inertia",  # (n, 3, 3) kg m^2: lumped rotary inertia in the node's reference frame
        "fields",  # (k, 3) T: the applied field at the end of each field step
        "time_step",  # s
        "n_time",  # int: time steps per field step (the ramp takes the first half)
        "rod_model",  # bool: forces from rod_forces, else from the paper's element_forces
        "axial_magnetic",  # bool: element_forces adds Eq. 13's axial force -A B1 M1
        "record_stride",  # int: time steps between recorded frames; 0 records none
        "node_scale",  # (n, 2): each node's force and moment scales of the residual (stats)
    ],
)
#: The state :func:`solve` advances in place, from the reference state at rest.
ExplicitState = namedtuple(
    "ExplicitState",
    [
        "pos",  # (n, 3) m: node positions
        "vel",  # (n, 3) m/s: node velocities (at half steps)
        "rot",  # (n, 3, 3): node rotations from the reference configuration
        "omega",  # (n, 3) rad/s: angular velocities in the node's reference (body) frame
        "elem_frame",  # (e, 3, 3): co-rotated element triads (element_forces only)
        "elem_force",  # (e, 6) N, N m: local element forces (element_forces only)
    ],
)
#: What :func:`solve` writes.
ExplicitOutputs = namedtuple(
    "ExplicitOutputs",
    [
        "out_pos",  # (k, n, 3) m: the positions at the end of each field step
        "out_rot",  # (k, n, 3, 3): the rotations at the end of each field step
        "stats",  # (k, N_STATS): each step's figures, columns FORCE ... STATE_TIME
        "rec_pos",  # (F, n, 3) m: every record_stride-th state's positions, and each step's last
        "rec_rot",  # (F, n, 3, 3): their rotations
    ],
)


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def element_forces(
    pos,
    rot,
    dth,
    elem_frame,
    elem_force,
    conn,
    props,
    frames,
    mag,
    field,
    axial_magnetic,
    force,
    torque,
):
    """Out-of-balance nodal forces (n, 3) N and moments (n, 3) N m into ``force``, ``torque``.

    Advances each element's co-rotated triad and its local forces by the increments from the
    previous state (Eq. 18-26): ``dth`` is consumed as the rotation increment of every node.
    ``props`` (e, 7) has the columns of ``layout.PROPERTY_COLUMNS``; ``frames``
    (e, 3, 3) the reference triads; ``mag`` (e, 3) A/m the reference magnetization; ``field``
    (3,) T the applied field. The result is external minus internal force (Eq. 28, no damping).
    """
    force[:] = 0.0
    torque[:] = 0.0
    for e in range(conn.shape[0]):
        a = conn[e, 0]
        b = conn[e, 1]
        length, e1x, e1y, e1z = _chord(pos, a, b)
        sx, sy, sz, cos_ab, twist, gx, gy, gz = _rigid_rotation(
            elem_frame, e, dth, a, e1x, e1y, e1z
        )
        rot_ay, rot_az, rot_bx, rot_by, rot_bz = _deformational_rotations(
            elem_frame, e, dth, a, b, gx, gy, gz
        )
        axial, tor, m_ay, m_by, m_az, m_bz = _advance_local_forces(
            elem_force, e, props, length, rot_ay, rot_az, rot_bx, rot_by, rot_bz
        )
        if axial_magnetic:
            # Eq. 13, first line: -A B1 M1 along d1 (M1: reference axial component of M).
            b1 = field[0] * e1x + field[1] * e1y + field[2] * e1z
            m1 = mag[e, 0] * frames[e, 0, 0] + mag[e, 1] * frames[e, 1, 0]
            m1 += mag[e, 2] * frames[e, 2, 0]
            axial -= props[e, P_AREA] * b1 * m1
        e1 = (e1x, e1y, e1z)
        d2, d3 = _advance_triad(elem_frame, e, twist, sx, sy, sz, cos_ab, e1x, e1y, e1z)
        local = (axial, tor, m_ay, m_by, m_az, m_bz)
        _add_element_loads(force, torque, a, b, length, local, e1, d2, d3)
        # Eq. 13, second line, lumped: each node gets (A l0 / 2) (R_i M) x B.
        half = 0.5 * props[e, P_AREA] * props[e, P_LENGTH]
        for node in (a, b):
            couple, _ = magnetic_couple(rot[node], mag[e], field)
            for i in range(3):
                torque[node, i] += half * couple[i]


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _chord(pos, a, b):
    """Eq. 18-19: (length m, unit direction (3 floats)) of the current chord from node ``a``
    to node ``b`` of ``pos`` (n, 3) m."""
    cx = pos[b, 0] - pos[a, 0]
    cy = pos[b, 1] - pos[a, 1]
    cz = pos[b, 2] - pos[a, 2]
    length = math.sqrt(cx * cx + cy * cy + cz * cz)
    return length, cx / length, cy / length, cz / length


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _rigid_rotation(elem_frame, e, dth, a, e1x, e1y, e1z):
    """Eq. 20: element ``e``'s rigid rotation increment g (rad), the swing taking its old
    d1^a (elem_frame[e] (3, 3), column 0) to the chord's direction d1^b = (e1x, e1y, e1z)
    plus node ``a``'s twist about d1^a (from ``dth`` (n, 3) rad). Returns (s = d1^a x d1^b
    (3 floats), the swing's cosine, the twist rad, g (3 floats))."""
    p1x, p1y, p1z = elem_frame[e, 0, 0], elem_frame[e, 1, 0], elem_frame[e, 2, 0]
    sx = p1y * e1z - p1z * e1y
    sy = p1z * e1x - p1x * e1z
    sz = p1x * e1y - p1y * e1x
    sin_ab = math.sqrt(sx * sx + sy * sy + sz * sz)
    cos_ab = p1x * e1x + p1y * e1y + p1z * e1z
    if sin_ab < 1e-3 and cos_ab > 0.0:  # angle / sin(angle) by its series, to 1e-19
        s2 = sin_ab * sin_ab
        scale = 1.0 + s2 * (1.0 / 6.0 + s2 * (3.0 / 40.0 + s2 * (5.0 / 112.0)))
    else:
        scale = math.atan2(sin_ab, cos_ab) / sin_ab
    gsx = scale * sx
    gsy = scale * sy
    gsz = scale * sz
    twist = dth[a, 0] * p1x + dth[a, 1] * p1y + dth[a, 2] * p1z
    gx = twist * p1x + gsx
    gy = twist * p1y + gsy
    gz = twist * p1z + gsz
    return sx, sy, sz, cos_ab, twist, gx, gy, gz


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _deformational_rotations(elem_frame, e, dth, a, b, gx, gy, gz):
    """Eq. 22: the rotation increments of nodes ``a`` and ``b`` (``dth`` (n, 3) rad) without
    the rigid part (gx, gy, gz) rad, in element ``e``'s old local frame (elem_frame[e] (3,
    3)): (about d2 and d3 at a, about d1, d2 and d3 at b) (rad)."""
    p1x, p1y, p1z = elem_frame[e, 0, 0], elem_frame[e, 1, 0], elem_frame[e, 2, 0]
    p2x, p2y, p2z = elem_frame[e, 0, 1], elem_frame[e, 1, 1], elem_frame[e, 2, 1]
    p3x, p3y, p3z = elem_frame[e, 0, 2], elem_frame[e, 1, 2], elem_frame[e, 2, 2]
    ux = dth[a, 0] - gx
    uy = dth[a, 1] - gy
    uz = dth[a, 2] - gz
    rot_ay = ux * p2x + uy * p2y + uz * p2z
    rot_az = ux * p3x + uy * p3y + uz * p3z
    ux = dth[b, 0] - gx
    uy = dth[b, 1] - gy
    uz = dth[b, 2] - gz
    rot_bx = ux * p1x + uy * p1y + uz * p1z
    rot_by = ux * p2x + uy * p2y + uz * p2z
    rot_bz = ux * p3x + uy * p3y + uz * p3z
    return rot_ay, rot_az, rot_bx, rot_by, rot_bz


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _advance_local_forces(elem_force, e, props, length, rot_ay, rot_az, rot_bx, rot_by, rot_bz):
    """Eq. 23-25 in Eq. 5: element ``e``'s local forces elem_force[e] (6,) advanced by the
    linear increments (cubic bending) of its deformational rotations (rad, as returned by
    :func:`_deformational_rotations`), the axial force from the chord's ``length`` m. Returns
    them, (N, T, M_Ay, M_By, M_Az, M_Bz) (N, N m)."""
    l0 = props[e, P_LENGTH]
    k2 = props[e, P_EI2] / l0
    k3 = props[e, P_EI3] / l0
    tor = elem_force[e, 1] + props[e, P_GJ] / l0 * rot_bx
    m_ay = elem_force[e, 2] + k2 * (4.0 * rot_ay + 2.0 * rot_by)
    m_by = elem_force[e, 3] + k2 * (2.0 * rot_ay + 4.0 * rot_by)
    m_az = elem_force[e, 4] + k3 * (4.0 * rot_az + 2.0 * rot_bz)
    m_bz = elem_force[e, 5] + k3 * (2.0 * rot_az + 4.0 * rot_bz)
    # Axial: the sum of the increments EA dl / l0 is EA (l - l0) / l0 exactly.
    axial = props[e, P_EA] * (length - l0) / l0
    elem_force[e, 0] = axial
    elem_force[e, 1] = tor
    elem_force[e, 2] = m_ay
    elem_force[e, 3] = m_by
    elem_force[e, 4] = m_az
    elem_force[e, 5] = m_bz
    return axial, tor, m_ay, m_by, m_az, m_bz


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _advance_triad(elem_frame, e, twist, sx, sy, sz, cos_ab, e1x, e1y, e1z):
    """Element ``e``'s new co-rotated triad into elem_frame[e] (3, 3): twist the old d2 about
    d1^a by ``twist`` rad, then swing it with the smallest rotation taking d1^a to d1^b =
    (e1x, e1y, e1z), I + [s]x + [s]x^2 / (1 + cos_ab) with s = d1^a x d1^b = (sx, sy, sz);
    re-orthogonalise against d1^b; d3 = d1 x d2."""
    p2x, p2y, p2z = elem_frame[e, 0, 1], elem_frame[e, 1, 1], elem_frame[e, 2, 1]
    p3x, p3y, p3z = elem_frame[e, 0, 2], elem_frame[e, 1, 2], elem_frame[e, 2, 2]
    if abs(twist) < 1e-4:  # cos and sin by their series, exact to double precision
        t2 = twist * twist
        ct = 1.0 - t2 * (0.5 - t2 / 24.0)
        st = twist * (1.0 - t2 / 6.0)
    else:
        ct = math.cos(twist)
        st = math.sin(twist)
    qx = ct * p2x + st * p3x
    qy = ct * p2y + st * p3y
    qz = ct * p2z + st * p3z
    wx = sy * qz - sz * qy
    wy = sz * qx - sx * qz
    wz = sx * qy - sy * qx
    inv = 1.0 / (1.0 + cos_ab)
    d2x = qx + wx + (sy * wz - sz * wy) * inv
    d2y = qy + wy + (sz * wx - sx * wz) * inv
    d2z = qz + wz + (sx * wy - sy * wx) * inv
    dot = d2x * e1x + d2y * e1y + d2z * e1z
    d2x -= dot * e1x
    d2y -= dot * e1y
    d2z -= dot * e1z
    inv = 1.0 / math.sqrt(d2x * d2x + d2y * d2y + d2z * d2z)
    d2x *= inv
    d2y *= inv
    d2z *= inv
    d3x = e1y * d2z - e1z * d2y
    d3y = e1z * d2x - e1x * d2z
    d3z = e1x * d2y - e1y * d2x
    elem_frame[e, 0, 0] = e1x
    elem_frame[e, 1, 0] = e1y
    elem_frame[e, 2, 0] = e1z
    elem_frame[e, 0, 1] = d2x
    elem_frame[e, 1, 1] = d2y
    elem_frame[e, 2, 1] = d2z
    elem_frame[e, 0, 2] = d3x
    elem_frame[e, 1, 2] = d3y
    elem_frame[e, 2, 2] = d3z
    return (d2x, d2y, d2z), (d3x, d3y, d3z)


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _add_element_loads(force, torque, a, b, length, local, e1, d2, d3):
    """Eq. 26: subtract an element's local nodal forces ``local`` (N, T, M_Ay, M_By, M_Az,
    M_Bz) (N, N m), turned to global on its new triad ``e1``, ``d2``, ``d3`` (3 floats each),
    from ``force`` and ``torque`` (n, 3) at its nodes ``a`` and ``b``, with the shear from
    moment balance on the current chord of ``length`` m."""
    axial, tor, m_ay, m_by, m_az, m_bz = local
    e1x, e1y, e1z = e1
    d2x, d2y, d2z = d2
    d3x, d3y, d3z = d3
    f_bz = (m_ay + m_by) / length
    f_by = -(m_az + m_bz) / length
    fx = axial * e1x + f_by * d2x + f_bz * d3x
    fy = axial * e1y + f_by * d2y + f_bz * d3y
    fz = axial * e1z + f_by * d2z + f_bz * d3z
    force[a, 0] += fx
    force[a, 1] += fy
    force[a, 2] += fz
    force[b, 0] -= fx
    force[b, 1] -= fy
    force[b, 2] -= fz
    torque[a, 0] -= -tor * e1x + m_ay * d2x + m_az * d3x
    torque[a, 1] -= -tor * e1y + m_ay * d2y + m_az * d3y
    torque[a, 2] -= -tor * e1z + m_ay * d2z + m_az * d3z
    torque[b, 0] -= tor * e1x + m_by * d2x + m_bz * d3x
    torque[b, 1] -= tor * e1y + m_by * d2y + m_bz * d3y
    torque[b, 2] -= tor * e1z + m_by * d2z + m_bz * d3z


@njit(cache=True, error_model="numpy")
def rod_forces(pos, rot, conn, props, frames, mag, field, force, torque, ws):
    """Out-of-balance nodal forces (n, 3) N and moments (n, 3) N m into ``force``, ``torque``:
    minus the gradient of the rod model's energy (elastic and magnetic, ``kernels.element_terms``)
    in the spatial variations x += dx, R <- exp([dtheta]x) R. A function of the state alone,
    so the dynamics settles on the static solver's equilibria. ``ws`` is
    ``kernels.element_workspace()``; the other arguments are those of :func:`element_forces`.
    """
    force[:] = 0.0
    torque[:] = 0.0
    ge, he, s3, v3, grad, sm, vm = ws
    for e in range(conn.shape[0]):
        a = conn[e, 0]
        b = conn[e, 1]
        element_terms(
            pos[a], pos[b], rot[a], rot[b], frames[e], props[e], mag[e], field, GRADIENT, ge, he,
            s3, v3, grad, sm, vm,
        )  # fmt: skip
        for i in range(3):
            force[a, i] -= ge[i]
            torque[a, i] -= ge[3 + i]
            force[b, i] -= ge[6 + i]
            torque[b, i] -= ge[9 + i]


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def node_update(
    pos,
    vel,
    rot,
    omega,
    dth,
    force,
    torque,
    trans_coef,
    rot_coef,
    mass,
    inertia,
    time_step,
    work_v,
    work_m,
):
    """One central-difference step (Eq. 30) of every free node; returns the kinetic energy (J).

    ``trans_coef`` (n, 2): v_new = c0 v_old + c1 f. ``rot_coef`` (n, 2, 3, 3): omega_new =
    A omega_old + B (R^T m - omega x J omega), both with the damping folded in (central
    velocities, so damping never limits the time step). A node with c1 = 0 is held in place
    (a clamp or a pin), one with B = 0 does not turn (a clamp).
    ``mass`` (n,) kg and ``inertia`` (n, 3, 3) kg m^2 (node reference frame) give the kinetic
    energy of the velocities before the step. Writes the spatial rotation increment into
    ``dth``. ``work_v`` (3,), ``work_m`` (3, 3) are scratch. Returns inf if the state stopped
    being finite.
    """
    kinetic = 0.0
    finite = True
    for i in range(pos.shape[0]):
        if trans_coef[i, 1] != 0.0:  # the position is free
            kinetic, s2 = _step_position(pos, vel, force, trans_coef, mass, time_step, i, kinetic)
            if not s2 < 1e300:
                finite = False
        if rot_coef[i, 1, 0, 0] == 0.0:  # the rotation is held (a clamp)
            continue
        kinetic = _step_angular_velocity(
            rot, omega, dth, torque, rot_coef, inertia, time_step, i, kinetic, work_v
        )
        exp_into(dth[i], work_m)
        for k in range(3):
            r0, r1, r2 = rot[i, 0, k], rot[i, 1, k], rot[i, 2, k]
            for j in range(3):
                rot[i, j, k] = work_m[j, 0] * r0 + work_m[j, 1] * r1 + work_m[j, 2] * r2
    if not finite:
        return math.inf
    return kinetic


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _step_position(pos, vel, force, trans_coef, mass, time_step, i, kinetic):
    """Node ``i``'s central-difference step in position (v_new = c0 v_old + c1 f, x += dt
    v_new; :func:`node_update`'s arguments). Returns (``kinetic`` J plus the node's kinetic
    energy of translation before the step, |v_new|^2 (m/s)^2)."""
    c0 = trans_coef[i, 0]
    c1 = trans_coef[i, 1]
    s2 = 0.0
    for j in range(3):
        kinetic += 0.5 * mass[i] * vel[i, j] * vel[i, j]
        vj = c0 * vel[i, j] + c1 * force[i, j]
        vel[i, j] = vj
        pos[i, j] += time_step * vj
        s2 += vj * vj
    return kinetic, s2


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _step_angular_velocity(
    rot, omega, dth, torque, rot_coef, inertia, time_step, i, kinetic, work_v
):
    """Node ``i``'s central-difference step in rotation: omega_new = A omega_old + B (R^T m -
    omega x J omega) and its spatial rotation increment dth[i] = dt R omega_new (rad); R
    itself is left to the caller (:func:`node_update`'s arguments). Returns ``kinetic`` J plus
    the node's kinetic energy of rotation before the step; ``work_v`` (3,) is scratch."""
    # Body-frame torque minus the gyroscopic term, then the damped update.
    for j in range(3):
        work_v[j] = (
            rot[i, 0, j] * torque[i, 0] + rot[i, 1, j] * torque[i, 1] + rot[i, 2, j] * torque[i, 2]
        )
    jw0 = inertia[i, 0, 0] * omega[i, 0] + inertia[i, 0, 1] * omega[i, 1]
    jw0 += inertia[i, 0, 2] * omega[i, 2]
    jw1 = inertia[i, 1, 0] * omega[i, 0] + inertia[i, 1, 1] * omega[i, 1]
    jw1 += inertia[i, 1, 2] * omega[i, 2]
    jw2 = inertia[i, 2, 0] * omega[i, 0] + inertia[i, 2, 1] * omega[i, 1]
    jw2 += inertia[i, 2, 2] * omega[i, 2]
    work_v[0] -= omega[i, 1] * jw2 - omega[i, 2] * jw1
    work_v[1] -= omega[i, 2] * jw0 - omega[i, 0] * jw2
    work_v[2] -= omega[i, 0] * jw1 - omega[i, 1] * jw0
    o0, o1, o2 = omega[i, 0], omega[i, 1], omega[i, 2]
    kinetic += 0.5 * (o0 * jw0 + o1 * jw1 + o2 * jw2)
    for j in range(3):
        omega[i, j] = (
            rot_coef[i, 0, j, 0] * o0
            + rot_coef[i, 0, j, 1] * o1
            + rot_coef[i, 0, j, 2] * o2
            + rot_coef[i, 1, j, 0] * work_v[0]
            + rot_coef[i, 1, j, 1] * work_v[1]
            + rot_coef[i, 1, j, 2] * work_v[2]
        )
    for j in range(3):
        dth[i, j] = time_step * (
            rot[i, j, 0] * omega[i, 0] + rot[i, j, 1] * omega[i, 1] + rot[i, j, 2] * omega[i, 2]
        )
    return kinetic


@njit(cache=True, inline="always")
def _internal_forces(
    rod_model, pos, rot, dth, elem_frame, elem_force, conn, props, frames, mag, field,
    axial_magnetic, force, torque, ws,
):  # fmt: skip
    """Nodal forces and torques into ``force``, ``torque``: from the rod model's energy
    (:func:`rod_forces`) if ``rod_model``, else from the paper's incremental elements
    (:func:`element_forces`)."""
    if rod_model:
        rod_forces(pos, rot, conn, props, frames, mag, field, force, torque, ws)
    else:
        element_forces(
            pos, rot, dth, elem_frame, elem_force, conn, props, frames, mag, field,
            axial_magnetic, force, torque,
        )  # fmt: skip


#: Scratch of :func:`solve` for n nodes: ``dth`` (n, 3) rad; ``force``, ``torque`` (n, 3) N,
#: N m; ``field`` (3,) T, the field of the current time step, and ``start`` (3,) T, the field
#: the current step ramps from; ``work_v`` (3,), ``work_m`` (3, 3) of :func:`node_update`;
#: ``ws`` the ``kernels.element_workspace()`` of :func:`rod_forces`; ``snap_pos`` (n, 3),
#: ``snap_rot`` (n, 3, 3) the last finite snapshot of the state (every CHECK_STRIDE steps).
_Scratch = namedtuple(
    "_Scratch",
    ["dth", "force", "torque", "field", "start", "work_v", "work_m", "ws", "snap_pos", "snap_rot"],
)


@njit(cache=True, fastmath=_FAST, error_model="numpy", nogil=True)
def solve(model, state, outputs):
    """Run every field step of one design: an :data:`ExplicitModel`, its :data:`ExplicitState`
    (advanced in place) and :data:`ExplicitOutputs` (written); returns the number of recorded
    frames.

    ``model.rod_model`` takes the internal forces from :func:`rod_forces`, otherwise from the
    paper's incremental :func:`element_forces` (which reads and advances ``state.elem_frame``,
    ``state.elem_force``).

    Field step k ramps the field linearly from ``fields[k - 1]`` (zero for k = 0) to
    ``fields[k]`` over its first ``n_time // 2`` time steps and holds it over the rest, starting
    from the state the previous step ended in. Writes the state at the end of each step into
    ``out_pos`` and ``out_rot``, the step's figures into ``stats`` (the end forces and moments
    of node i scaled by ``node_scale[i, 0]`` and ``node_scale[i, 1]``), and every
    ``record_stride``-th state (and each step's last; none if ``record_stride`` is 0) into
    ``rec_pos``, ``rec_rot``. On a non-finite state the step stops, the last finite snapshot of
    positions and rotations (taken every CHECK_STRIDE time steps) is returned, and later steps
    are marked NOT_RUN.
    """
    pos, rot = state.pos, state.rot
    out_pos, out_rot, stats = outputs.out_pos, outputs.out_rot, outputs.stats
    fields = model.fields
    n = pos.shape[0]
    scratch = _Scratch(
        np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(3), np.zeros(3),
        np.empty(3), np.empty((3, 3)), element_workspace(), pos.copy(), rot.copy(),
    )  # fmt: skip
    _internal_forces(
        model.rod_model, pos, rot, scratch.dth, state.elem_frame, state.elem_force, model.conn,
        model.props, model.frames, model.mag, scratch.field, model.axial_magnetic,
        scratch.force, scratch.torque, scratch.ws,
    )  # fmt: skip
    frame = 0
    failed = False
    for k in range(fields.shape[0]):
        stats[k, :] = 0.0
        if failed:
            stats[k, STATUS] = NOT_RUN
        else:
            steps, kmax, frame, failed, state_time = _field_step(
                model, state, outputs, scratch, k, frame
            )  # fmt: skip
            stats[k, STATE_TIME] = state_time
            if failed:
                stats[k, STATUS] = BLEW_UP
                stats[k, FORCE] = math.inf
                stats[k, MOMENT] = math.inf
            else:
                stats[k, FORCE], stats[k, MOMENT] = _end_residual(
                    scratch.force, scratch.torque, model.trans_coef, model.rot_coef,
                    model.node_scale,
                )  # fmt: skip
            stats[k, KINETIC] = kmax
            stats[k, STEPS] = steps
            for j in range(3):
                scratch.start[j] = fields[k, j]
        stats[k, FRAME_END] = frame
        out_pos[k] = pos
        out_rot[k] = rot
    return frame


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _field_step(model, state, outputs, scratch, k, frame):
    """Field step ``k`` of :func:`solve` (a :data:`_Scratch` ``scratch``), from recorded frame
    ``frame`` on: (time steps taken, largest kinetic energy J, frame after the step, whether
    the state became non-finite, simulated time s of the returned state into the step). On a
    non-finite state, restores the last finite snapshot of positions and rotations."""
    # The time loop reads plain locals, not the named tuples' fields (ExplicitModel).
    conn, props, frames, mag = model.conn, model.props, model.frames, model.mag
    trans_coef, rot_coef = model.trans_coef, model.rot_coef
    mass, inertia = model.mass, model.inertia
    fields, time_step, n_time = model.fields, model.time_step, model.n_time
    rod_model, axial_magnetic = model.rod_model, model.axial_magnetic
    record_stride = model.record_stride
    pos, vel, rot, omega = state.pos, state.vel, state.rot, state.omega
    elem_frame, elem_force = state.elem_frame, state.elem_force
    rec_pos, rec_rot = outputs.rec_pos, outputs.rec_rot
    dth, force, torque, field, start, work_v, work_m, ws, s_pos, s_rot = scratch
    ramp_time = 0.5 * n_time * time_step
    kmax = 0.0
    s_i = 0
    s_rec = frame
    for i in range(n_time):
        if i % CHECK_STRIDE == 0:
            copy_into(s_pos, pos)
            copy_into(s_rot, rot)
            s_i = i
            s_rec = frame
        kinetic = node_update(
            pos, vel, rot, omega, dth, force, torque, trans_coef, rot_coef, mass, inertia,
            time_step, work_v, work_m,
        )  # fmt: skip
        if kinetic == math.inf:
            copy_into(pos, s_pos)
            copy_into(rot, s_rot)
            return i + 1, kmax, s_rec, True, s_i * time_step
        if kinetic > kmax:
            kmax = kinetic
        load = min((i + 1) * time_step / ramp_time, 1.0)
        for j in range(3):
            field[j] = start[j] + load * (fields[k, j] - start[j])
        _internal_forces(
            rod_model, pos, rot, dth, elem_frame, elem_force, conn, props, frames, mag, field,
            axial_magnetic, force, torque, ws,
        )  # fmt: skip
        if record_stride > 0 and ((i + 1) % record_stride == 0 or i == n_time - 1):
            rec_pos[frame] = pos
            rec_rot[frame] = rot
            frame += 1
    return n_time, kmax, frame, False, n_time * time_step


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _end_residual(force, torque, trans_coef, rot_coef, node_scale):
    """(largest force, largest moment) over the free nodes, each node's scaled by
    ``node_scale`` (n, 2) (a NaN sticks); held components carry reactions, not out-of-balance
    loads, and are left out."""
    fmax = 0.0
    mmax = 0.0
    for i in range(force.shape[0]):
        f2 = 0.0
        m2 = 0.0
        if trans_coef[i, 1] != 0.0:
            f2 = force[i, 0] ** 2 + force[i, 1] ** 2 + force[i, 2] ** 2
            f2 *= node_scale[i, 0] ** 2
        if rot_coef[i, 1, 0, 0] != 0.0:
            m2 = torque[i, 0] ** 2 + torque[i, 1] ** 2 + torque[i, 2] ** 2
            m2 *= node_scale[i, 1] ** 2
        if f2 > fmax or f2 != f2:  # a NaN sticks
            fmax = f2
        if m2 > mmax or m2 != m2:
            mmax = m2
    return math.sqrt(fmax), math.sqrt(mmax)
