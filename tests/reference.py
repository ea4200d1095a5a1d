"""Independent references for the forward model. Nothing here calls hmenv's physics.

* The closed-form elastica of a rod with uniform axial magnetization (docs/model.md,
  "Reference solutions").
* A planar shooting solver of the exact rod ODE (docs/model.md, "The rod model"):
  ``EI theta'' + A |M| (cos(theta + theta_M) Bz - sin(theta + theta_M) Bx) = 0``,
  theta(0) = 0, theta'(L) = 0, with the field ramped by continuation.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, root_scalar
from scipy.special import ellipk, ellipkinc


def elastica_tip_angle(q, phi):
    """Tip angle theta_L (rad) of the magnetic elastica, ``sqrt(q) = K(k) - F(u1, k)`` with
    ``k = cos((phi - theta_L) / 2)`` and ``sin u1 = cos(phi / 2) / k`` (0 < theta_L < phi)."""

    def residual(theta_l):
        k = np.cos((phi - theta_l) / 2.0)
        u1 = np.arcsin(np.clip(np.cos(phi / 2.0) / k, -1.0, 1.0))
        return ellipk(k * k) - ellipkinc(u1, k * k) - np.sqrt(q)

    return brentq(residual, 1e-12, phi - 1e-9)


def elastica_tip(q, phi):
    """Tip angle (rad) and tip position (x_L/L, z_L/L) of the elastica, by quadrature of the
    first integral ``theta'^2 = (2 q / L^2) (cos(phi - theta_L) - cos(phi - theta))``."""
    theta_l = elastica_tip_angle(q, phi)
    # s(theta) = int dtheta / theta'; substitute theta = theta_l (1 - t^2) to remove the
    # inverse-square-root singularity at the free end.
    t = np.linspace(0.0, 1.0, 200001)[1:]
    theta = theta_l * (1.0 - t**2)
    dtheta_dt = 2.0 * theta_l * t
    rate = np.sqrt(2.0 * q * (np.cos(phi - theta_l) - np.cos(phi - theta)))
    ds = dtheta_dt / rate  # ds/dt, in units of L
    x = np.trapezoid(np.cos(theta) * ds, t)
    z = np.trapezoid(np.sin(theta) * ds, t)
    return theta_l, x, z


def planar_shape(length, ei, area, mag_magnitude, mag_angle, field, s_out, ramp_steps=12):
    """Planar equilibrium reached by ramping the field from zero, by shooting on theta'(0).

    ``mag_magnitude`` (A/m) and ``mag_angle`` (rad) are per equal segment; ``field`` = (Bx, Bz)
    in T. Returns positions (len(s_out), 2) [x, z] in m at the arc lengths ``s_out``.
    """
    n_seg = len(mag_magnitude)

    def rhs(s, y, bx, bz):
        seg = min(int(s / length * n_seg), n_seg - 1)
        phi = y[0] + mag_angle[seg]
        couple = area * mag_magnitude[seg] * (np.cos(phi) * bz - np.sin(phi) * bx)
        return [y[1], -couple / ei, np.cos(y[0]), np.sin(y[0])]

    edges = np.linspace(0.0, length, n_seg + 1)

    def shoot(kappa0, bx, bz, dense=False):
        y = [0.0, kappa0, 0.0, 0.0]
        pieces = []
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            sol = solve_ivp(
                rhs,
                (a, b),
                y,
                args=(bx, bz),
                rtol=1e-10,
                atol=1e-13,
                method="DOP853",
                dense_output=dense,
            )
            y = sol.y[:, -1]
            pieces.append(sol)
        return pieces if dense else y[1]

    kappa = 0.0
    for lam in np.linspace(0.0, 1.0, ramp_steps + 1)[1:]:
        bx, bz = lam * field[0], lam * field[1]
        kappa = root_scalar(
            shoot,
            args=(bx, bz),
            x0=kappa,
            x1=kappa + 1e-3 / length,
            method="secant",
            xtol=1e-12,
            rtol=1e-12,
        ).root
    pieces = shoot(kappa, field[0], field[1], dense=True)
    out = np.empty((len(s_out), 2))
    for i, s in enumerate(s_out):
        y = pieces[min(int(s / length * n_seg), n_seg - 1)].sol(s)
        out[i] = y[2], y[3]
    return out
