"""numba kernels of the rod model: element energy, gradient and exact Hessian, and assembly.

The discrete rod (two-node elements, one-point integration) stores per node a position x and a
rotation R (reference to current). An element with reference frame E0 (columns d1 along it, d2
across the width, d3 across the thickness) and nodal triads D_A = R_A E0, D_B = R_B E0 has

* bending and twist: psi = log(D_A^T D_B) (rad), energy psi^T C psi / (2 l0),
  C = diag(GJ, EI2, EI3);
* stretch: eps = |x_B - x_A| / l0 - 1, energy EA l0 eps^2 / 2;
* the Kirchhoff (no-shear) constraint by a stiff penalty: gamma_k = h_k . (x_B - x_A) / l0 with
  h_k = (d_k^A + d_k^B) / 2, k = 2, 3, energy k_s l0 (gamma_2^2 + gamma_3^2) / 2;
* the ideal hard-magnetic potential -A (R M) . B per unit length (the couple A (R M) x B),
  integrated along the element by the trapezoidal rule on the nodal rotations plus its
  Euler-Maclaurin end correction, exact to O(h^4) (see :func:`magnetic_correction`).

Variations are spatial: x += dx, R <- exp([dtheta]x) R. The element vector and matrix use the
order [x_A, theta_A, x_B, theta_B] (12). Gradients are the out-of-balance forces (N) and
moments (N m); the Hessian is exact in these coordinates, hence Newton converges quadratically.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit, uintp

from ..layout import (
    OUT_OF_PLANE_COMPONENTS,
    P_AREA,
    P_EA,
    P_EI2,
    P_EI3,
    P_GJ,
    P_LENGTH,
    P_SHEAR,
    PLANAR_COMPONENTS,
)
from .arrays import copy_into, njit_uncounted
from .rotations import (
    exp_coefficients,
    exp_components_into,
    jr_inv_coefficients,
    jr_inv_into,
    log_into,
)

N_SCRATCH = 13

#: What an assembly computes (its ``mode``): the energy alone, with the gradient, or with the
#: gradient and the Hessian as well. numpy integers, not Python ones: numba compiles a function
#: again for each literal Python int that a caller passes it, so ``assemble(..., HESSIAN, ...)``
#: and ``assemble(..., GRADIENT, ...)`` would be two compilations of the whole assembly.
ENERGY, GRADIENT, HESSIAN = np.int64(0), np.int64(1), np.int64(2)
#: :func:`assemble_chain`'s HESSIAN plus the magnetic gradient under a field rate.
HESSIAN_AND_RATE = np.int64(3)
#: The local entries of the rotations at node A and at node B (theta_A, theta_B) in an
#: element's vector and matrix; numpy integers, for one compilation of the helpers they select.
_THETA_A, _THETA_B = np.int64(3), np.int64(9)

#: What one assembly reads besides the state and the field (e elements, n_nodes nodes):
#: ``conn`` (e, 2) int node indices; ``frames`` (e, 3, 3) reference triads (columns d1, d2,
#: d3); ``props`` (e, 7) element constants (columns: layout.PROPERTY_COLUMNS); ``mag`` (e, 3)
#: A/m reference magnetization; ``dof`` (n_nodes, 6) int equation of each node component, -1
#: where held; ``planar``: the DOF map holds only the x-z plane's components 0, 2, 4;
#: ``chain``: a planar chain in its rotations alone (see :func:`assemble_chain`; the DOF map
#: then holds component 4 only).
Rod = namedtuple("Rod", ["conn", "frames", "props", "mag", "dof", "planar", "chain"])


@njit(cache=True)
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True, inline="always")  # called with literal offsets: one compile each otherwise
def _add_skew_block(h, r0, c0, v, scale):
    """h[r0:r0+3, c0:c0+3] += scale * [v]x."""
    h[r0 + 0, c0 + 1] -= scale * v[2]
    h[r0 + 0, c0 + 2] += scale * v[1]
    h[r0 + 1, c0 + 0] += scale * v[2]
    h[r0 + 1, c0 + 2] -= scale * v[0]
    h[r0 + 2, c0 + 0] -= scale * v[1]
    h[r0 + 2, c0 + 1] += scale * v[0]


@njit_uncounted()
def _director_hessian(h, r0, d, c, scale):
    """h[r0:, r0:] (3x3) += scale * (sym(d c^T) - (d . c) I), the second variation of d . c."""
    dc = d[0] * c[0] + d[1] * c[1] + d[2] * c[2]
    for i in range(3):
        for j in range(3):
            h[r0 + i, r0 + j] += scale * 0.5 * (d[i] * c[j] + c[i] * d[j])
        h[r0 + i, r0 + i] -= scale * dc


@njit(cache=True)
def _trace_skew_into(pm, t, out):
    """out = P [t]x (3x3)."""
    for i in range(3):
        out[i, 0] = pm[i, 1] * t[2] - pm[i, 2] * t[1]
        out[i, 1] = pm[i, 2] * t[0] - pm[i, 0] * t[2]
        out[i, 2] = pm[i, 0] * t[1] - pm[i, 1] * t[0]


@njit(cache=True, inline="always")
def magnetic_couple(rot, mag, field):
    """((R M) x B, R M . B): the ideal hard-magnetic couple per unit volume (N m / m^3, three
    floats) and minus the potential density (J / m^3). ``rot`` (3, 3) the node rotation,
    ``mag`` (3,) A/m the reference magnetization, ``field`` (3,) T."""
    m0 = rot[0, 0] * mag[0] + rot[0, 1] * mag[1] + rot[0, 2] * mag[2]
    m1 = rot[1, 0] * mag[0] + rot[1, 1] * mag[1] + rot[1, 2] * mag[2]
    m2 = rot[2, 0] * mag[0] + rot[2, 1] * mag[1] + rot[2, 2] * mag[2]
    couple = (m1 * field[2] - m2 * field[1], m2 * field[0] - m0 * field[2],
              m0 * field[1] - m1 * field[0])  # fmt: skip
    return couple, m0 * field[0] + m1 * field[1] + m2 * field[2]


@njit_uncounted()
def magnetic_terms(ra, rb, mag, field, w, mode, ge, he, sm, vm):
    """Magnetic potential of one element (J), fourth-order in h; adds its derivatives.

    The trapezoidal rule on the nodal rotations, ``-w (m_A + m_B) . B`` with m = R M and
    ``w = A l0 / 2`` (m^3), plus the Euler-Maclaurin end correction of
    :func:`magnetic_correction`. Adds the gradient (mode >= GRADIENT) and the Hessian (mode
    HESSIAN) to the rotation entries (3-5, 9-11) of ``ge`` (12,) and ``he`` (12, 12), which the
    caller zeroes.
    The potential is bilinear in M and B, so calls with unit M or B give its exact partial
    derivatives in them. ``sm`` (8, 3, 3) and ``vm`` (8, 3) are scratch.
    """
    energy = 0.0
    for side in range(2):
        rot = ra if side == 0 else rb
        couple, mb_ = magnetic_couple(rot, mag, field)
        energy -= w * mb_
        if mode == ENERGY:
            continue
        o = 3 + 6 * side
        for i in range(3):
            ge[o + i] -= w * couple[i]
        if mode == HESSIAN:
            # w [(m . B) I - sym(m B^T)] at the node.
            m0 = rot[0, 0] * mag[0] + rot[0, 1] * mag[1] + rot[0, 2] * mag[2]
            m1 = rot[1, 0] * mag[0] + rot[1, 1] * mag[1] + rot[1, 2] * mag[2]
            m2 = rot[2, 0] * mag[0] + rot[2, 1] * mag[1] + rot[2, 2] * mag[2]
            m = (m0, m1, m2)
            for i in range(3):
                for j in range(3):
                    he[o + i, o + j] -= w * 0.5 * (m[i] * field[j] + field[i] * m[j])
                he[o + i, o + i] += w * mb_
    return energy + magnetic_correction(ra, rb, mag, field, w, mode, ge, he, sm, vm)


@njit(cache=True, inline="always")
def magnetic_correction(ra, rb, mag, field, w, mode, ge, he, sm, vm):
    """Euler-Maclaurin end correction of the trapezoidal magnetic potential; returns energy (J).

    With k = vec(R_B R_A^T) (the element's rotation vector to O(psi^3)) and dm = R_B M - R_A M,
    the magnetic potential of the element is ``-w (m_A + m_B) . B + (w / 6) k . (dm x B)``:
    the integral of ``-A (R M) . B`` along the element to O(h^4) instead of O(h^2).
    Adds to the rotation entries (3-5, 9-11) of ``ge`` (12,) and ``he`` (12, 12) by ``mode``.
    ``sm`` (8, 3, 3) and ``vm`` (8, 3) are scratch.
    """
    pm = sm[0]
    for i in range(3):
        for j in range(3):
            pm[i, j] = rb[i, 0] * ra[j, 0] + rb[i, 1] * ra[j, 1] + rb[i, 2] * ra[j, 2]
    k0 = vm[0]
    k0[0] = 0.5 * (pm[2, 1] - pm[1, 2])
    k0[1] = 0.5 * (pm[0, 2] - pm[2, 0])
    k0[2] = 0.5 * (pm[1, 0] - pm[0, 1])
    ma = vm[1]
    mb = vm[2]
    for i in range(3):
        ma[i] = ra[i, 0] * mag[0] + ra[i, 1] * mag[1] + ra[i, 2] * mag[2]
        mb[i] = rb[i, 0] * mag[0] + rb[i, 1] * mag[1] + rb[i, 2] * mag[2]
    tau = vm[3]
    _cross_diff(mb, ma, field, tau)
    c = w / 6.0
    energy = c * (k0[0] * tau[0] + k0[1] * tau[1] + k0[2] * tau[2])
    if mode == ENERGY:
        return energy
    trp = pm[0, 0] + pm[1, 1] + pm[2, 2]
    beta = vm[4]
    _cross(field, k0, beta)
    _correction_gradient(pm, trp, tau, ma, mb, beta, c, ge, vm[5], vm[6])
    if mode == GRADIENT:
        return energy
    # The Hessian: (i) the second-order terms of P, (ii) V(P1) . tau1, (iii) k0 . tau2.
    _correction_hessian_p2_diagonal(pm, tau, c, he, sm)
    _correction_hessian_p2_cross(pm, tau, k0, c, he, vm[7])
    _correction_hessian_p1_tau1(pm, trp, ma, mb, field, c, he, sm)
    _correction_hessian_k0_tau2(ma, mb, beta, c, he)
    return energy


@njit(cache=True, inline="always")
def _correction_gradient(pm, trp, tau, ma, mb, beta, c, ge, ua, ub):
    """ge (12,) += the gradient (N m) of :func:`magnetic_correction` on the rotations:
    g_b = (tr P tau - P^T tau) / 2 + m_B x beta, g_a = -(tr P tau - P tau) / 2 - m_A x beta,
    times ``c`` = w / 6. ``pm`` (3, 3) P = R_B R_A^T, ``trp`` its trace, ``tau`` (3,) =
    (m_B - m_A) x B, ``ma``, ``mb`` (3,) A/m the current magnetizations, ``beta`` (3,) = B x
    k0; ``ua``, ``ub`` (3,) are scratch."""
    _cross(ma, beta, ua)
    _cross(mb, beta, ub)
    # g_b = (tr P tau - P^T tau) / 2 + m_B x (B x k0); g_a = -(tr P tau - P tau) / 2 - m_A x ...
    for i in range(3):
        ptt = pm[0, i] * tau[0] + pm[1, i] * tau[1] + pm[2, i] * tau[2]
        pt = pm[i, 0] * tau[0] + pm[i, 1] * tau[1] + pm[i, 2] * tau[2]
        ge[9 + i] += c * (0.5 * (trp * tau[i] - ptt) + ub[i])
        ge[3 + i] += c * (-0.5 * (trp * tau[i] - pt) - ua[i])


@njit(cache=True, inline="always")
def _correction_hessian_p2_diagonal(pm, tau, c, he, sm):
    """(i) of :func:`magnetic_correction`'s Hessian, the second-order terms of P (1/2 [b]^2 P
    + 1/2 P [a]^2 - [b] P [a]) against ``tau`` (3,), their aa and bb blocks into ``he`` (12,
    12), times ``c`` = w / 6; ``pm`` (3, 3) P; sm[1:4] are scratch."""
    x = sm[1]
    _trace_skew_into(pm, tau, x)  # P [tau]
    tr_x = x[0, 0] + x[1, 1] + x[2, 2]
    for i in range(3):
        for j in range(3):
            he[9 + i, 9 + j] -= c * 0.5 * (0.5 * (x[i, j] + x[j, i]) - (tr_x if i == j else 0.0))
    # [tau] P = -(P^T [tau])^T ; sym([tau]P) = -sym(P^T [tau])
    pt_m = sm[2]
    for i in range(3):
        for j in range(3):
            pt_m[i, j] = pm[j, i]
    y = sm[3]
    _trace_skew_into(pt_m, tau, y)  # P^T [tau]
    tr_y = y[0, 0] + y[1, 1] + y[2, 2]
    for i in range(3):
        for j in range(3):
            he[3 + i, 3 + j] -= c * 0.5 * (-0.5 * (y[i, j] + y[j, i]) + (tr_y if i == j else 0.0))


@njit(cache=True, inline="always")
def _correction_hessian_p2_cross(pm, tau, k0, c, he, ptau):
    """(i) of :func:`magnetic_correction`'s Hessian, its ab and ba blocks: X = [P^T tau] +
    2 tau k0^T, H_ba += X / 2, H_ab += X^T / 2, times ``c`` = w / 6, into ``he`` (12, 12);
    ``pm`` (3, 3) P, ``tau``, ``k0`` (3,); ``ptau`` (3,) is scratch."""
    for i in range(3):
        ptau[i] = pm[0, i] * tau[0] + pm[1, i] * tau[1] + pm[2, i] * tau[2]
    # X = [P^T tau] + 2 tau k0^T; H_ba += X / 2, H_ab += X^T / 2.
    for i in range(3):
        for j in range(3):
            xij = 2.0 * tau[i] * k0[j]
            he[9 + i, 3 + j] += c * 0.5 * xij
            he[3 + j, 9 + i] += c * 0.5 * xij
    _add_skew_block(he, 9, 3, ptau, 0.5 * c)
    _add_skew_block(he, 3, 9, ptau, -0.5 * c)


@njit(cache=True, inline="always")
def _correction_hessian_p1_tau1(pm, trp, ma, mb, field, c, he, sm):
    """(ii) of :func:`magnetic_correction`'s Hessian, V(P1) . tau1 with V(P1) = G_b b - G_a a,
    tau1 = T_b b - T_a a, times ``c`` = w / 6, into ``he`` (12, 12). ``pm`` (3, 3) P, ``trp``
    its trace, ``ma``, ``mb`` (3,) A/m the current magnetizations, ``field`` (3,) T; sm[4:8]
    are scratch."""
    gb = sm[4]
    ga = sm[5]
    for i in range(3):
        for j in range(3):
            gb[i, j] = -0.5 * pm[i, j]
            ga[i, j] = -0.5 * pm[j, i]
        gb[i, i] += 0.5 * trp
        ga[i, i] += 0.5 * trp
    tb = sm[6]
    ta = sm[7]
    # T = [B][m] = m B^T - (B . m) I
    bmb = field[0] * mb[0] + field[1] * mb[1] + field[2] * mb[2]
    bma = field[0] * ma[0] + field[1] * ma[1] + field[2] * ma[2]
    for i in range(3):
        for j in range(3):
            tb[i, j] = mb[i] * field[j]
            ta[i, j] = ma[i] * field[j]
        tb[i, i] -= bmb
        ta[i, i] -= bma
    for i in range(3):
        for j in range(3):
            sbb = 0.0
            saa = 0.0
            sba = 0.0
            for q in range(3):
                sbb += gb[q, i] * tb[q, j] + tb[q, i] * gb[q, j]
                saa += ga[q, i] * ta[q, j] + ta[q, i] * ga[q, j]
                sba += gb[q, i] * ta[q, j] + tb[q, i] * ga[q, j]
            he[9 + i, 9 + j] += c * sbb
            he[3 + i, 3 + j] += c * saa
            he[9 + i, 3 + j] -= c * sba
            he[3 + j, 9 + i] -= c * sba


@njit(cache=True, inline="always")
def _correction_hessian_k0_tau2(ma, mb, beta, c, he):
    """(iii) of :func:`magnetic_correction`'s Hessian, k0 . tau2: H_bb += sym(m_B beta^T) -
    (m_B . beta) I, H_aa -= the same with m_A, times ``c`` = w / 6, into ``he`` (12, 12);
    ``ma``, ``mb`` (3,) A/m the current magnetizations, ``beta`` (3,) = B x k0."""
    mbe = mb[0] * beta[0] + mb[1] * beta[1] + mb[2] * beta[2]
    mae = ma[0] * beta[0] + ma[1] * beta[1] + ma[2] * beta[2]
    for i in range(3):
        for j in range(3):
            he[9 + i, 9 + j] += c * 0.5 * (mb[i] * beta[j] + beta[i] * mb[j])
            he[3 + i, 3 + j] -= c * 0.5 * (ma[i] * beta[j] + beta[i] * ma[j])
        he[9 + i, 9 + i] -= c * mbe
        he[3 + i, 3 + i] += c * mae


@njit(cache=True)
def _cross_diff(a, b, c, out):
    """out = (a - b) x c."""
    d0 = a[0] - b[0]
    d1 = a[1] - b[1]
    d2 = a[2] - b[2]
    out[0] = d1 * c[2] - d2 * c[1]
    out[1] = d2 * c[0] - d0 * c[2]
    out[2] = d0 * c[1] - d1 * c[0]


@njit(cache=True, inline="always")
def _nodal_triads(ra, rb, frame, s3):
    """(D_A, D_B) = (R_A E0, R_B E0), the element's current triads at its nodes, in s3[0], s3[1]."""
    da = s3[0]
    db = s3[1]
    for i in range(3):
        for j in range(3):
            da[i, j] = ra[i, 0] * frame[0, j] + ra[i, 1] * frame[1, j] + ra[i, 2] * frame[2, j]
            db[i, j] = rb[i, 0] * frame[0, j] + rb[i, 1] * frame[1, j] + rb[i, 2] * frame[2, j]
    return da, db


@njit(cache=True, inline="always")
def _relative_rotation(da, db, prop, s3, v3):
    """(psi, mu): psi = log(D_A^T D_B) (rad) and the moment mu = C psi / l0 (N m), in v3[1]
    and v3[2]; s3[2] is scratch."""
    l0 = prop[P_LENGTH]
    lam = s3[2]
    for i in range(3):
        for j in range(3):
            lam[i, j] = da[0, i] * db[0, j] + da[1, i] * db[1, j] + da[2, i] * db[2, j]
    psi = v3[1]
    log_into(lam, psi)
    mu = v3[2]
    mu[0] = prop[P_GJ] * psi[0] / l0
    mu[1] = prop[P_EI2] * psi[1] / l0
    mu[2] = prop[P_EI3] * psi[2] / l0
    return psi, mu


@njit(cache=True, inline="always")
def _bending_hessian(psi, mu, prop, jinv, hs, s3, v3):
    """hs (3, 3) = the element's bending and twist Hessian in the right-perturbation coordinates
    of Lambda = D_A^T D_B, from psi = log(Lambda), mu = C psi / l0 and jinv = Jr^-1(psi);
    s3[4], s3[6] and v3[10:13] are scratch."""
    l0 = prop[P_LENGTH]
    # Bending Hessian in the right-perturbation coordinates sigma of Lambda:
    # H = Jinv^T C/l0 Jinv + sym(Jinv^T Y),
    # Y = -[mu]/2 - c [mu][psi] - c [mu x psi] + (c'/phi) psi ([psi]^2 mu)^T.
    phi = math.sqrt(psi[0] ** 2 + psi[1] ** 2 + psi[2] ** 2)
    cc, dcp = jr_inv_coefficients(phi)
    y = s3[4]
    nu = v3[10]
    _cross(mu, psi, nu)
    pm = psi[0] * mu[0] + psi[1] * mu[1] + psi[2] * mu[2]
    pp = phi * phi
    q = v3[11]  # [psi]^2 mu = psi (psi . mu) - |psi|^2 mu
    for i in range(3):
        q[i] = psi[i] * pm - pp * mu[i]
    # [mu][psi] = psi mu^T - (mu . psi) I
    for i in range(3):
        for j in range(3):
            y[i, j] = -cc * psi[i] * mu[j] + dcp * psi[i] * q[j]
        y[i, i] += cc * pm
    y[0, 1] += 0.5 * mu[2] + cc * nu[2]
    y[0, 2] -= 0.5 * mu[1] + cc * nu[1]
    y[1, 0] -= 0.5 * mu[2] + cc * nu[2]
    y[1, 2] += 0.5 * mu[0] + cc * nu[0]
    y[2, 0] += 0.5 * mu[1] + cc * nu[1]
    y[2, 1] -= 0.5 * mu[0] + cc * nu[0]
    cdiag = v3[12]
    cdiag[0] = prop[P_GJ] / l0
    cdiag[1] = prop[P_EI2] / l0
    cdiag[2] = prop[P_EI3] / l0
    for i in range(3):
        for j in range(3):
            s = 0.0
            for k in range(3):
                s += jinv[k, i] * cdiag[k] * jinv[k, j]
            hs[i, j] = s
    x = s3[6]
    for i in range(3):
        for j in range(3):
            x[i, j] = jinv[0, i] * y[0, j] + jinv[1, i] * y[1, j] + jinv[2, i] * y[2, j]
    for i in range(3):
        for j in range(3):
            hs[i, j] += 0.5 * (x[i, j] + x[j, i])


@njit(cache=True, inline="always")
def _stretch_gradient(c, clen, eps, prop, ge, tdir):
    """ge (12,) += the stretch gradient (N) on x_A, x_B, from the chord ``c`` (3,) m, its
    length ``clen`` m and the strain ``eps``; ``tdir`` (3,) receives the chord's direction."""
    ea = prop[P_EA]
    for i in range(3):
        tdir[i] = c[i] / clen
        ge[6 + i] += ea * eps * tdir[i]
        ge[i] -= ea * eps * tdir[i]


@njit(cache=True, inline="always")
def _shear_terms(da, db, c, gam, prop, mode, ge, he, grad, cr, dk):
    """Add the shear penalty's gradient to ``ge`` (12,) and (mode HESSIAN) its Hessian to
    ``he`` (12, 12), from the nodal triads ``da``, ``db`` (3, 3), the chord ``c`` (3,) m and
    the shear strains ``gam`` (2,). The gradient of gamma_k is (-h/l0, (d^A x c)/(2 l0), h/l0,
    (d^B x c)/(2 l0)); ``grad`` (12,) receives it, ``cr``, ``dk`` (3,) are scratch."""
    l0 = prop[P_LENGTH]
    ks = prop[P_SHEAR]
    for k in range(2):
        sk = ks * l0 * gam[k]
        for i in range(3):
            h = 0.5 * (da[i, k + 1] + db[i, k + 1]) / l0
            grad[i] = -h
            grad[6 + i] = h
        _shear_director_terms(da, k, _THETA_A, c, l0, sk, mode, he, grad, cr, dk)
        _shear_director_terms(db, k, _THETA_B, c, l0, sk, mode, he, grad, cr, dk)
        if mode == HESSIAN:
            for i in range(12):
                for j in range(12):
                    he[i, j] += ks * l0 * grad[i] * grad[j]
        for i in range(12):
            ge[i] += sk * grad[i]


@njit(cache=True, inline="always")
def _shear_director_terms(d, k, o, c, l0, sk, mode, he, grad, cr, dk):
    """The part of shear strain gamma_k (k = 0, 1: across the width, the thickness) through
    one node's director d_k = d[:, k + 1] (``d`` (3, 3) the node's triad; ``o`` its rotation
    entries, 3 or 9): grad[o:o+3] = (d_k x c) / (2 l0) and (mode HESSIAN) he (12, 12) += its
    second variation times ``sk`` = k_s l0 gamma_k (N). ``cr``, ``dk`` (3,) are scratch."""
    for i in range(3):
        dk[i] = d[i, k + 1]
    _cross(dk, c, cr)
    for i in range(3):
        grad[o + i] = 0.5 * cr[i] / l0
    if mode == HESSIAN:
        _director_hessian(he, o, dk, c, 0.5 * sk / l0)
        # d/dc of (a x d) . c / (2 l0) = -[d]x a / (2 l0): rows x_B (+), x_A (-).
        _add_skew_block(he, 6, o, dk, -0.5 * sk / l0)
        _add_skew_block(he, 0, o, dk, 0.5 * sk / l0)
        _add_skew_block(he, o, 6, dk, 0.5 * sk / l0)
        _add_skew_block(he, o, 0, dk, -0.5 * sk / l0)


@njit(cache=True, inline="always")
def _bending_gradient(psi, mu, db, ge, jinv, rho, ms):
    """ge (12,) += the bending and twist gradient (N m): the moment ms = D_B Jr^-T(psi) mu at
    B, its opposite at A. ``jinv`` (3, 3) receives Jr^-1(psi), ``ms`` (3,) the moment;
    ``rho`` (3,) is scratch."""
    jr_inv_into(psi, jinv)
    for i in range(3):
        rho[i] = jinv[0, i] * mu[0] + jinv[1, i] * mu[1] + jinv[2, i] * mu[2]
    for i in range(3):
        ms[i] = db[i, 0] * rho[0] + db[i, 1] * rho[1] + db[i, 2] * rho[2]
        ge[9 + i] += ms[i]
        ge[3 + i] -= ms[i]


@njit(cache=True, inline="always")
def _stretch_hessian(clen, eps, prop, tdir, he):
    """he (12, 12) += the stretch Hessian (N/m) on x_A, x_B, from the chord's length ``clen``
    m, the strain ``eps`` and the chord's direction ``tdir`` (3,)."""
    l0 = prop[P_LENGTH]
    ea = prop[P_EA]
    n_axial = ea * eps
    for i in range(3):
        for j in range(3):
            kc = (ea / l0 - n_axial / clen) * tdir[i] * tdir[j]
            if i == j:
                kc += n_axial / clen
            he[i, j] += kc
            he[6 + i, 6 + j] += kc
            he[i, 6 + j] -= kc
            he[6 + i, j] -= kc


@njit(cache=True, inline="always")
def _add_bending_hessian(psi, mu, db, ms, prop, jinv, he, s3, v3):
    """he (12, 12) += the bending and twist Hessian (N m) on the rotations: K_s = D_B H D_B^T
    (H of :func:`_bending_hessian`) on aa and bb, -K_s on ab and ba, and the spins of the
    moment ``ms`` (3,) at B, +[m_s]/2 on ab, -[m_s]/2 on ba. ``jinv`` (3, 3) = Jr^-1(psi);
    s3[4:8] and v3[10:13] are scratch."""
    hs = s3[5]
    _bending_hessian(psi, mu, prop, jinv, hs, s3, v3)
    tmp = s3[7]
    for i in range(3):
        for j in range(3):
            tmp[i, j] = db[i, 0] * hs[0, j] + db[i, 1] * hs[1, j] + db[i, 2] * hs[2, j]
    for i in range(3):
        for j in range(3):
            ksij = tmp[i, 0] * db[j, 0] + tmp[i, 1] * db[j, 1] + tmp[i, 2] * db[j, 2]
            he[3 + i, 3 + j] += ksij
            he[9 + i, 9 + j] += ksij
            he[3 + i, 9 + j] -= ksij
            he[9 + i, 3 + j] -= ksij
    _add_skew_block(he, 3, 9, ms, 0.5)
    _add_skew_block(he, 9, 3, ms, -0.5)


@njit_uncounted()
def element_terms(xa, xb, ra, rb, frame, prop, mag, field, mode, ge, he, s3, v3, grad, sm, vm):
    """Energy (J) of one element; fills ``ge`` (12,) and ``he`` (12, 12) by ``mode``.

    ENERGY: energy only; GRADIENT: energy and gradient; HESSIAN: energy, gradient and Hessian.
    ``s3`` (N_SCRATCH, 3, 3), ``v3`` (N_SCRATCH, 3), ``grad`` (12,), ``sm`` (8, 3, 3) and
    ``vm`` (8, 3) are scratch space.
    """
    l0 = prop[P_LENGTH]
    ea = prop[P_EA]
    ks = prop[P_SHEAR]
    w = 0.5 * prop[P_AREA] * l0
    da, db = _nodal_triads(ra, rb, frame, s3)
    c = v3[0]
    for i in range(3):
        c[i] = xb[i] - xa[i]
    clen = math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
    eps = clen / l0 - 1.0
    energy = 0.5 * ea * l0 * eps * eps

    # Bending and twist through the relative rotation.
    psi, mu = _relative_rotation(da, db, prop, s3, v3)
    energy += 0.5 * (psi[0] * mu[0] + psi[1] * mu[1] + psi[2] * mu[2])

    gam = v3[5]
    for k in range(2):
        g = 0.0
        for i in range(3):
            g += 0.5 * (da[i, k + 1] + db[i, k + 1]) * c[i]
        gam[k] = g / l0
        energy += 0.5 * ks * l0 * gam[k] * gam[k]
    if mode == ENERGY:
        return energy + magnetic_terms(ra, rb, mag, field, w, ENERGY, ge, he, sm, vm)

    for i in range(12):
        ge[i] = 0.0
    tdir = v3[8]
    _stretch_gradient(c, clen, eps, prop, ge, tdir)
    if mode == HESSIAN:
        for i in range(12):
            for j in range(12):
                he[i, j] = 0.0
    _shear_terms(da, db, c, gam, prop, mode, ge, he, grad, v3[6], v3[7])
    jinv = s3[3]
    ms = v3[6]
    _bending_gradient(psi, mu, db, ge, jinv, v3[9], ms)
    if mode == GRADIENT:
        return energy + magnetic_terms(ra, rb, mag, field, w, GRADIENT, ge, he, sm, vm)

    _stretch_hessian(clen, eps, prop, tdir, he)
    _add_bending_hessian(psi, mu, db, ms, prop, jinv, he, s3, v3)
    return energy + magnetic_terms(ra, rb, mag, field, w, HESSIAN, ge, he, sm, vm)


@njit(cache=True, inline="always")
def _planar_magnetic(ra, rb, mag, field, w, sb, cb):
    """Magnetic potential of a planar element and its derivatives in the nodal rotations.

    ``w`` = A l0 / 2 (m^3), ``sb``, ``cb`` = sin, cos of the relative rotation about y. The
    trapezoid -w (m_A + m_B) . B plus the end correction (w / 6) sin(dbeta) (p_B - p_A) (see
    :func:`magnetic_correction`), p = (y x m) . B, dp/dbeta = -m . B. Returns (energy J,
    d/dbeta_A, d/dbeta_B (N m), m_A . B, m_B . B, p_A, p_B).
    """
    # Magnetization in the current configuration.
    max_ = ra[0, 0] * mag[0] + ra[0, 2] * mag[2]
    maz = ra[2, 0] * mag[0] + ra[2, 2] * mag[2]
    mbx = rb[0, 0] * mag[0] + rb[0, 2] * mag[2]
    mbz = rb[2, 0] * mag[0] + rb[2, 2] * mag[2]
    return _planar_magnetic_of(max_, maz, mbx, mbz, field[0], field[2], w, sb, cb)


@njit(cache=True, inline="always")
def _planar_magnetic_of(max_, maz, mbx, mbz, bx, bz, w, sb, cb):
    """:func:`_planar_magnetic` from the current magnetizations m_A = (max_, maz), m_B = (mbx,
    mbz) (A/m, x-z components) and the field (bx, bz) (T)."""
    # The magnetizations' components along B, and their couples about y, (y x m) . B.
    mab = max_ * bx + maz * bz
    mbb = mbx * bx + mbz * bz
    pa = maz * bx - max_ * bz
    pb = mbz * bx - mbx * bz
    fc = pb - pa
    wc = w / 6.0
    energy = -w * (mab + mbb) + wc * sb * fc
    grad_a = -w * pa + wc * (sb * mab - cb * fc)
    grad_b = -w * pb + wc * (cb * fc - sb * mbb)
    return energy, grad_a, grad_b, mab, mbb, pa, pb


@njit(cache=True, inline="always")
def _planar_magnetic_correction_hessian(w, sb, cb, mab, mbb, pa, pb):
    """Second derivatives (N m) of the end correction of :func:`_planar_magnetic` in
    (beta_A, beta_B): (d2/dbeta_A2, d2/dbeta_B2, d2/dbeta_A dbeta_B), from its outputs. (The
    trapezoid's are w m_A . B and w m_B . B on the diagonal.)"""
    fc = pb - pa
    wc = w / 6.0
    return (
        wc * (-sb * fc - 2.0 * cb * mab + sb * pa),
        wc * (-sb * fc - 2.0 * cb * mbb - sb * pb),
        wc * (sb * fc + cb * (mab + mbb)),
    )


@njit(cache=True, inline="always")
def element_terms_planar(xa, xb, ra, rb, frame, prop, mag, field, mode, ge, he):
    """:func:`element_terms` restricted to the x-z plane (same energy, fewer unknowns).

    For a problem symmetric about the x-z plane (rotations about y only, d2 = +-y, M and B in
    the plane). Local order [x_A, z_A, beta_A, x_B, z_B, beta_B]; beta is the rotation about +y
    (rad). ``ge`` (12,) and ``he`` (12, 12) receive the result in their leading 6 entries.
    """
    dbeta = planar_relative_rotation(ra, rb)
    return _element_terms_turned(
        xa, xb, ra, rb, frame, prop, mag, field, mode, ge, he, dbeta, math.sin(dbeta),
        math.cos(dbeta),
    )  # fmt: skip


@njit(cache=True, inline="always")
def _element_terms_turned(xa, xb, ra, rb, frame, prop, mag, field, mode, ge, he, dbeta, sb, cb):
    """:func:`element_terms_planar` given the relative rotation ``dbeta`` (rad) from A to B
    and its sine and cosine ``sb``, ``cb``."""
    l0 = prop[P_LENGTH]
    ea = prop[P_EA]
    ks = prop[P_SHEAR]
    ei = prop[P_EI2]
    w = 0.5 * prop[P_AREA] * l0
    cx = xb[0] - xa[0]
    cz = xb[2] - xa[2]
    clen = math.sqrt(cx * cx + cz * cz)
    eps = clen / l0 - 1.0
    # Current thickness directors d3 = R d3_0 (x-z components) and y x d3 = (d3_z, -d3_x).
    ax = ra[0, 0] * frame[0, 2] + ra[0, 2] * frame[2, 2]
    az = ra[2, 0] * frame[0, 2] + ra[2, 2] * frame[2, 2]
    bx = rb[0, 0] * frame[0, 2] + rb[0, 2] * frame[2, 2]
    bz = rb[2, 0] * frame[0, 2] + rb[2, 2] * frame[2, 2]
    hx = 0.5 * (ax + bx) / l0
    hz = 0.5 * (az + bz) / l0
    gam = hx * cx + hz * cz
    e_mag, g_mag_a, g_mag_b, mab, mbb, pa, pb = _planar_magnetic(ra, rb, mag, field, w, sb, cb)
    energy = 0.5 * ea * l0 * eps * eps + 0.5 * ks * l0 * gam * gam
    energy += 0.5 * ei * dbeta * dbeta / l0 + e_mag
    if mode == ENERGY:
        return energy
    n_ax = ea * eps
    tx = cx / clen
    tz = cz / clen
    sk = ks * l0 * gam
    m_bend = ei * dbeta / l0
    # Gradient of gamma: x_A: -h, x_B: +h, beta_A: (y x d3_A) . c / (2 l0), beta_B likewise.
    g_ba = 0.5 * (az * cx - ax * cz) / l0
    g_bb = 0.5 * (bz * cx - bx * cz) / l0
    grad = (-hx, -hz, g_ba, hx, hz, g_bb)
    ge[0] = -n_ax * tx - sk * hx
    ge[1] = -n_ax * tz - sk * hz
    ge[2] = sk * g_ba - m_bend + g_mag_a
    ge[3] = -ge[0]
    ge[4] = -ge[1]
    ge[5] = sk * g_bb + m_bend + g_mag_b
    if mode == GRADIENT:
        return energy
    for i in range(6):
        for j in range(6):
            he[i, j] = ks * l0 * grad[i] * grad[j]
    kt = ea / l0 - n_ax / clen
    kn = n_ax / clen
    kxx = kt * tx * tx + kn
    kxz = kt * tx * tz
    kzz = kt * tz * tz + kn
    for ra0 in (0, 3):
        for cb0 in (0, 3):
            sign = 1.0 if ra0 == cb0 else -1.0
            he[ra0, cb0] += sign * kxx
            he[ra0, cb0 + 1] += sign * kxz
            he[ra0 + 1, cb0] += sign * kxz
            he[ra0 + 1, cb0 + 1] += sign * kzz
    # Second variations of gamma: d2/dbeta2 (y x (y x d3)) . c = -d3 . c; mixed with c: y x d3.
    he[2, 2] += sk * (-0.5 * (ax * cx + az * cz) / l0) + w * mab + ei / l0
    he[5, 5] += sk * (-0.5 * (bx * cx + bz * cz) / l0) + w * mbb + ei / l0
    c_aa, c_bb, c_ab = _planar_magnetic_correction_hessian(w, sb, cb, mab, mbb, pa, pb)
    he[2, 2] += c_aa
    he[5, 5] += c_bb
    he[2, 5] += c_ab - ei / l0
    he[5, 2] += c_ab - ei / l0
    for col, yx, yz in ((2, az, -ax), (5, bz, -bx)):
        for row, sign in ((0, -1.0), (3, 1.0)):
            he[row, col] += sign * sk * 0.5 * yx / l0
            he[row + 1, col] += sign * sk * 0.5 * yz / l0
            he[col, row] += sign * sk * 0.5 * yx / l0
            he[col, row + 1] += sign * sk * 0.5 * yz / l0
    return energy


@njit(cache=True)
def element_workspace():
    """Scratch arrays for :func:`element_terms`: (ge, he, s3, v3, grad12, sm, vm)."""
    return (
        np.empty(12),
        np.empty((12, 12)),
        np.empty((N_SCRATCH, 3, 3)),
        np.empty((N_SCRATCH, 3)),
        np.empty(12),
        np.empty((8, 3, 3)),
        np.empty((8, 3)),
    )


@njit_uncounted(nogil=True)
def assemble(x, r, rod, field, mode, grad, band, ws):
    """Total energy (J); fills the free-DOF gradient ``grad`` (n,) and banded Hessian ``band``.

    ``x`` (n_nodes, 3) m and ``r`` (n_nodes, 3, 3) the state, ``rod`` a :data:`Rod`, ``field``
    (3,) T. ``band`` is lower-banded, shape (n, bw + 1); see banded.py. ``ws`` is the element
    workspace from :func:`element_workspace`. ``mode``: ENERGY (the energy alone), GRADIENT
    (and the gradient) or HESSIAN (and the Hessian). ``rod.planar`` selects
    :func:`element_terms_planar`.
    """
    if mode >= GRADIENT:
        grad[:] = 0.0
    if mode == HESSIAN:
        band[:, :] = 0.0
    # The element loops take the rod's arrays one by one (numba passes named tuples between
    # compiled functions more slowly than plain arguments).
    conn, frames, props, mag, dof = rod.conn, rod.frames, rod.props, rod.mag, rod.dof
    if rod.chain:  # modes 0-2 read no d_field and write no rate: field and grad stand in
        return assemble_chain(r, conn, props, mag, dof, field, mode, grad, band, field, grad)
    if rod.planar:
        return _assemble_planar(x, r, conn, frames, props, mag, dof, field, mode, grad, band, ws)
    return _assemble_spatial(x, r, conn, frames, props, mag, dof, field, mode, grad, band, ws)


@njit(cache=True, inline="always")
def _equations3(a, b, dof, comps):
    """The six equation numbers of an element with the three components ``comps`` per node
    (local order: those of node a, then of node b); -1 where held."""
    c0, c1, c2 = comps
    return (dof[a, c0], dof[a, c1], dof[a, c2], dof[b, c0], dof[b, c1], dof[b, c2])


@njit(cache=True, inline="always")
def _equations6(a, b, dof):
    """The twelve equation numbers of a 3-D element: all six components of each node
    (layout.SPATIAL_COMPONENTS), in the order [x_A, theta_A, x_B, theta_B]."""
    return (
        dof[a, 0], dof[a, 1], dof[a, 2], dof[a, 3], dof[a, 4], dof[a, 5],
        dof[b, 0], dof[b, 1], dof[b, 2], dof[b, 3], dof[b, 4], dof[b, 5],
    )  # fmt: skip


@njit(cache=True, inline="always")
def _scatter(eq, mode, ge, he, grad, band):
    """Add an element's vector ``ge`` and (mode HESSIAN) matrix ``he`` into ``grad`` and ``band``;
    local entry p is equation ``eq[p]`` (:func:`_equations3`, :func:`_equations6`)."""
    for p in range(len(eq)):
        gp = eq[p]
        if gp < 0:
            continue
        grad[uintp(gp)] += ge[p]
        if mode < HESSIAN:
            continue
        for q in range(len(eq)):
            gq = eq[q]
            if 0 <= gq <= gp:
                band[uintp(gp), uintp(gp - gq)] += he[p, q]


@njit(cache=True, inline="always")
def _assemble_planar(x, r, conn, frames, props, mag, dof, field, mode, grad, band, ws):
    """:func:`assemble` with :func:`element_terms_planar` (kept apart from the 3-D loop, which
    would otherwise slow this one down about threefold)."""
    ge, he = ws[0], ws[1]
    total = 0.0
    for e in range(conn.shape[0]):
        a = conn[e, 0]
        b = conn[e, 1]
        total += element_terms_planar(
            x[a], x[b], r[a], r[b], frames[e], props[e], mag[e], field, mode, ge, he
        )
        if mode >= GRADIENT:
            _scatter(_equations3(a, b, dof, PLANAR_COMPONENTS), mode, ge, he, grad, band)
    return total


@njit(cache=True, inline="always")
def _assemble_spatial(x, r, conn, frames, props, mag, dof, field, mode, grad, band, ws):
    """:func:`assemble` with :func:`element_terms` (full 3-D)."""
    ge, he, s3, v3, g12, sm, vm = ws
    total = 0.0
    for e in range(conn.shape[0]):
        a = conn[e, 0]
        b = conn[e, 1]
        total += element_terms(
            x[a], x[b], r[a], r[b], frames[e], props[e], mag[e], field, mode, ge, he, s3, v3,
            g12, sm, vm,
        )  # fmt: skip
        if mode >= GRADIENT:
            _scatter(_equations6(a, b, dof), mode, ge, he, grad, band)
    return total


@njit_uncounted()
def assemble_with_rate(x, r, rod, field, d_field, grad, rate, band, ws):
    """:func:`assemble` (mode HESSIAN) and :func:`magnetic_gradient` under ``d_field`` into
    ``rate`` (n,), in one pass over the elements of a planar rod (which then share each
    element's relative rotation and its sine and cosine; the same floating-point results)."""
    if rod.chain:
        rate[:] = 0.0
        grad[:] = 0.0
        band[:, :] = 0.0
        return assemble_chain(
            r, rod.conn, rod.props, rod.mag, rod.dof, field, HESSIAN_AND_RATE, grad, band,
            d_field, rate,
        )  # fmt: skip
    if not rod.planar:
        energy = assemble(x, r, rod, field, HESSIAN, grad, band, ws)
        magnetic_gradient(r, rod, d_field, rate, ws)
        return energy
    grad[:] = 0.0
    band[:, :] = 0.0
    rate[:] = 0.0
    conn, frames, props, mag, dof = rod.conn, rod.frames, rod.props, rod.mag, rod.dof
    ge, he = ws[0], ws[1]
    total = 0.0
    for e in range(conn.shape[0]):
        a = conn[e, 0]
        b = conn[e, 1]
        dbeta = planar_relative_rotation(r[a], r[b])
        sb = math.sin(dbeta)
        cb = math.cos(dbeta)
        total += _element_terms_turned(
            x[a], x[b], r[a], r[b], frames[e], props[e], mag[e], field, HESSIAN, ge, he, dbeta,
            sb, cb,
        )  # fmt: skip
        _scatter(_equations3(a, b, dof, PLANAR_COMPONENTS), HESSIAN, ge, he, grad, band)
        w = 0.5 * props[e, P_AREA] * props[e, P_LENGTH]
        _, g_a, g_b, _, _, _, _ = _planar_magnetic(r[a], r[b], mag[e], d_field, w, sb, cb)
        if dof[a, 4] >= 0:
            rate[dof[a, 4]] += g_a
        if dof[b, 4] >= 0:
            rate[dof[b, 4]] += g_b
    return total


@njit_uncounted()
def assemble_chain(r, conn, props, mag, dof, field, mode, grad, band, d_field, rate):
    """:func:`assemble` of a planar chain in its nodal rotations alone (``dof`` numbers
    component 4, the rotation about y, only; ``grad`` and ``band`` (n, 2) as in assemble, and
    zeroed by the caller).

    Under a uniform field no load acts on the positions, so at every equilibrium of a chain
    clamped at one end each element's force vanishes: it is unstretched and unsheared, its
    chord l0 R_A exp(dbeta / 2 [y]x) d1 (:func:`kirchhoff_positions`). Eliminating the
    positions so leaves the bending and magnetic energy of the rotations, whose Hessian is the
    exact Schur complement of the full planar tangent (positive definite exactly where that
    is): the same equilibria and stability, with a third of the unknowns and a tridiagonal
    tangent. Mode HESSIAN_AND_RATE is HESSIAN plus the magnetic gradient under ``d_field``
    added into ``rate`` (sharing each element's trigonometry, as :func:`assemble_with_rate`).
    """
    total = 0.0
    for e in range(conn.shape[0]):
        a = conn[e, 0]
        b = conn[e, 1]
        # The nodes' rotations about y (x-z entries; scalars, not views, which numba counts).
        a00, a02, a20, a22 = r[a, 0, 0], r[a, 0, 2], r[a, 2, 0], r[a, 2, 2]
        b00, b02, b20, b22 = r[b, 0, 0], r[b, 0, 2], r[b, 2, 0], r[b, 2, 2]
        sb, cb = _relative_sine_cosine(a00, a20, b00, b02, b20, b22)
        dbeta = math.atan2(sb, cb)
        l0 = props[e, P_LENGTH]
        ei = props[e, P_EI2]
        w = 0.5 * props[e, P_AREA] * l0
        m0, m2 = mag[e, 0], mag[e, 2]
        max_, maz = a00 * m0 + a02 * m2, a20 * m0 + a22 * m2
        mbx, mbz = b00 * m0 + b02 * m2, b20 * m0 + b22 * m2
        e_mag, g_a, g_b, mab, mbb, pa, pb = _planar_magnetic_of(
            max_, maz, mbx, mbz, field[0], field[2], w, sb, cb
        )  # fmt: skip
        total += 0.5 * ei * dbeta * dbeta / l0 + e_mag
        if mode == ENERGY:
            continue
        m_bend = ei * dbeta / l0
        ga = dof[a, 4]
        gb = dof[b, 4]
        if ga >= 0:
            grad[uintp(ga)] += g_a - m_bend
        if gb >= 0:
            grad[uintp(gb)] += g_b + m_bend
        if mode == GRADIENT:
            continue
        c_aa, c_bb, c_ab = _planar_magnetic_correction_hessian(w, sb, cb, mab, mbb, pa, pb)
        if ga >= 0:
            band[uintp(ga), 0] += w * mab + ei / l0 + c_aa
        if gb >= 0:
            band[uintp(gb), 0] += w * mbb + ei / l0 + c_bb
        if ga >= 0 and gb >= 0:
            band[uintp(max(ga, gb)), uintp(abs(gb - ga))] += c_ab - ei / l0
        if mode == HESSIAN_AND_RATE:
            _, d_a, d_b, _, _, _, _ = _planar_magnetic_of(
                max_, maz, mbx, mbz, d_field[0], d_field[2], w, sb, cb
            )  # fmt: skip
            if ga >= 0:
                rate[uintp(ga)] += d_a
            if gb >= 0:
                rate[uintp(gb)] += d_b
    return total


@njit(cache=True, inline="always")
def _relative_sine_cosine(a00, a20, b00, b02, b20, b22):
    """(sin, cos) of the rotation about y from node A to node B of a planar element, the
    entries (0, 2) and (0, 0) of R_A^T R_B (R_A's first column (a00, 0, a20), R_B's x-z
    entries)."""
    return a00 * b02 + a20 * b22, a00 * b00 + a20 * b20


@njit(cache=True)
def kirchhoff_positions(x, r, conn, frames, props):
    """Place the nodes of a chain from its rotations: x_B = x_A + l0 R_A exp(dbeta / 2 [y]x)
    d1 for each element in order (each element's start placed before it), the unstretched,
    unsheared chord of :func:`assemble_chain`. ``x`` (n_nodes, 3) m keeps the first start."""
    for e in range(conn.shape[0]):
        a = conn[e, 0]
        b = conn[e, 1]
        a00, a02, a20, a22 = r[a, 0, 0], r[a, 0, 2], r[a, 2, 0], r[a, 2, 2]
        sb, cb = _relative_sine_cosine(a00, a20, r[b, 0, 0], r[b, 0, 2], r[b, 2, 0], r[b, 2, 2])
        # Half the angle (|dbeta| < pi): cos = sqrt((1 + cos dbeta) / 2), sin = sin dbeta / 2 cos.
        c = math.sqrt(0.5 * (1.0 + cb))
        s = 0.5 * sb / c
        l0 = props[e, P_LENGTH]
        t0, t2 = frames[e, 0, 0], frames[e, 2, 0]
        vx = l0 * (c * t0 + s * t2)
        vz = l0 * (c * t2 - s * t0)
        x[b, 0] = x[a, 0] + a00 * vx + a02 * vz
        x[b, 1] = x[a, 1]
        x[b, 2] = x[a, 2] + a20 * vx + a22 * vz
    return x


@njit(cache=True, inline="always")
def planar_relative_rotation(ra, rb):
    """Angle (rad) of the rotation about y from node A to node B of a planar element."""
    # Lambda = R_A^T R_B.
    lam00 = ra[0, 0] * rb[0, 0] + ra[1, 0] * rb[1, 0] + ra[2, 0] * rb[2, 0]
    lam02 = ra[0, 0] * rb[0, 2] + ra[1, 0] * rb[1, 2] + ra[2, 0] * rb[2, 2]
    return math.atan2(lam02, lam00)


@njit_uncounted()
def element_magnetic_gradient(r, rod, e, mag, field, ge, ws):
    """Gradient (N m) of element ``e``'s magnetic potential under ``mag`` (3,) A/m and ``field``
    (3,) T, into ``ge``: 12 local entries [x_A, theta_A, x_B, theta_B] in 3-D, the leading 6
    [x_A, z_A, beta_A, x_B, z_B, beta_B] in a planar rod. Bilinear in ``mag`` and ``field``."""
    a = rod.conn[e, 0]
    b = rod.conn[e, 1]
    w = 0.5 * rod.props[e, P_AREA] * rod.props[e, P_LENGTH]
    ge[:] = 0.0
    if rod.planar:
        dbeta = planar_relative_rotation(r[a], r[b])
        _, g_a, g_b, _, _, _, _ = _planar_magnetic(
            r[a], r[b], mag, field, w, math.sin(dbeta), math.cos(dbeta)
        )
        ge[2] = g_a
        ge[5] = g_b
        return
    he, sm, vm = ws[1], ws[5], ws[6]
    magnetic_terms(r[a], r[b], mag, field, w, GRADIENT, ge, he, sm, vm)


@njit_uncounted()
def magnetic_gradient(r, rod, field, grad, ws):
    """grad (n,) = gradient of the magnetic potential alone under ``field`` (no elastic part).

    Used as d(gradient)/d(load) for the continuation predictor (the potential is linear in B).
    """
    grad[:] = 0.0
    conn, dof = rod.conn, rod.dof
    ge = ws[4]
    if rod.planar:
        for e in range(conn.shape[0]):
            a = conn[e, 0]
            b = conn[e, 1]
            dbeta = planar_relative_rotation(r[a], r[b])
            w = 0.5 * rod.props[e, P_AREA] * rod.props[e, P_LENGTH]
            _, g_a, g_b, _, _, _, _ = _planar_magnetic(
                r[a], r[b], rod.mag[e], field, w, math.sin(dbeta), math.cos(dbeta)
            )
            if dof[a, 4] >= 0:
                grad[dof[a, 4]] += g_a
            if dof[b, 4] >= 0:
                grad[dof[b, 4]] += g_b
        return
    for e in range(conn.shape[0]):
        element_magnetic_gradient(r, rod, e, rod.mag[e], field, ge, ws)
        _scatter(_equations6(conn[e, 0], conn[e, 1], dof), GRADIENT, ge, ws[1], grad, ws[1])


@njit(cache=True, inline="always")
def rotate_about_y(r, node, angle):
    """r[node] (3, 3) <- exp(angle [y]x) r[node]: :func:`rotations.exp_components_into` (0,
    angle, 0) times it, with its zero products left out (the same floating-point result).
    Indexed, not a view (numba counts references to views)."""
    a, b = exp_coefficients(angle * angle)
    c = 1.0 - b * (angle * angle)
    s = a * angle
    for j in range(3):
        r0 = r[node, 0, j]
        r2 = r[node, 2, j]
        r[node, 0, j] = c * r0 + s * r2
        r[node, 2, j] = -s * r0 + c * r2


@njit_uncounted()
def apply_increment(x, r, dof, delta, scale, rot_tmp, rot_out):
    """x += scale * dx and R <- exp(scale * dtheta) R for every node (held components: 0)."""
    for node in range(x.shape[0]):
        for i in range(3):
            g = dof[node, i]
            if g >= 0:
                x[node, i] += scale * delta[g]
        ga, gb, gc = dof[node, 3], dof[node, 4], dof[node, 5]
        if ga < 0 and gc < 0:  # a rotation about y alone (a planar model), or none
            if gb >= 0:
                rotate_about_y(r, node, scale * delta[gb])
            continue
        exp_components_into(
            scale * delta[ga] if ga >= 0 else 0.0,
            scale * delta[gb] if gb >= 0 else 0.0,
            scale * delta[gc] if gc >= 0 else 0.0,
            rot_tmp,
        )
        for i in range(3):
            for j in range(3):
                rot_out[i, j] = (
                    rot_tmp[i, 0] * r[node, 0, j]
                    + rot_tmp[i, 1] * r[node, 1, j]
                    + rot_tmp[i, 2] * r[node, 2, j]
                )
        copy_into(r[node], rot_out)


@njit(cache=True, inline="always")
def element_out_of_plane_hessian(x, r, rod, e, field, ho):
    """ho (6, 6) = the out-of-plane block of :func:`element_terms`' Hessian at a planar state,
    for element ``e`` of the :data:`Rod` ``rod`` at the state ``x`` (n_nodes, 3), ``r``
    (n_nodes, 3, 3) (read entry by entry: numba counts references to views).

    For an element of a state symmetric about the x-z plane (nodes at y = 0, rotations about y,
    d2 = +-y, M and B in the plane) the 12 x 12 Hessian splits into in-plane and out-of-plane
    blocks; this is the latter, in the local order [y_A, theta_x_A, theta_z_A, y_B, theta_x_B,
    theta_z_B] (local entries 1, 3, 5, 7, 9, 11 of element_terms), in closed form: at such a
    state the relative rotation is psi = (0, phi, 0) in the element frame, phi = s2 dbeta.
    For a chain (``rod.chain``) the width-wise shear's term is left out: at an unstrained state
    of a chain, eliminating the y translations (which only it couples to the rotations) removes
    exactly that term from the Schur complement on the rotations.
    """
    a = rod.conn[e, 0]
    b = rod.conn[e, 1]
    frames, props = rod.frames, rod.props
    l0 = props[e, P_LENGTH]
    w = 0.5 * props[e, P_AREA] * l0
    s2 = frames[e, 1, 1]  # d2 = s2 y at both nodes
    t1x, t1z, t3x, t3z = frames[e, 0, 0], frames[e, 2, 0], frames[e, 0, 2], frames[e, 2, 2]
    a00, a02, a20, a22 = r[a, 0, 0], r[a, 0, 2], r[a, 2, 0], r[a, 2, 2]
    b00, b02, b20, b22 = r[b, 0, 0], r[b, 0, 2], r[b, 2, 0], r[b, 2, 2]
    # x and z components of the directors d3 at both nodes and d1 at B (R about y keeps y).
    a3x = a00 * t3x + a02 * t3z
    a3z = a20 * t3x + a22 * t3z
    b1x = b00 * t1x + b02 * t1z
    b1z = b20 * t1x + b22 * t1z
    b3x = b00 * t3x + b02 * t3z
    b3z = b20 * t3x + b22 * t3z
    cx = x[b, 0] - x[a, 0]
    cz = x[b, 2] - x[a, 2]
    ho[:, :] = 0.0
    _out_of_plane_stretch_and_shear(props, e, s2, cx, cz, a3x, a3z, b3x, b3z, rod.chain, ho)
    sb, cb = _relative_sine_cosine(a00, a20, b00, b02, b20, b22)
    _out_of_plane_bending(props, e, s2, sb, cb, b1x, b1z, b3x, b3z, ho)
    m0, m2 = rod.mag[e, 0], rod.mag[e, 2]
    max_, maz = a00 * m0 + a02 * m2, a20 * m0 + a22 * m2
    mbx, mbz = b00 * m0 + b02 * m2, b20 * m0 + b22 * m2
    _planar_magnetic_out_of_plane(max_, maz, mbx, mbz, field[0], field[2], w, sb, cb, ho)


@njit(cache=True, inline="always")
def _out_of_plane_stretch_and_shear(props, e, s2, cx, cz, a3x, a3z, b3x, b3z, chain, ho):
    """Add the stretch's and the shear penalty's part of :func:`element_out_of_plane_hessian`
    to ``ho`` (6, 6), for element ``e`` (``props`` (e, 7)) with d2 = ``s2`` y, the chord (cx,
    0, cz) m and the x-z components of the directors d3 at A (a3x, a3z) and B (b3x, b3z);
    ``chain`` leaves out the width-wise shear's term."""
    l0 = props[e, P_LENGTH]
    ks = props[e, P_SHEAR]
    clen = math.sqrt(cx * cx + cz * cz)
    # Stretch: the axial force's geometric stiffness across the plane, N / |c|.
    kn = props[e, P_EA] * (clen / l0 - 1.0) / clen
    ho[0, 0] += kn
    ho[3, 3] += kn
    ho[0, 3] -= kn
    ho[3, 0] -= kn
    # Width-wise shear: gamma_2 = 0 in the plane, so only k_s l0 grad grad^T, all out of plane.
    grad2 = (-s2 / l0, 0.5 * s2 * cz / l0, -0.5 * s2 * cx / l0)
    for i in range(0 if chain else 6):
        gi = grad2[i % 3] * (-1.0 if (i == 3) else 1.0)
        for j in range(6):
            gj = grad2[j % 3] * (-1.0 if (j == 3) else 1.0)
            ho[i, j] += ks * l0 * gi * gj
    # Thickness-wise shear: its second variation, k_s l0 gamma_3 d2(gamma_3).
    t = 0.5 * ks * (0.5 * (a3x + b3x) * cx + 0.5 * (a3z + b3z) * cz) / l0
    for o, dx, dz in ((1, a3x, a3z), (4, b3x, b3z)):
        dc = dx * cx + dz * cz
        ho[o, o] += t * (dx * cx - dc)
        ho[o + 1, o + 1] += t * (dz * cz - dc)
        ho[o, o + 1] += t * 0.5 * (dx * cz + dz * cx)
        ho[o + 1, o] += t * 0.5 * (dx * cz + dz * cx)
        for row, sign in ((0, 1.0), (3, -1.0)):
            ho[row, o] += sign * t * dz
            ho[o, row] += sign * t * dz
            ho[row, o + 1] -= sign * t * dx
            ho[o + 1, row] -= sign * t * dx


@njit(cache=True, inline="always")
def _out_of_plane_bending(props, e, s2, sb, cb, b1x, b1z, b3x, b3z, ho):
    """Add the bending and twist part of :func:`element_out_of_plane_hessian` to ``ho`` (6,
    6), for element ``e`` (``props`` (e, 7)) with d2 = ``s2`` y, the relative rotation's sine
    and cosine ``sb``, ``cb`` and the x-z components of the directors d1 (b1x, b1z) and d3
    (b3x, b3z) at B.

    With Jr^-1(psi) = [[q, 0, phi/2], [0, 1, 0], [-phi/2, 0, q]], q = 1 - c phi^2, and mu =
    (0, m, 0), the Hessian of _bending_hessian on the local axes d1 and d3 is [[h11, h13],
    [h13, h33]]; K_s = D_B H D_B^T on the rotations about x and z.
    """
    l0 = props[e, P_LENGTH]
    dbeta = math.atan2(sb, cb)
    phi = s2 * dbeta
    cc, _ = jr_inv_coefficients(abs(phi))
    q = 1.0 - cc * phi * phi
    c_twist = props[e, P_GJ] / l0
    c_thick = props[e, P_EI3] / l0
    m = props[e, P_EI2] * phi / l0
    spin = (q * cc - 0.25) * phi * m
    h11 = q * q * c_twist + 0.25 * phi * phi * c_thick + spin
    h33 = 0.25 * phi * phi * c_twist + q * q * c_thick + spin
    h13 = 0.5 * q * phi * (c_twist - c_thick)
    d1 = (b1x, b1z)
    d3 = (b3x, b3z)
    for p in range(2):
        for r_ in range(2):
            kpq = d1[p] * (h11 * d1[r_] + h13 * d3[r_]) + d3[p] * (h13 * d1[r_] + h33 * d3[r_])
            ho[1 + p, 1 + r_] += kpq
            ho[4 + p, 4 + r_] += kpq
            ho[1 + p, 4 + r_] -= kpq
            ho[4 + p, 1 + r_] -= kpq
    m_y = s2 * m  # the y component of the moment D_B Jr^-T mu
    ho[1, 5] += 0.5 * m_y
    ho[5, 1] += 0.5 * m_y
    ho[2, 4] -= 0.5 * m_y
    ho[4, 2] -= 0.5 * m_y


@njit(cache=True, inline="always")
def _planar_magnetic_out_of_plane(max_, maz, mbx, mbz, bx, bz, w, sb, cb, ho):
    """Add the out-of-plane rotation block of the magnetic potential's Hessian (trapezoid and
    end correction, :func:`magnetic_terms`) at a planar state to ``ho`` (6, 6), entries
    1, 2 (theta_x, theta_z at A) and 4, 5 (at B). m_A = (max_, maz), m_B = (mbx, mbz) the
    current magnetizations (A/m), (bx, bz) the field (T); ``sb``, ``cb``: sin, cos of dbeta."""
    c = w / 6.0
    # (u x B)_y = cr . u with cr = (-B_z, B_x); tau_y = ((m_B - m_A) x B)_y.
    tau_y = (mbz - maz) * bx - (mbx - max_) * bz
    cr_a = maz * bx - max_ * bz
    cr_b = mbz * bx - mbx * bz
    idx = (1, 2, 4, 5)
    mx = (max_, mbx)
    mz = (maz, mbz)
    crs = (cr_a, cr_b)
    for side in range(2):
        o = 1 + 3 * side
        sign = -1.0 if side == 0 else 1.0
        m_x = mx[side]
        m_z = mz[side]
        mb_ = m_x * bx + m_z * bz
        # Trapezoid: w [(m . B) I - sym(m B^T)]; correction, k0 . tau2 and k(P2)_y tau_y:
        # sign c sin(dbeta) [sym(m cr^T) - (cr . m) I] - c tau_y sin(dbeta) / 2 I.
        diag_ = w * mb_ - sign * c * sb * crs[side] - 0.5 * c * tau_y * sb
        ho[o, o] += diag_ - w * m_x * bx + sign * c * sb * (-m_x * bz)
        ho[o + 1, o + 1] += diag_ - w * m_z * bz + sign * c * sb * (m_z * bx)
        off = -0.5 * w * (m_x * bz + m_z * bx) + sign * c * sb * 0.5 * (m_x * bx - m_z * bz)
        ho[o, o + 1] += off
        ho[o + 1, o] += off
    # k(P2)_y cross terms: H_ab = c tau_y / 2 [[0, -1], [1, 0]] on (x, z).
    ho[1, 5] -= 0.5 * c * tau_y
    ho[2, 4] += 0.5 * c * tau_y
    ho[5, 1] -= 0.5 * c * tau_y
    ho[4, 2] += 0.5 * c * tau_y
    # k1 . tau1 = (u . v)(p . v) on v = (a_x, a_z, b_x, b_z): tau1 = (p . v) e_B with
    # e_B = (B_z, -B_x), and k1 . e_B = u . v, u_B = (tr P - P^T) e_B / 2,
    # u_A = -(tr P - P) e_B / 2.
    tr = 1.0 + 2.0 * cb
    ebx = bz
    ebz = -bx
    # P on (x, z) is [[cb, sb], [-sb, cb]].
    u = (
        -0.5 * ((tr - cb) * ebx - sb * ebz),
        -0.5 * (sb * ebx + (tr - cb) * ebz),
        0.5 * ((tr - cb) * ebx + sb * ebz),
        0.5 * (-sb * ebx + (tr - cb) * ebz),
    )
    p = (maz, -max_, -mbz, mbx)
    for i in range(4):
        for j in range(4):
            ho[idx[i], idx[j]] += c * (u[i] * p[j] + p[i] * u[j])


@njit_uncounted()
def assemble_out_of_plane(x, r, rod_out, field, band, ho, zero6, grad):
    """The tangent's out-of-plane block at a planar state into ``band`` (n_out, bw + 1).

    ``rod_out`` is the design's :data:`Rod` whose ``dof`` numbers only the out-of-plane
    components (layout.OUT_OF_PLANE_COMPONENTS), or for a chain (``rod_out.chain``) only the
    rotations (layout.CHAIN_OUT_OF_PLANE_COMPONENTS: the block's Schur complement on them,
    positive definite exactly where the block is); ``ho`` (6, 6), ``zero6`` (6,) zeros and
    ``grad`` (n_out,) are scratch (the block's gradient, zero at a planar state, is added into
    ``grad``, so that one scatter serves every assembly).
    """
    band[:, :] = 0.0
    conn = rod_out.conn
    for e in range(conn.shape[0]):
        a = conn[e, 0]
        b = conn[e, 1]
        element_out_of_plane_hessian(x, r, rod_out, e, field, ho)
        eq = _equations3(a, b, rod_out.dof, OUT_OF_PLANE_COMPONENTS)
        _scatter(eq, HESSIAN, zero6, ho, grad, band)


@njit(cache=True, inline="always")
def _local_dot(lam, a, b, dof, planar, ge):
    """Sum over an element's local entries p (6 planar, 12 in 3-D) of lam[global p] * ge[p]."""
    if planar:
        return _dot_at(lam, _equations3(a, b, dof, PLANAR_COMPONENTS), ge)
    return _dot_at(lam, _equations6(a, b, dof), ge)


@njit(cache=True, inline="always")
def _dot_at(lam, eq, ge):
    """Sum over p of lam[eq[p]] * ge[p], skipping held entries (eq[p] < 0)."""
    s = 0.0
    for p in range(len(eq)):
        if eq[p] >= 0:
            s += lam[eq[p]] * ge[p]
    return s


@njit(cache=True, nogil=True)
def design_sensitivities(x, r, rod, field, lam, out_mag, out_field, out_stiffness, ws):
    """Add lam . dg/dp at one state for every design input p (the adjoint's contractions).

    ``x`` (n_nodes, 3) m, ``r`` (n_nodes, 3, 3), ``rod`` a :data:`Rod`, ``field`` (3,) T,
    ``lam`` (n,) the adjoint vector in the rod's DOF numbering. Adds to ``out_mag`` (e, 3)
    lam . dg/dM_e (the gradient g is bilinear in M and B, so unit M and B give these exactly),
    to ``out_field`` (3,) lam . dg/dB, and to ``out_stiffness`` (e,) lam . g_e^elastic, element
    e's elastic gradient, which is proportional to its stiffnesses and hence to its shear
    modulus G_e (the caller divides by G_e for d/dG_e).
    """
    conn, dof = rod.conn, rod.dof
    ge, he, s3, v3, g12, sm, vm = ws
    unit = np.zeros(3)
    no_mag = np.zeros(3)
    planar = rod.planar
    for e in range(conn.shape[0]):
        a = conn[e, 0]
        b = conn[e, 1]
        for j in range(3):
            unit[:] = 0.0
            unit[j] = 1.0
            element_magnetic_gradient(r, rod, e, unit, field, ge, ws)
            out_mag[e, j] += _local_dot(lam, a, b, dof, planar, ge)
            element_magnetic_gradient(r, rod, e, rod.mag[e], unit, ge, ws)
            out_field[j] += _local_dot(lam, a, b, dof, planar, ge)
        if planar:
            element_terms_planar(
                x[a], x[b], r[a], r[b], rod.frames[e], rod.props[e], no_mag, field, GRADIENT, ge, he
            )
        else:
            element_terms(
                x[a], x[b], r[a], r[b], rod.frames[e], rod.props[e], no_mag, field, GRADIENT,
                ge, he, s3, v3, g12, sm, vm,
            )  # fmt: skip
        out_stiffness[e] += _local_dot(lam, a, b, dof, planar, ge)
