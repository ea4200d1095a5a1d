"""numba kernel of the static solver: energy minimisation by Newton with field continuation.

Because the applied field is uniform, every load is conservative and a stable equilibrium is a
local minimum of the total potential energy. Each field step ramps the field from the previous
step's value by adaptive load increments (tangent predictor, second order on planar paths from
the last two tangents; Newton corrector). Intermediate increments correct on the plane normal
to the predictor with the load free (Riks), which stays quadratic where the path is steep and
the load-controlled tangent nearly singular; the last increment of a step, and any increment
where that fails, corrects at fixed load. An increment whose corrector fails, or meets an
indefinite tangent, is cut back. When the increment falls below the
minimum, the path has reached a limit point or left an unstable equilibrium: the solver then
minimises with a Levenberg-Marquardt shift (pseudo-transient continuation, the path that heavily
damped dynamics would take) to the next stable equilibrium, and flags the jump. Where that
descent fails at the critical load itself (a 3-D pitchfork, reached in tiny increments), it is
tried again from further along the ramp; where the shifted tangent hides the unstable modes (a
robot's identical arms, unstable together), the shift is tightened to the least that keeps it
positive definite (see docs/model.md, "Limit points and bifurcations in 3-D").
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from .arrays import borrowed, copy_into, keep_alive
from .banded import (
    cholesky_inplace,
    cholesky_shifted_into,
    cholesky_solve2_inplace,
    cholesky_solve_inplace,
)
from .kernels import (
    ENERGY,
    HESSIAN,
    Rod,
    apply_increment,
    assemble,
    assemble_out_of_plane,
    assemble_with_rate,
    element_workspace,
    kirchhoff_positions,
    magnetic_gradient,
)
from .rotations import exp_components_into
from .workqueue import next_index

#: The structure's kernel inputs, the same for every design: ``nodes0`` (n_nodes, 3) m the
#: reference positions; ``conn``, ``frames``, ``dof`` and ``planar`` as in :data:`kernels.Rod`;
#: ``n`` free DOFs, ``bw`` their half-bandwidth and ``profile`` (2, n) int the tangent's envelope
#: (see banded.py); ``node_index`` (n_nodes,) int the number of each movable node (-1: fixed in
#: place), ``node_bw`` and ``node_profile`` the node graph's half-bandwidth and envelope;
#: ``inv_len`` (n_nodes,) 1/m from :func:`inverse_node_lengths`; ``dof_out`` (n_nodes, 6) int,
#: ``n_out``, ``bw_out``, ``profile_out``: the numbering of the out-of-plane components (1, 3,
#: 5) of a planar model (of a chain: 3, 5), whose tangent block certifies 3-D stability (n_out = 0
#: for a 3-D model);
#: ``chain``: a planar chain clamped at its first node, solved in its rotations alone (``dof``
#: numbers the rotation about y only; the positions follow, see kernels.assemble_chain).
Model = namedtuple(
    "Model", ["nodes0", "conn", "frames", "dof", "n", "bw", "profile", "planar", "node_index",
              "node_bw", "node_profile", "inv_len", "dof_out", "n_out", "bw_out", "profile_out",
              "chain"],
)  # fmt: skip
#: One design's kernel inputs: ``props`` (e, 7) element constants (layout.PROPERTY_COLUMNS),
#: ``mag`` (e, 3) A/m reference magnetization, ``fields`` (n_steps, 3) T; the solve starts from
#: the state ``x0`` (n_nodes, 3) m, ``r0`` (n_nodes, 3, 3) under the field ``b0`` (3,) T (the
#: reference configuration and zero field, or where a planar path left the plane).
Loads = namedtuple("Loads", ["props", "mag", "fields", "x0", "r0", "b0"])
#: Solver options by name, all float64: the fields of :class:`static.StaticOptions`.
Options = namedtuple(
    "Options",
    ["tolerance", "path_tolerance", "max_rotation_increment", "min_load_increment",
     "max_iterations", "max_total_iterations", "max_shifted_iterations",
     "exit_load_tolerance", "max_tangent_turn"],
)  # fmt: skip
#: Results per field step (leading axis n_steps): ``x`` (., n_nodes, 3) m, ``r`` (., n_nodes,
#: 3, 3), ``status`` int (OK, ...), ``iterations`` int Newton iterations, ``stable`` and
#: ``jumped`` bool, ``residual`` float the last Newton step's size, ``exit_load`` float the
#: fraction of the step's ramp at which a certified planar path first lost out-of-plane
#: stability (NaN: it did not).
Outputs = namedtuple(
    "Outputs", ["x", "r", "status", "iterations", "stable", "jumped", "residual", "exit_load"]
)
#: The converged increments along the ramps (capacity F = x.shape[0]): ``x`` (F, n_nodes, 3),
#: ``r`` (F, n_nodes, 3, 3), ``step`` (F,) int, ``load`` (F,) in [0, 1], ``count`` (1,) int
#: the number written.
PathBuffer = namedtuple("PathBuffer", ["x", "r", "step", "load", "count"])
# Inside one solve, two plain tuples travel between the kernels below (numba passes named
# tuples between compiled functions about 1.5 times slower, measured on the whole solve):
# ``system`` = (rod, inv_len, diag, n, profile): the design's kernels.Rod, inv_len as in Model,
#     diag (n,) the Levenberg-Marquardt metric, n and the tangent's profile;
# ``scratch`` = (grad, band, work, delta, x_try, r_try, ws, rtmp, rout): grad and delta (n,),
#     band and work (n, bw + 1), x_try (n_nodes, 3), r_try (n_nodes, 3, 3), ws the element
#     workspace, rtmp and rout (3, 3).

# Status codes per step (see static.py: REASONS). LEFT_PLANE: a planar path lost out-of-plane
# stability and the solve stopped there, for the caller to continue in 3-D.
# AT_LIMIT: a chain model reached a limit point and stopped there, for :func:`solve_queue` to
# solve the design again by the full model.
OK, MAX_TOTAL, NOT_FINITE, STALLED, SKIPPED, LEFT_PLANE, AT_LIMIT = 0, 1, 2, 3, 4, 5, 6
#: ``certify`` values of :func:`solve`: no out-of-plane check (3-D models); check the end of
#: each field step only and stay in the plane (the planar idealisation, whose ``stable`` still
#: tells 3-D stability); check every converged increment and stop at the first loss.
#: (numpy integers, as kernels.HESSIAN is: one compilation of :func:`solve` for all three.)
NO_CERTIFICATE, CERTIFY, CERTIFY_AND_STOP = np.int64(0), np.int64(1), np.int64(2)
#: Newton steps in a row that may fail to shrink the smallest step so far before giving up.
STALL_LIMIT = np.int64(3)
#: Inverse iterations of a descent along negative curvature at the given shift, and then at
#: the least shift (:func:`_negative_curvature_step`).
FIRST_DESCENTS, MORE_DESCENTS = np.int64(6), np.int64(40)
#: Further descents after a failed jump, each from 10 times further along the ramp.
JUMP_RETRIES = 3
#: Increments per field step that may be cut back for turning the path's tangent too far
#: (Options.max_tangent_turn); past them a turn is accepted (where near-degenerate modes, a
#: robot's identical arms, swing the tangent at every increment, however small).
TURN_CUTS = 8
# Corrector outcomes.
_CONVERGED, _DIVERGED, _NAN = 0, 1, 2
# Newton tunings of :func:`_minimise`: the Armijo constant of sufficient decrease; the least
# fresh Levenberg-Marquardt shift and the largest tried (multiples of the metric); the least
# fraction of a Newton step that backtracking tries; the step size (rad, fraction of element
# length) below which a shifted step means a stationary point that is not a minimum; the size
# below which an unshifted step is taken whole, without the energy check.
ARMIJO, MIN_SHIFT, MAX_SHIFT, MIN_STEP_FRACTION = 1e-4, 1e-6, 1e12, 1e-9
STATIONARY_STEP, FULL_STEP = 1e-4, 0.05
#: A 3-D continuation of a problem symmetric about the x-z plane whose path comes back towards
#: the plane tries to return to it (:func:`_return_to_plane`) once it is this close to it
#: (:func:`_off_plane`: rad, fraction of element length), and takes the return where the state
#: it lands on is planar to PLANAR_AMPLITUDE.
RETURN_AMPLITUDE, PLANAR_AMPLITUDE = 0.5, 1e-9
#: Newton iterations a return may take: one past the meeting converges in two or three, from
#: a planar state next to the planar equilibrium; one short of it drifts off the plane slowly.
#: (A numpy integer, as STALL_LIMIT: a Python one would compile :func:`_minimise` again.)
RETURN_ITERATIONS = np.int64(4)
#: One field step's continuation state, a record that the kernels of :func:`_ramp` read and
#: update by name: ``load`` the fraction of the step's ramp reached, ``d_load`` the next
#: increment to try, ``trial`` this one, ``last_load`` the previous converged increment's load,
#: ``tol`` this increment's corrector tolerance, ``size`` its last Newton step, ``iterations``
#: the step's Newton iterations so far, ``it`` this increment's, ``outcome`` its corrector's
#: (_CONVERGED, ...), ``turn_cuts`` the cuts for a turning tangent; flags: ``have_factor``
#: (``work`` holds the factor of the tangent at the state), ``plane_ok`` (the normal-plane
#: corrector may be tried), ``tangent_ready`` (``next_tangent`` is the load tangent at the
#: state), ``have_last`` (``last_tangent`` is the previous increment's), ``predicted``,
#: ``on_plane`` (this increment's corrector leaves the load free), ``at_limit``,
#: ``plane_stable`` (the last certificate) and ``stop`` (the plane is lost: stop the solve);
#: ``off_plane`` the last converged state's :func:`_off_plane` and ``return_below`` the
#: amplitude below which the next return to the plane is tried (:func:`_return_to_plane`).
RAMP = np.dtype(
    [("load", np.float64), ("d_load", np.float64), ("trial", np.float64),
     ("last_load", np.float64), ("tol", np.float64), ("size", np.float64),
     ("off_plane", np.float64), ("return_below", np.float64),
     ("iterations", np.int64), ("it", np.int64), ("outcome", np.int64), ("turn_cuts", np.int64),
     ("have_factor", np.bool_), ("plane_ok", np.bool_), ("tangent_ready", np.bool_),
     ("have_last", np.bool_), ("predicted", np.bool_), ("on_plane", np.bool_),
     ("at_limit", np.bool_), ("plane_stable", np.bool_), ("stop", np.bool_)]
)  # fmt: skip


@njit(cache=True)
def _max_rotation(delta, dof):
    """max over nodes of |dtheta| (rad) in the increment ``delta``."""
    s = 0.0
    for node in range(dof.shape[0]):
        t = 0.0
        for i in range(3, 6):
            g = dof[node, i]
            if g >= 0:
                t += delta[g] ** 2
        s = max(s, t)
    return math.sqrt(s)


@njit(cache=True)
def _max_rotation_between(r1, r0):
    """max over nodes of the angle (rad) of R1 R0^T."""
    worst = 1.0  # cosine of the largest angle: cos = (tr(R1 R0^T) - 1) / 2
    for node in range(r1.shape[0]):
        tr = 0.0
        for i in range(3):
            for j in range(3):
                tr += r1[node, i, j] * r0[node, i, j]
        worst = min(worst, 0.5 * (tr - 1.0))
    return math.acos(max(-1.0, min(1.0, worst)))


@njit(cache=True)
def _step_size(delta, dof, inv_len):
    """max over nodes of |dtheta| (rad) and |dx| / l (l: the node's shortest element)."""
    s = 0.0
    for node in range(dof.shape[0]):
        dx = 0.0
        dr = 0.0
        for i in range(3):
            g = dof[node, i]
            if g >= 0:
                dx += delta[g] ** 2
            g = dof[node, 3 + i]
            if g >= 0:
                dr += delta[g] ** 2
        s = max(s, math.sqrt(dx) * inv_len[node], math.sqrt(dr))
    return s


@njit(cache=True, inline="always")
def _mean_rotation(delta, dof, a, b, i, scale):
    """scale times the mean of component i of the rotation increments of nodes a and b."""
    ga = dof[a, 3 + i]
    gb = dof[b, 3 + i]
    return 0.5 * scale * ((delta[ga] if ga >= 0 else 0.0) + (delta[gb] if gb >= 0 else 0.0))


@njit(cache=True)
def _chord_factor(conn, node_index, node_profile, lap):
    """Cholesky factor of the chord-fit Laplacian of :func:`_follow_rotations` into ``lap``
    (m, node_bw + 1), m the number of movable nodes; False for a floating part with no clamp
    (singular). It depends on the connectivity only, so one solve factors it once."""
    m = lap.shape[0]
    lap[:, :] = 0.0
    for e in range(conn.shape[0]):
        ia = node_index[conn[e, 0]]
        ib = node_index[conn[e, 1]]
        if ia >= 0:
            lap[ia, 0] += 1.0
        if ib >= 0:
            lap[ib, 0] += 1.0
        if ia >= 0 and ib >= 0:
            hi = max(ia, ib)
            lap[hi, hi - min(ia, ib)] -= 1.0
    return m > 0 and cholesky_inplace(lap, node_profile) < 0


@njit(cache=True)
def _follow_rotations(x, x_old, dof, delta, scale, conn, node_index, node_profile, lap, rhs, rtmp):
    """Re-place the nodes so every element's chord turns with its nodes' rotation increment.

    A linear predictor moves nodes along tangent lines and stretches the chords to second
    order; this projection (a least-squares fit of the chords, one banded Laplacian solve)
    keeps the predicted state on the inextensible, unshearable manifold. Held translation
    components are kept. ``lap`` holds :func:`_chord_factor`'s factor; ``rhs`` (3, m) is
    scratch.
    """
    rhs[:, :] = 0.0
    for e in range(conn.shape[0]):
        a = conn[e, 0]
        b = conn[e, 1]
        exp_components_into(
            _mean_rotation(delta, dof, a, b, 0, scale),
            _mean_rotation(delta, dof, a, b, 1, scale),
            _mean_rotation(delta, dof, a, b, 2, scale),
            rtmp,
        )
        ia = node_index[a]
        ib = node_index[b]
        for i in range(3):
            ch = 0.0
            for j in range(3):
                ch += rtmp[i, j] * (x_old[b, j] - x_old[a, j])
            # rows: x_b - x_a = chord
            if ib >= 0:
                rhs[i, ib] += ch
                if ia < 0:
                    rhs[i, ib] += x[a, i]
            if ia >= 0:
                rhs[i, ia] -= ch
                if ib < 0:
                    rhs[i, ia] += x[b, i]
    for i in range(3):
        cholesky_solve_inplace(lap, node_profile, rhs[i])
    for node in range(x.shape[0]):
        j = node_index[node]
        if j < 0:
            continue
        for i in range(3):
            if dof[node, i] >= 0:
                x[node, i] = rhs[i, j]


@njit(cache=True)
def _factor(band, work, diag, shift, profile):
    """work = chol(band + shift diag), band kept; True on success."""
    return cholesky_shifted_into(band, work, profile, diag, shift) < 0


@njit(cache=True)
def _least_shift(band, work, diag, start, precision, profile):
    """The least s with band + s diag positive definite, found from above to within the
    fraction ``precision`` (bisection from ``start``, raised fourfold until it works); -1 if
    none up to MAX_SHIFT. Overwrites ``work``."""
    hi = start
    while not _factor(band, work, diag, hi, profile):
        hi *= 4.0
        if hi > MAX_SHIFT:
            return -1.0
    lo = 0.0
    for _ in range(80):
        mid = 0.1 * hi if lo == 0.0 else 0.5 * (lo + hi)
        if _factor(band, work, diag, mid, profile):
            hi = mid
        else:
            lo = mid
        if lo > 0.0 and hi - lo < precision * lo:
            break
    return hi


@njit(cache=True)
def _descend_along_mode(x, r, field, energy, iterations, system, scratch):
    """Move (x, r) along the tangent's most negative curvature direction to lower energy.

    ``work`` holds the Cholesky factor of the tangent shifted to be positive definite, so
    ``iterations`` inverse iterations isolate the unstable mode. The direction's sign is fixed
    by a deterministic rule (the tie-break between the mirror-image branches of a symmetric
    pair): the mode's largest component is positive after the iterations from a fixed start,
    and that side is tried first. Returns False if no step along it lowers the energy.
    ``system`` and ``scratch`` as in :func:`_minimise`; uses ``delta`` and ``grad`` of the
    scratch as work space.
    """
    rod, inv_len, diag, n, profile = system
    dof = rod.dof
    tmp, band, work, v, x_try, r_try, ws, rtmp, rout = scratch
    for i in range(n):
        v[i] = math.sin(12.9898 * (i + 1) + 78.233)  # deterministic, generic start
    for _ in range(iterations):
        for i in range(n):
            tmp[i] = diag[i] * v[i]
        cholesky_solve_inplace(work, profile, tmp)
        big = 0.0
        for i in range(n):
            if abs(tmp[i]) > abs(big):
                big = tmp[i]
        for i in range(n):
            v[i] = tmp[i] / big
    scale = 0.2 / _step_size(v, dof, inv_len)
    for _ in range(40):
        for sign in (1.0, -1.0):
            copy_into(x_try, x)
            copy_into(r_try, r)
            apply_increment(x_try, r_try, dof, v, sign * scale, rtmp, rout)
            e_try = assemble(x_try, r_try, rod, field, ENERGY, tmp, band, ws)  # fmt: skip
            if e_try < energy:
                copy_into(x, x_try)
                copy_into(r, r_try)
                return True
        scale *= 0.5
    return False


@njit(cache=True)
def _negative_curvature_step(x, r, field, energy, shift, system, scratch):
    """Leave the unstable stationary point (x, r) along negative curvature, lowering the energy.

    ``work`` holds the factor of the tangent (``band``) plus ``shift`` times the metric. A
    shift far above the most negative eigenvalue leaves inverse iteration unable to separate
    the unstable mode from the softest stable ones (the common case on a robot, whose identical
    arms go unstable together with tiny, nearly equal eigenvalues): when six iterations give
    no descent, the shift is lowered to within 10 % of the least that keeps the factor
    positive definite (:func:`_least_shift`), and more iterations isolate the unstable modes.
    Returns False if that fails too.
    """
    if _descend_along_mode(x, r, field, energy, FIRST_DESCENTS, system, scratch):
        return True
    _, _, diag, _, profile = system
    band, work = scratch[1], scratch[2]
    least = _least_shift(band, work, diag, shift, 0.1, profile)
    if least < 0.0 or not _factor(band, work, diag, least, profile):
        return False
    return _descend_along_mode(x, r, field, energy, MORE_DESCENTS, system, scratch)


@njit(cache=True, inline="always")
def _definite_shift(band, work, diag, shift, tight, profile):
    """A Levenberg-Marquardt shift s that makes band + s diag positive definite, its factor
    left in ``work``; -1 if none up to MAX_SHIFT. The running ``shift`` is raised fourfold until
    it works. A fresh one is at least MIN_SHIFT, or with ``tight`` (several modes may be unstable
    together with tiny eigenvalues, a robot's identical arms at a 3-D bifurcation, which a fixed
    floor would dwarf) within twice the least that makes the tangent definite."""
    if not tight:
        shift = max(shift, MIN_SHIFT)
    elif shift == 0.0:
        shift = _least_shift(band, work, diag, MIN_SHIFT, 1.0, profile)
        if shift < 0.0:
            return -1.0
    while not _factor(band, work, diag, shift, profile):
        shift *= 4.0
        if shift > MAX_SHIFT:
            return -1.0
    return shift


@njit(cache=True, inline="always")
def _backtrack(x, r, alpha, dof, scratch):
    """Halve the pending Newton step: back to the state before it (kept in ``x_try``,
    ``r_try``), then ``alpha / 2`` of ``delta`` unless that is below MIN_STEP_FRACTION (the
    step is given up, the state left before it). Returns the new fraction."""
    delta, x_try, r_try, rtmp, rout = scratch[3], scratch[4], scratch[5], scratch[7], scratch[8]
    copy_into(x, x_try)
    copy_into(r, r_try)
    alpha *= 0.5
    if alpha >= MIN_STEP_FRACTION:
        apply_increment(x, r, dof, delta, alpha, rtmp, rout)
    return alpha


@njit(cache=True, inline="always")
def _long_step(x, r, grad, dof, scratch):
    """Take the Newton step ``delta``, scaled to at most 1 rad, keeping the state before it in
    ``x_try``, ``r_try`` for the energy check at the next assembly. Returns (the directional
    derivative grad . delta, the fraction of delta taken)."""
    delta, x_try, r_try, rtmp, rout = scratch[3], scratch[4], scratch[5], scratch[7], scratch[8]
    slope = 0.0
    for i in range(delta.shape[0]):
        slope += grad[i] * delta[i]
    rot = _max_rotation(delta, dof)
    alpha = 1.0 / rot if rot > 1.0 else 1.0  # at most 1 rad per Newton step
    copy_into(x_try, x)
    copy_into(r_try, r)
    apply_increment(x, r, dof, delta, alpha, rtmp, rout)
    return slope, alpha


@njit(cache=True)
def _minimise(x, r, field, tol, max_iter, stall_limit, tight_shift, system, scratch):
    """Newton iterations at a fixed field from (x, r). Returns (outcome, iterations, last step).

    Where the tangent is indefinite, a Levenberg-Marquardt shift (a multiple of ``diag``,
    :func:`_definite_shift`) makes it positive definite, and a backtracking (Armijo) check of
    the energy, made at the next assembly so that accepted steps cost nothing extra, makes every
    step descend. It converges only at a minimum: unshifted tangent positive definite and the
    Newton step below tolerance. On _CONVERGED, ``work`` holds the Cholesky factor of the final
    tangent. ``tol`` bounds the last Newton step (rad, fraction of element length). It gives up
    after ``max_iter`` iterations, or after ``stall_limit`` steps in a row that do not shrink
    the smallest step. ``tight_shift``: the 3-D descents after a limit point.

    ``system`` and ``scratch`` are the tuples described at the top of this module.
    """
    rod, inv_len, diag, n, profile = system
    dof = rod.dof
    grad, band, work, delta, _, _, ws, rtmp, rout = scratch
    shift, size, best, stalled = 0.0, np.inf, np.inf, 0
    pending = False  # the last step waits for its energy check at the next assembly
    e_prev, slope, alpha = 0.0, 0.0, 1.0
    for it in range(max_iter):
        energy = assemble(x, r, rod, field, HESSIAN, grad, band, ws)
        if pending:
            if math.isfinite(energy) and energy <= e_prev + ARMIJO * alpha * slope:
                pending = False
                shift *= 0.25
                if shift < 1e-10:
                    shift = 0.0
            else:
                alpha = _backtrack(x, r, alpha, dof, scratch)
                if alpha < MIN_STEP_FRACTION:
                    pending = False
                    shift = max(4.0 * shift, 1e-4)
                continue
        if not math.isfinite(energy):
            return _NAN, it, size
        shifted = not _factor(band, work, diag, 0.0, profile)
        if shifted and rod.chain:  # no shifted steps: the increment is cut back (_settled)
            return _DIVERGED, it + 1, size
        shift = _definite_shift(band, work, diag, shift, tight_shift, profile) if shifted else 0.0
        if shift < 0.0:
            return _DIVERGED, it, size
        for i in range(n):
            delta[i] = -grad[i]
        cholesky_solve_inplace(work, profile, delta)
        if shifted and _step_size(delta, dof, inv_len) < STATIONARY_STEP:
            # Close to a stationary point that is not a minimum (a bifurcation, or a limit
            # point): leave it along the direction of negative curvature, as any imperfection
            # would make damped dynamics do.
            if not _negative_curvature_step(x, r, field, energy, shift, system, scratch):
                return _DIVERGED, it + 1, size
            continue
        size = _step_size(delta, dof, inv_len)
        if not math.isfinite(size):
            return _NAN, it, size
        # Fail fast where Newton does not contract: the caller cuts the load increment back.
        if size < best:
            best = size
            stalled = 0
        else:
            stalled += 1
            if stalled >= stall_limit:
                return _DIVERGED, it + 1, size
        if shift == 0.0 and size < tol:
            apply_increment(x, r, dof, delta, 1.0, rtmp, rout)
            return _CONVERGED, it + 1, size
        if shift == 0.0 and size < FULL_STEP:
            apply_increment(x, r, dof, delta, 1.0, rtmp, rout)
            continue
        # A large step: take it, and check the energy decrease at the next assembly.
        slope, alpha = _long_step(x, r, grad, dof, scratch)
        e_prev = energy
        pending = True
    return _DIVERGED, max_iter, size


@njit(cache=True)
def _rotation_dot(u, v, dof):
    """Sum over nodes of the rotation components of u . v (rad^2)."""
    s = 0.0
    for node in range(dof.shape[0]):
        for i in range(3, 6):
            g = dof[node, i]
            if g >= 0:
                s += u[g] * v[g]
    return s


@njit(cache=True)
def _load_tangent(r, rod, d_field, work, n, profile, out, ws):
    """out = d(state)/d(load) = -K^-1 d(gradient)/d(load) (n,), with ``work`` holding the
    Cholesky factor of K."""
    magnetic_gradient(r, rod, d_field, out, ws)
    for i in range(n):
        out[i] = -out[i]
    cholesky_solve_inplace(work, profile, out)


@njit(cache=True)
def _rotation_cosine(u, v, dof):
    """Cosine of the angle between the rotation parts of u and v (1 if either is zero)."""
    uu = _rotation_dot(u, u, dof)
    vv = _rotation_dot(v, v, dof)
    if uu == 0.0 or vv == 0.0:
        return 1.0
    return _rotation_dot(u, v, dof) / math.sqrt(uu * vv)


@njit(cache=True)
def _correct_on_plane(x, r, b_prev, d_field, load, tangent, tol, max_iter, system, scratch, extra):
    """Newton corrector with the load free, on the plane normal to the predictor ``tangent``.

    Near a limit point the tangent is almost singular along the path, so a load-controlled
    corrector takes huge, useless first steps. Here each iteration solves K a = -g and
    K b = -dg/dload with one factor, and moves by a + dload b with dload chosen so that the
    correction is normal (in the rotations) to ``tangent`` (Riks' normal-plane method). Every
    iteration needs a positive definite tangent, so it converges only at a stable equilibrium.
    ``extra`` = (rate, field) scratch; ``rate`` is left holding the last iteration's load
    tangent -K^-1 dg/dload. Returns (outcome, iterations, last step, load).
    """
    rod, inv_len, diag, n, profile = system
    dof = rod.dof
    grad, band, work, delta, x_try, r_try, ws, rtmp, rout = scratch
    rate, field = extra
    size = np.inf
    best = np.inf
    stalled = 0
    for it in range(max_iter):
        field_at(b_prev, d_field, load, field)
        energy = assemble_with_rate(x, r, rod, field, d_field, grad, rate, band, ws)
        if not math.isfinite(energy):
            return _NAN, it, size, load
        if not _factor(band, work, diag, 0.0, profile):
            return _DIVERGED, it + 1, size, load
        for i in range(n):
            delta[i] = -grad[i]
            rate[i] = -rate[i]
        cholesky_solve2_inplace(work, profile, delta, rate)
        along = _rotation_dot(tangent, rate, dof)
        if not along > 0.0:
            return _DIVERGED, it + 1, size, load  # the path turns back: a limit point
        d_load = -_rotation_dot(tangent, delta, dof) / along
        for i in range(n):
            delta[i] += d_load * rate[i]
        size = _step_size(delta, dof, inv_len)
        if not math.isfinite(size):
            return _NAN, it + 1, size, load
        if size < best:
            best = size
            stalled = 0
        else:
            stalled += 1
            if stalled >= STALL_LIMIT:
                return _DIVERGED, it + 1, size, load
        if _max_rotation(delta, dof) > 0.5:
            return _DIVERGED, it + 1, size, load  # too far from the path for a full step
        apply_increment(x, r, dof, delta, 1.0, rtmp, rout)
        load += d_load
        if size < tol:
            return _CONVERGED, it + 1, size, load
    return _DIVERGED, max_iter, size, load


@njit(cache=True)
def out_of_plane_stable(x, r, rod_out, field, band_out, profile_out, ho, zero6, grad_out):
    """True if the tangent's out-of-plane block at a planar state (x, r) is positive definite.

    At a state symmetric about the x-z plane the 3-D tangent splits into the in-plane block
    (x, z, rotation about y) and the out-of-plane block (y, rotations about x and z), so the
    state is stable in 3-D exactly when both are positive definite. ``rod_out`` is the design's
    :data:`kernels.Rod` with the out-of-plane DOF map; ``band_out`` (n_out, bw_out + 1),
    ``ho`` (6, 6), ``zero6`` (6,) zeros and ``grad_out`` (n_out,) are scratch.
    """
    n_out = band_out.shape[0]
    if n_out == 0:
        return True
    assemble_out_of_plane(x, r, rod_out, field, band_out, ho, zero6, grad_out)
    return cholesky_inplace(band_out, profile_out) < 0


@njit(cache=True)
def field_at(b_prev, d_field, load, out):
    """out = b_prev + load * d_field (T); returns out."""
    for i in range(3):
        out[i] = b_prev[i] + load * d_field[i]
    return out


@njit(cache=True)
def _jump(x, r, x_back, r_back, field, tol, opts, system, scratch):
    """The shifted descent at ``field`` from (x_back, r_back) into (x, r) after a limit point
    or bifurcation; returns :func:`_minimise`'s (outcome, iterations, last step)."""
    copy_into(x, x_back)
    copy_into(r, r_back)
    limit = int(opts.max_shifted_iterations)
    return _minimise(x, r, field, tol, limit, limit, not system[0].planar, system, scratch)


@njit(cache=True, inline="always")
def _record(path, x, r, step, load):
    """Append the state (x, r) at ``load`` of field step ``step`` to ``path`` while it has room."""
    j = path.count[0]
    if j < path.x.shape[0]:
        copy_into(path.x[j], x)
        copy_into(path.r[j], r)
        path.step[j] = step
        path.load[j] = load
        path.count[0] = j + 1


@njit(cache=True, inline="always")
def _restore(x, r, backup):
    """(x, r) = the state before this increment, ``backup`` = (x_back, r_back)."""
    copy_into(x, backup[0])
    copy_into(r, backup[1])


@njit(cache=True, inline="always")
def _refactor(s, x, r, ramp_fields, system, scratch):
    """Assemble and factor the tangent at (x, r) under the ramp's field at ``s["load"]``, for the
    next predictor (``s["have_factor"]``: it is positive definite)."""
    rod, _, diag, _, profile = system
    grad, band, work, ws = scratch[0], scratch[1], scratch[2], scratch[6]
    b_prev, d_field, field = ramp_fields
    assemble(x, r, rod, field_at(b_prev, d_field, s["load"], field), HESSIAN, grad, band, ws)
    s["have_factor"] = _factor(band, work, diag, 0.0, profile)


@njit(cache=True, inline="always")
def _predict(s, x, r, d_field, opts, system, scratch, backup, tangents, chords):
    """Start the next increment from the converged state (x, r), kept in ``backup``.

    ``s["trial"]`` is what is left of the ramp, at most ``s["d_load"]``. With a factored tangent
    (``s["have_factor"]``), the predictor moves (x, r) along d(state)/d(load) = -K^-1
    d(gradient)/d(load), kept in ``tangent`` (or the one computed at this state already,
    ``s["tangent_ready"]``), bent along the path's curvature on planar paths
    (``s["have_last"]``: the secant of the last two tangents), and shortens the increment so
    that no rotation moves more than ``opts.max_rotation_increment``. The chords are then
    re-placed to follow the rotations (:func:`_follow_rotations`). ``s["on_plane"]``: the
    corrector leaves the load free.
    """
    s["trial"] = min(s["d_load"], 1.0 - s["load"])
    copy_into(backup[0], x)
    copy_into(backup[1], r)
    s["on_plane"] = False
    s["predicted"] = s["have_factor"]
    if not s["have_factor"]:
        return
    rod, _, _, n, profile = system
    dof = rod.dof
    work, delta, ws, rtmp, rout = scratch[2], scratch[3], scratch[6], scratch[7], scratch[8]
    tangent, next_tangent, last_tangent = tangents
    if s["tangent_ready"]:  # computed at (or just before) this very state
        copy_into(delta, next_tangent)
    else:
        _load_tangent(r, rod, d_field, work, n, profile, delta, ws)
    copy_into(tangent, delta)
    s["tangent_ready"] = False
    rate = _max_rotation(delta, dof)
    if rate * s["trial"] > opts.max_rotation_increment:
        s["trial"] = opts.max_rotation_increment / rate
    if s["have_last"]:
        c = 0.5 * s["trial"] / (s["load"] - s["last_load"])
        for i in range(n):
            delta[i] += c * (tangent[i] - last_tangent[i])
        rate = _max_rotation(delta, dof)
        if rate * s["trial"] > opts.max_rotation_increment:
            s["trial"] = opts.max_rotation_increment / rate
    # Intermediate increments leave the load free (normal-plane corrector); the last one must
    # end on the step's field.
    s["on_plane"] = s["plane_ok"] and s["load"] + s["trial"] < 1.0
    apply_increment(x, r, dof, delta, s["trial"], rtmp, rout)
    fit, conn, node_index, node_profile, lap, lap_rhs = chords
    if fit:
        _follow_rotations(x, backup[0], dof, delta, s["trial"], conn, node_index, node_profile, lap,
                          lap_rhs, rtmp)  # fmt: skip


@njit(cache=True, inline="always")
def _correct_free_load(s, x, r, ramp_fields, opts, system, scratch, backup, tangents, plane):
    """The normal-plane corrector of an intermediate increment (:func:`_correct_on_plane`).
    True where it converged near the path and inside the ramp: the increment ends at the load
    it found (``s["trial"]``); False where it must be tried again under load control."""
    b_prev, d_field, _ = ramp_fields
    outcome, it, size, end = _correct_on_plane(
        x, r, b_prev, d_field, s["load"] + s["trial"], tangents[0], opts.path_tolerance,
        int(opts.max_iterations), system, scratch, plane,
    )  # fmt: skip
    s["iterations"] += it
    s["it"] = it
    s["size"] = size
    s["outcome"] = outcome
    far = _max_rotation_between(r, backup[1]) > 2.0 * opts.max_rotation_increment
    if outcome == _CONVERGED and not far and s["load"] < end < 1.0:
        s["trial"] = end - s["load"]
        return True
    return False


@njit(cache=True, inline="always")
def _correct_at_load(s, x, r, ramp_fields, opts, system, scratch, backup):
    """Newton at the increment's field (:func:`_minimise`): intermediate increments only need to
    stay on the path (``opts.path_tolerance``), the end of the ramp is solved to full tolerance.
    A state that lands more than twice the rotation increment from the last one left the path:
    a failure, cut back."""
    b_prev, d_field, field = ramp_fields
    field_at(b_prev, d_field, s["load"] + s["trial"], field)
    s["tol"] = opts.tolerance if s["load"] + s["trial"] >= 1.0 else opts.path_tolerance
    outcome, it, size = _minimise(
        x, r, field, s["tol"], int(opts.max_iterations), STALL_LIMIT,
        np.False_,  # not a literal False: one compilation, as _jump's call
        system, scratch,
    )  # fmt: skip
    s["iterations"] += it
    s["it"] = it
    s["size"] = size
    far = _max_rotation_between(r, backup[1]) > 2.0 * opts.max_rotation_increment
    s["outcome"] = _DIVERGED if outcome == _CONVERGED and far else outcome


@njit(cache=True, inline="always")
def _jump_from_limit(s, x, r, ramp_fields, opts, system, scratch, backup):
    """At a limit point or bifurcation (the increment is at its least and fails), follow the
    damped (shifted) descent from the last converged state to a minimum. At the critical load
    itself the unstable mode's curvature can be below what the energy resolves (the predictor,
    bounded in rotation, creeps up to it in tiny increments): the descent is tried again from
    further along the ramp, up to JUMP_RETRIES times. True if it landed."""
    b_prev, d_field, field = ramp_fields
    x_back, r_back = backup
    outcome, it, size = _jump(x, r, x_back, r_back, field, s["tol"], opts, system, scratch)
    s["iterations"] += it
    for _ in range(JUMP_RETRIES):
        if outcome == _CONVERGED or s["load"] + s["trial"] >= 1.0:
            break
        s["trial"] = min(max(10.0 * s["trial"], opts.min_load_increment), 1.0 - s["load"])
        s["tol"] = opts.tolerance if s["load"] + s["trial"] >= 1.0 else opts.path_tolerance
        field_at(b_prev, d_field, s["load"] + s["trial"], field)
        outcome, it, size = _jump(x, r, x_back, r_back, field, s["tol"], opts, system, scratch)
        s["iterations"] += it
    s["outcome"] = outcome
    s["size"] = size
    s["it"] = 0 if outcome == _CONVERGED else it  # after a jump the next increment may grow
    return outcome == _CONVERGED


@njit(cache=True, inline="always")
def _check_tangent_turn(s, r, d_field, opts, system, scratch, tangents):
    """In 3-D, where two branches pass close (near a bifurcation that an imperfection or an
    asymmetry has split), the corrector of a long increment can land on the other one, both
    stable, and nothing else would tell. The path's tangent turns sharply there: a converged
    increment whose tangent (into ``next_tangent``) turns from the predictor's by more than
    ``opts.max_tangent_turn`` fails, to be cut back (at most TURN_CUTS times per field step).
    Planar paths skip it and stay as they were (the planar designs it changed that were compared
    had agreed with the explicit solver before; docs/model.md)."""
    rod, _, _, n, profile = system
    checked = not rod.planar and s["predicted"] and not s["at_limit"] and s["turn_cuts"] < TURN_CUTS
    if not (s["outcome"] == _CONVERGED and checked and s["trial"] > opts.min_load_increment):
        return
    tangent, next_tangent, _ = tangents
    _load_tangent(r, rod, d_field, scratch[2], n, profile, next_tangent, scratch[6])
    if _rotation_cosine(tangent, next_tangent, rod.dof) < math.cos(opts.max_tangent_turn):
        s["outcome"] = _DIVERGED
        s["turn_cuts"] += 1
    else:
        s["tangent_ready"] = True  # the next predictor's, at this state


@njit(cache=True, inline="always")
def _certify_increment(s, k, x, r, ramp_fields, opts, certify, out, certificate):
    """The out-of-plane certificate of a converged increment of a planar model (where
    ``certificate``'s block has rows: certify != NO_CERTIFICATE), at the end of the step or,
    with CERTIFY_AND_STOP, at every increment: there a first loss of stability cuts the
    increment back (under load control: the normal-plane corrector would let the load run past
    it again) until its load is known to ``opts.exit_load_tolerance``, then records it in
    ``out.exit_load[k]`` and stops the solve (``s["stop"]``)."""
    s["stop"] = False
    rod_out, band_out, profile_out, ho, zero6, grad_out = certificate
    last = s["load"] + s["trial"] >= 1.0  # the step's final increment
    if s["outcome"] != _CONVERGED or band_out.shape[0] == 0:
        return
    if not (certify == CERTIFY_AND_STOP or last):
        return
    b_prev, d_field, field = ramp_fields
    field_at(b_prev, d_field, s["load"] + s["trial"], field)
    s["plane_stable"] = out_of_plane_stable(
        x, r, rod_out, field, band_out, profile_out, ho, zero6, grad_out
    )
    if s["plane_stable"] or certify != CERTIFY_AND_STOP or not np.isnan(out.exit_load[k]):
        return
    if s["trial"] > opts.exit_load_tolerance:
        s["outcome"] = _DIVERGED
        s["plane_ok"] = False
    else:
        out.exit_load[k] = s["load"] + s["trial"]
        s["stop"] = True


@njit(cache=True, inline="always")
def _accept(s, k, x, r, planar, out, path, tangents, plane):
    """Take the converged increment: advance the load, remember the tangents the next
    predictor needs, let the next increment double where this one took at most 4 iterations,
    and record the state in ``path``."""
    tangent, next_tangent, last_tangent = tangents
    if s["on_plane"] and not s["tangent_ready"]:
        # The normal-plane corrector's last iteration solved for the load tangent (at the
        # state before its last, small step): the next predictor's.
        copy_into(next_tangent, plane[0])
        s["tangent_ready"] = True
    # Planar paths only: on 3-D paths it moved two gripper-robot equilibria that rounding does
    # not decide to other branches (up to 0.16 L).
    s["have_last"] = planar and s["predicted"] and not out.jumped[k]
    if s["have_last"]:
        copy_into(last_tangent, tangent)
        s["last_load"] = s["load"]
    s["load"] += s["trial"]
    s["plane_ok"] = True
    out.residual[k] = s["size"]
    s["have_factor"] = True
    s["d_load"] = min(2.0 * s["trial"], 1.0) if s["it"] <= 4 else s["trial"]
    _record(path, x, r, k, s["load"])


@njit(cache=True)
def _off_plane(x, r, inv_len):
    """How far the state (x, r) is from the x-z plane: the largest over nodes of |y| / l (l the
    node's shortest element, ``inv_len`` = 1 / l) and of the out-of-plane entries of its
    rotation (the sines of its turns out of the plane); 0 for a planar state."""
    a = 0.0
    for i in range(x.shape[0]):
        turn = max(abs(r[i, 0, 1]), abs(r[i, 1, 0]), abs(r[i, 1, 2]), abs(r[i, 2, 1]))
        a = max(a, abs(x[i, 1]) * inv_len[i], turn)
    return a


@njit(cache=True)
def _project_on_plane(x, r):
    """(x, r) <- the nearest planar state: y = 0, and each rotation the rotation about y whose
    angle its x-z entries give."""
    for i in range(x.shape[0]):
        x[i, 1] = 0.0
        angle = math.atan2(r[i, 0, 2] - r[i, 2, 0], r[i, 0, 0] + r[i, 2, 2])
        c, s = math.cos(angle), math.sin(angle)
        r[i, 0, 0], r[i, 0, 1], r[i, 0, 2] = c, 0.0, s
        r[i, 1, 0], r[i, 1, 1], r[i, 1, 2] = 0.0, 1.0, 0.0
        r[i, 2, 0], r[i, 2, 1], r[i, 2, 2] = -s, 0.0, c


@njit(cache=True, inline="always")
def _return_to_plane(s, k, x, r, ramp_fields, opts, system, scratch, backup, out, path):
    """After a converged increment of a 3-D continuation of a problem symmetric about the x-z
    plane: where the path comes back towards the plane, try to return to it.

    A branch that left the plane at a pitchfork can meet the plane again at a second one,
    past which the planar state is stable again. Its out-of-plane amplitude a vanishes there
    as the square root of the distance in load, so load increments that follow it shrink
    without end (table3's random design 51 spent 162 of its 585 Newton iterations so).

    Near such a meeting a^2 is linear in the load: extrapolated from this increment (a from
    ``s["off_plane"]`` to :func:`_off_plane` of (x, r), over ``s["trial"]``), it puts the plane
    ``ahead`` of this load. Once a is below ``s["return_below"]`` (RETURN_AMPLITUDE at first)
    and shrinking, Newton at the load 2 ``ahead`` further on (at least the least increment)
    starts from (x, r) put on the plane (:func:`_project_on_plane`), for at most
    RETURN_ITERATIONS iterations; not where that load is past the ramp's end (the plane is met
    near the end or after it: a design on the stability boundary, whose branch is followed on).
    Where it converges to a minimum that is planar (to PLANAR_AMPLITUDE: a minimum of the
    symmetric problem reached from a planar state stays planar only where that planar state is
    stable), the increment is taken, and the ramp goes on with a whole increment (which the
    predictor bounds by rotation); else (x, r) is restored, and the next try waits until a has
    halved. ``backup`` is overwritten.
    """
    inv_len = system[1]
    a, a_prev = _off_plane(x, r, inv_len), s["off_plane"]
    s["off_plane"] = a
    if a >= RETURN_AMPLITUDE:
        s["return_below"] = RETURN_AMPLITUDE
    if not (a < a_prev and a < s["return_below"] and s["load"] < 1.0):
        return
    ahead = a * a * s["trial"] / (a_prev * a_prev - a * a)
    trial = max(2.0 * ahead, opts.min_load_increment)
    if s["load"] + trial > 1.0:  # the plane met near the ramp's end, or past it: follow on
        return
    copy_into(backup[0], x)
    copy_into(backup[1], r)
    _project_on_plane(x, r)
    b_prev, d_field, field = ramp_fields
    field_at(b_prev, d_field, s["load"] + trial, field)
    tol = opts.tolerance if s["load"] + trial >= 1.0 else opts.path_tolerance
    outcome, it, size = _minimise(
        x, r, field, tol, RETURN_ITERATIONS, STALL_LIMIT, np.False_, system, scratch
    )
    s["iterations"] += it
    if outcome == _CONVERGED and _off_plane(x, r, inv_len) < PLANAR_AMPLITUDE:
        s["load"] += trial
        s["trial"] = trial
        s["d_load"] = 1.0  # the return's own increment says how near the meeting was, no more
        s["have_factor"] = True  # _minimise left the factor of the tangent at (x, r)
        s["tangent_ready"] = False
        s["off_plane"] = 0.0
        out.residual[k] = size
        _record(path, x, r, k, s["load"])
    else:
        _restore(x, r, backup)
        s["return_below"] = 0.5 * a
        _refactor(s, x, r, ramp_fields, system, scratch)


@njit(cache=True, inline="always")
def _ramp(s, k, x, r, ramp_fields, model, opts, certify, out, path, parts, may_return):
    """Field step k: ramp the field from ``b_prev`` by ``d_field`` (``ramp_fields``) in
    adaptive load increments (predictor, corrector, jump at a limit point, tangent-turn check,
    certificate, then accept or cut back), from the converged state (x, r). Writes the step's
    status, jump flag, exit load and residual into ``out``; (x, r) ends at the step's last
    converged state. ``parts`` = (system, scratch, backup, tangents, plane, chords,
    certificate), built by :func:`solve`. ``may_return``: a 3-D continuation of a problem
    symmetric about the x-z plane, which returns to the plane where its path meets it again
    (:func:`_return_to_plane`)."""
    system, scratch, backup, tangents, plane, chords, certificate = parts
    rod, _, diag, _, profile = system
    _start_ramp(s)
    assemble(x, r, rod, ramp_fields[0], HESSIAN, scratch[0], scratch[1], scratch[6])
    s["have_factor"] = _factor(scratch[1], scratch[2], diag, 0.0, profile)
    while s["load"] < 1.0:
        _predict(s, x, r, ramp_fields[1], opts, system, scratch, backup, tangents, chords)
        if s["on_plane"] and not _correct_free_load(
            s, x, r, ramp_fields, opts, system, scratch, backup, tangents, plane
        ):
            # Retry this increment under load control, which cuts back and detects limit
            # points; refactor the tangent at the restored state first.
            _restore(x, r, backup)
            s["plane_ok"] = False
            _refactor(s, x, r, ramp_fields, system, scratch)
            if s["iterations"] > opts.max_total_iterations:
                out.status[k] = MAX_TOTAL
                break
            continue
        if not s["on_plane"]:
            _correct_at_load(s, x, r, ramp_fields, opts, system, scratch, backup)
        s["at_limit"] = s["outcome"] != _CONVERGED and s["trial"] <= opts.min_load_increment
        if s["at_limit"] and rod.chain:
            out.status[k] = AT_LIMIT
            break
        if s["at_limit"] and _jump_from_limit(s, x, r, ramp_fields, opts, system, scratch, backup):
            out.jumped[k] = True
        _check_tangent_turn(s, r, ramp_fields[1], opts, system, scratch, tangents)
        if s["outcome"] == _CONVERGED and model.chain:
            kirchhoff_positions(x, r, model.conn, model.frames, rod.props)
        _certify_increment(s, k, x, r, ramp_fields, opts, certify, out, certificate)
        if s["outcome"] == _CONVERGED:
            _accept(s, k, x, r, rod.planar, out, path, tangents, plane)
            if s["stop"]:
                out.status[k] = LEFT_PLANE
                break
            if may_return:
                _return_to_plane(s, k, x, r, ramp_fields, opts, system, scratch, backup, out,
                                 path)  # fmt: skip
        else:
            _restore(x, r, backup)
            s["tangent_ready"] = False
            if s["at_limit"]:  # every descent failed: nothing smaller to try
                out.status[k] = NOT_FINITE if s["outcome"] == _NAN else STALLED
                break
            s["d_load"] = max(0.5 * s["trial"], opts.min_load_increment)
            # Refactor the tangent at the restored, converged state for the next predictor.
            _refactor(s, x, r, ramp_fields, system, scratch)
        if s["iterations"] > opts.max_total_iterations:
            out.status[k] = MAX_TOTAL
            break


@njit(cache=True, inline="always")
def _start_ramp(s):
    """Reset the continuation state ``s`` (:data:`RAMP`) for a new field step."""
    s["load"] = 0.0
    s["d_load"] = 1.0
    s["iterations"] = 0
    s["plane_ok"] = True
    s["tangent_ready"] = False
    s["turn_cuts"] = 0
    s["have_last"] = False  # last_tangent: the tangent at the previous converged increment
    s["last_load"] = 0.0
    s["plane_stable"] = True
    s["off_plane"] = 0.0
    s["return_below"] = RETURN_AMPLITUDE


@njit(cache=True)
def _chords(model):
    """The chord fit of :func:`_follow_rotations`: (fit, conn, node_index, node_profile, lap,
    lap_rhs) with the factored Laplacian ``lap`` and its scratch ``lap_rhs`` (3, m); ``fit`` is
    False without a clamp (a floating part), where the linear predictor is left as it is."""
    node_index = model.node_index
    n_free_nodes = 0
    for i in range(node_index.shape[0]):
        if node_index[i] >= 0:
            n_free_nodes += 1
    lap = np.empty((n_free_nodes, model.node_bw + 1))
    lap_rhs = np.empty((3, n_free_nodes))
    fit = _chord_factor(model.conn, node_index, model.node_profile, lap)
    return (fit, model.conn, node_index, model.node_profile, lap, lap_rhs)


@njit(cache=True)
def _certificate(model, loads, checking):
    """The out-of-plane certificate's inputs (rod_out, band_out, profile_out, ho, zero6,
    grad_out) of :func:`out_of_plane_stable`; ``band_out`` has no rows unless ``checking``."""
    rod_out = Rod(
        model.conn, model.frames, loads.props, loads.mag, model.dof_out, False, model.chain
    )
    band_out = np.empty((model.n_out if checking else 0, model.bw_out + 1))
    return (rod_out, band_out, model.profile_out, np.empty((6, 6)), np.zeros(6),
            np.zeros(band_out.shape[0]))  # fmt: skip


@njit(cache=True, inline="always")
def _workspace(model, loads, rod, certify):
    """The arrays of :func:`solve`'s steps, at the state (x0, r0) of ``loads``: (owners, x, r,
    parts, ramp_fields), ``parts`` as :func:`_ramp` takes them and ``ramp_fields`` (b_prev = b0,
    d_field, field).

    They are borrowed views (:func:`arrays.borrowed`), which the steps unpack from their tuples
    without atomic counts: the model's and the loads' are the caller's, and those made here,
    grouped by shape, are kept alive by ``owners``, which the caller holds to its end.
    """
    n, bw, n_nodes = model.n, model.bw, model.nodes0.shape[0]
    checking = certify != NO_CERTIFICATE and model.n_out > 0
    vectors = np.empty((7, n))  # grad, diag, delta, the three tangents, the corrector's rate
    bands = np.empty((2, n, bw + 1))  # the tangent, its factor
    states = np.empty((3, n_nodes, 3)), np.empty((3, n_nodes, 3, 3))  # (x, r), tries, backups
    fields3 = np.zeros((4, 3))  # b_prev, d_field, field, the corrector's field
    rotations33 = np.empty((2, 3, 3))
    ws_own = element_workspace()
    owners = (vectors, bands, states, fields3, rotations33, ws_own)
    grad, diag, delta = borrowed(vectors[0]), borrowed(vectors[1]), borrowed(vectors[2])
    band = borrowed(bands[0])
    x, r = borrowed(states[0][0]), borrowed(states[1][0])
    ws = (borrowed(ws_own[0]), borrowed(ws_own[1]), borrowed(ws_own[2]), borrowed(ws_own[3]),
          borrowed(ws_own[4]), borrowed(ws_own[5]), borrowed(ws_own[6]))  # fmt: skip
    # Metric for Levenberg-Marquardt shifts: the tangent's diagonal at rest (positive).
    copy_into(x, model.nodes0)
    r[:] = 0.0
    for i in range(n_nodes):
        for k in range(3):
            r[i, k, k] = 1.0
    assemble(x, r, rod, fields3[2], HESSIAN, grad, band, ws)
    for i in range(n):
        diag[i] = max(band[i, 0], 1e-300)
    copy_into(x, loads.x0)
    copy_into(r, loads.r0)
    for j in (1, 2):
        copy_into(states[0][j], x)
        copy_into(states[1][j], r)
    copy_into(fields3[0], loads.b0)
    system = (rod, borrowed(model.inv_len), diag, n, borrowed(model.profile))
    scratch = (grad, band, borrowed(bands[1]), delta, borrowed(states[0][1]),
               borrowed(states[1][1]), ws, borrowed(rotations33[0]),
               borrowed(rotations33[1]))  # fmt: skip
    tangents = (borrowed(vectors[3]), borrowed(vectors[4]), borrowed(vectors[5]))
    backup = (borrowed(states[0][2]), borrowed(states[1][2]))
    plane = (borrowed(vectors[6]), borrowed(fields3[3]))
    parts = (system, scratch, backup, tangents, plane, _chords(model),
             _certificate(model, loads, checking))  # fmt: skip
    ramp_fields = (borrowed(fields3[0]), borrowed(fields3[1]), borrowed(fields3[2]))
    return owners, x, r, parts, ramp_fields


@njit(cache=True, inline="always")
def _leave_plane(x, r, field, opts, system, scratch, backup):
    """Leave the planar state (x, r) where a certified planar path lost the plane, under
    ``field``: a saddle in 3-D, just past the load at which its out-of-plane mode went
    unstable. The shifted descent (:func:`_jump`) leaves it along that mode at once and lands
    on the 3-D branch at this field, converged to ``opts.tolerance`` (a landing known only to
    the path tolerance starts the ramp with a tangent that sends its first increments astray),
    so the ramp that follows starts from a stable state, in place of load increments that fail
    at the saddle and are cut back, down to the least one, before the same descent. Where it
    does not converge, (x, r) is left as it was.

    Returns (the descent's iterations, whether it snapped: landed more than twice
    ``opts.max_rotation_increment`` of rotation away, which the step reports as a jump);
    (0, False) where it failed. ``backup`` = (x_back, r_back) is overwritten.
    """
    x_back, r_back = backup
    copy_into(x_back, x)
    copy_into(r_back, r)
    outcome, it, _ = _jump(x, r, x_back, r_back, field, opts.tolerance, opts, system, scratch)
    if outcome != _CONVERGED:
        _restore(x, r, backup)
        return 0, False
    return it, _max_rotation_between(r, r_back) > 2.0 * opts.max_rotation_increment


@njit(cache=True, inline="always")
def solve(model, loads, opts, certify, out, path, leave_plane):
    """All field steps of one design: a :data:`Model`, its :data:`Loads`, :data:`Options`.

    Writes the end state of step k into ``out`` (:data:`Outputs`) at k, and the converged
    increments into ``path`` (:data:`PathBuffer`, capacity 0 for none). Returns nothing; errors
    are reported through ``out.status``, never raised. ``certify`` (NO_CERTIFICATE, CERTIFY,
    CERTIFY_AND_STOP) checks a planar model's out-of-plane stability: CERTIFY at the end of
    each step; CERTIFY_AND_STOP at every converged increment, where a loss of stability cuts
    the increment back until its load is known to ``opts.exit_load_tolerance``, records it in
    ``out.exit_load`` and stops with status LEFT_PLANE. Each step is :func:`_ramp`, after
    :func:`_leave_plane` where ``leave_plane`` (a 3-D continuation from such a stop, which
    returns to the plane where its path meets it again).
    """
    fields = loads.fields
    rod = Rod(borrowed(model.conn), borrowed(model.frames), borrowed(loads.props),
              borrowed(loads.mag), borrowed(model.dof), model.planar, model.chain)  # fmt: skip
    owners, x, r, parts, ramp_fields = _workspace(model, loads, rod, certify)
    system, scratch = parts[0], parts[1]
    path.count[0] = 0
    _record(path, x, r, 0, 0.0)
    s = np.zeros(1, RAMP)[0]
    failed = False
    descent, snapped = 0, False
    if leave_plane:
        descent, snapped = _leave_plane(x, r, loads.b0, opts, system, scratch, parts[2])
    for k in range(fields.shape[0]):
        out.status[k] = OK
        out.stable[k] = True
        out.jumped[k] = False
        out.iterations[k] = 0
        out.residual[k] = 0.0
        out.exit_load[k] = np.nan
        if not failed:
            for i in range(3):
                ramp_fields[1][i] = fields[k, i] - ramp_fields[0][i]
            _ramp(s, k, x, r, ramp_fields, model, opts, certify, out, path, parts, leave_plane)
            out.iterations[k] = s["iterations"]
            if k == 0:  # the descent off the plane: its iterations, and a snap
                out.iterations[k] += descent
                out.jumped[k] |= snapped
            if model.chain:
                kirchhoff_positions(x, r, model.conn, model.frames, loads.props)
            if out.status[k] != OK or not s["plane_stable"]:
                out.stable[k] = False
            failed = out.status[k] != OK
        else:
            out.status[k] = SKIPPED
            out.stable[k] = False
        copy_into(out.x[k], x)
        copy_into(out.r[k], r)
        copy_into(ramp_fields[0], fields[k])
    keep_alive(owners)


@njit(cache=True, inline="always")
def _settled(out):
    """Whether every field step of a chain model's solve ended OK or LEFT_PLANE.

    The chain's equilibria and their stability are the full model's (kernels.assemble_chain),
    so along a path of stable equilibria both solves follow the same curve and agree to
    rounding. Where the path ends (a limit point, a bifurcation), which equilibrium the
    shifted descent lands on depends on the unknowns it descends in, so the chain's Newton
    takes no shifted step: an increment whose tangent is not positive definite is cut back,
    down to the least increment, where the chain solve stops (status AT_LIMIT) and the full
    model's solve decides, as it always has.
    """
    for k in range(out.status.shape[0]):
        if out.status[k] != OK and out.status[k] != LEFT_PLANE:
            return False
    return True


@njit(cache=True, inline="always")
def _left_plane_at(out):
    """The first field step of ``out`` that stopped with LEFT_PLANE, or -1."""
    for k in range(out.status.shape[0]):
        if out.status[k] == LEFT_PLANE:
            return k
    return -1


@njit(cache=True, inline="always")
def _continuation(loads, out, k):
    """(:data:`Loads`, :data:`Outputs`) of the 3-D continuation of a certified planar solve
    (``loads`` into ``out``) that stopped with LEFT_PLANE at step k: from that state and the
    field where the plane was lost, into views of ``out`` from step k on (the planar exit loads
    stay; x0 and r0 are copies, since the solve overwrites step k)."""
    fields = loads.fields
    start = np.zeros(3) if k == 0 else fields[k - 1].copy()
    b_exit = start + out.exit_load[k] * (fields[k] - start)
    rest = Outputs(
        out.x[k:], out.r[k:], out.status[k:], out.iterations[k:], out.stable[k:],
        out.jumped[k:], out.residual[k:], np.empty(fields.shape[0] - k),
    )  # fmt: skip
    sub = Loads(loads.props, loads.mag, fields[k:], out.x[k].copy(), out.r[k].copy(), b_exit)
    return sub, rest


#: The solves of one design in :func:`solve_queue`, in order.
_CHAIN, _FULL, _IN_3D, _DONE = 0, 1, 2, 3


@njit(cache=True, nogil=True)
def solve_queue(first, model, model3, loads, opts, certify, out, path, which, in_3d, claimed):
    """The one compiled entry of every static solve: a worker that takes the next unclaimed
    index j of ``which`` (``claimed``: an int64 counter (1,) shared by every worker of the
    batch, :func:`workqueue.next_index`) until none is left, and solves design ``which[j]``:
    by ``first`` where it is a chain model (:data:`Model` ``chain``), and again by the full
    ``model`` if a field step of that solve did not settle (:func:`_settled`); else by
    ``model`` alone. With ``in_3d``, it continues a certified planar solve that stopped with
    LEFT_PLANE at step k in full 3-D (``model3``, :func:`_continuation`): steps k on are
    written into ``out``, and k's iterations and jump flag add to the planar part's. It runs
    without the GIL, so threads run it side by side; a design's result is the same whichever
    worker solves it.

    Each named tuple (:data:`Model` three times, :data:`Loads`, :data:`Options`,
    :data:`Outputs`, :data:`PathBuffer`) comes as a plain tuple of its fields in order:
    numba's dispatcher types a plain tuple in C and a named one in Python, about 10 µs a call
    for these (a tenth of a 20-element planar solve). ``loads`` and ``out`` have a leading
    design axis D (``loads.props`` (D, e, 7), ``loads.mag`` (D, e, 3), ``loads.fields``
    (D, n_steps, 3)). ``path`` records the converged increments where ``which`` holds one
    design (capacity 0 for none); a batch of more records none.

    (One entry, with :func:`solve` inlined into it at a single call: numba optimises and
    emits each compiled function together with everything it calls, so every compiled layer
    above a kernel, and every call site of an inlined one, costs its whole call tree again at
    compile time.)
    """
    first, model, model3 = Model(*first), Model(*model), Model(*model3)
    loads, opts, out = Loads(*loads), Options(*opts), Outputs(*out)
    n_nodes = model.nodes0.shape[0]
    n_jobs = which.shape[0]
    record = PathBuffer(*path)
    if n_jobs > 1:
        record = PathBuffer(
            np.empty((0, n_nodes, 3)), np.empty((0, n_nodes, 3, 3)), np.empty(0, np.int64),
            np.empty(0), np.zeros(1, np.int64),
        )  # fmt: skip
    j = next_index(claimed)
    while j < n_jobs:
        d = which[j]
        one = Loads(
            loads.props[d], loads.mag[d], loads.fields[d], loads.x0[d], loads.r0[d], loads.b0[d]
        )
        res = Outputs(
            out.x[d], out.r[d], out.status[d], out.iterations[d], out.stable[d],
            out.jumped[d], out.residual[d], out.exit_load[d],
        )  # fmt: skip
        stage = _FULL
        k, iterations, jumped = -1, 0, False
        if in_3d:
            k = _left_plane_at(res)
            stage = _IN_3D if k >= 0 else _DONE
        elif first.chain:
            stage = _CHAIN
        while stage != _DONE:
            solve_model, solve_loads, solve_out, solve_certify = model, one, res, certify
            if stage == _CHAIN:
                solve_model = first
            elif stage == _IN_3D:
                solve_model, solve_certify = model3, NO_CERTIFICATE
                solve_loads, solve_out = _continuation(one, res, k)
                iterations, jumped = res.iterations[k], res.jumped[k]
            solve(solve_model, solve_loads, opts, solve_certify, solve_out, record, stage == _IN_3D)
            if stage == _CHAIN and not _settled(res):
                record.count[0] = 0
                stage = _FULL
            else:
                if stage == _IN_3D:  # step k's planar part adds to its 3-D part
                    res.iterations[k] += iterations
                    res.jumped[k] |= jumped
                stage = _DONE
        j = next_index(claimed)


def inverse_node_lengths(nodes0, conn):
    """(n_nodes,) 1 / (shortest reference element at each node), 1/m: scales translation steps."""
    lengths = np.linalg.norm(nodes0[conn[:, 1]] - nodes0[conn[:, 0]], axis=1)
    shortest = np.full(nodes0.shape[0], np.inf)
    np.minimum.at(shortest, conn[:, 0], lengths)
    np.minimum.at(shortest, conn[:, 1], lengths)
    return 1.0 / shortest
