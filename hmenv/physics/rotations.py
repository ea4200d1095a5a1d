"""numba kernels for SO(3): exponential and logarithm maps and the right Jacobian's inverse.

Rotation vectors are length-3 float64 arrays (rad); rotations are (3, 3) arrays. Every kernel
writes into a caller-owned output array and allocates nothing, so it can sit in a hot loop.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .arrays import njit_uncounted

_SMALL = 0.05  # below this angle (rad) series expansions replace the closed forms


@njit_uncounted()
def exp_into(v, out):
    """out = exp([v]x) (Rodrigues' formula)."""
    exp_components_into(v[0], v[1], v[2], out)


@njit(cache=True, inline="always")
def exp_coefficients(th2):
    """(a, b) of Rodrigues' formula exp([v]x) = I + a [v]x + b [v]x^2 for |v|^2 = ``th2``:
    a = sin(th) / th, b = (1 - cos(th)) / th^2 (series near zero)."""
    th = math.sqrt(th2)
    if th < _SMALL:
        return 1.0 - th2 / 6.0 + th2 * th2 / 120.0, 0.5 - th2 / 24.0 + th2 * th2 / 720.0
    return math.sin(th) / th, (1.0 - math.cos(th)) / th2


@njit_uncounted()
def exp_components_into(x, y, z, out):
    """out = exp([v]x) for v = (x, y, z), taken as scalars so that callers allocate nothing."""
    a, b = exp_coefficients(x * x + y * y + z * z)
    out[0, 0] = 1.0 - b * (y * y + z * z)
    out[1, 1] = 1.0 - b * (x * x + z * z)
    out[2, 2] = 1.0 - b * (x * x + y * y)
    out[0, 1] = -a * z + b * x * y
    out[1, 0] = a * z + b * x * y
    out[0, 2] = a * y + b * x * z
    out[2, 0] = -a * y + b * x * z
    out[1, 2] = -a * x + b * y * z
    out[2, 1] = a * x + b * y * z


@njit_uncounted()
def log_into(r, out):
    """out = log(R) as a rotation vector, angle in [0, pi]; robust near 0 and near pi."""
    # Quaternion by Shepperd's method, then psi = 2 atan2(|q_v|, q_w) q_v / |q_v|.
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr >= r[0, 0] and tr >= r[1, 1] and tr >= r[2, 2]:
        w = 0.5 * math.sqrt(max(1.0 + tr, 0.0))
        f = 0.25 / w
        qx = (r[2, 1] - r[1, 2]) * f
        qy = (r[0, 2] - r[2, 0]) * f
        qz = (r[1, 0] - r[0, 1]) * f
    elif r[0, 0] >= r[1, 1] and r[0, 0] >= r[2, 2]:
        qx = 0.5 * math.sqrt(max(1.0 + 2.0 * r[0, 0] - tr, 0.0))
        f = 0.25 / qx
        w = (r[2, 1] - r[1, 2]) * f
        qy = (r[0, 1] + r[1, 0]) * f
        qz = (r[0, 2] + r[2, 0]) * f
    elif r[1, 1] >= r[2, 2]:
        qy = 0.5 * math.sqrt(max(1.0 + 2.0 * r[1, 1] - tr, 0.0))
        f = 0.25 / qy
        w = (r[0, 2] - r[2, 0]) * f
        qx = (r[0, 1] + r[1, 0]) * f
        qz = (r[1, 2] + r[2, 1]) * f
    else:
        qz = 0.5 * math.sqrt(max(1.0 + 2.0 * r[2, 2] - tr, 0.0))
        f = 0.25 / qz
        w = (r[1, 0] - r[0, 1]) * f
        qx = (r[0, 2] + r[2, 0]) * f
        qy = (r[1, 2] + r[2, 1]) * f
    if w < 0.0:
        w, qx, qy, qz = -w, -qx, -qy, -qz
    s = math.sqrt(qx * qx + qy * qy + qz * qz)
    if s < 1e-12:
        k = 2.0 / w  # angle ~ 2 s / w
    else:
        k = 2.0 * math.atan2(s, w) / s
    out[0] = k * qx
    out[1] = k * qy
    out[2] = k * qz


@njit_uncounted()
def jr_inv_coefficients(phi):
    """(c, c'/phi) of the right-Jacobian inverse ``Jr^-1(psi) = I + [psi]/2 + c [psi]^2``.

    ``c(phi) = 1/phi^2 - (1 + cos phi) / (2 phi sin phi)``, phi = |psi|; c' = dc/dphi.
    """
    if phi < _SMALL:
        p2 = phi * phi
        return 1.0 / 12.0 + p2 / 720.0 + p2 * p2 / 30240.0, 1.0 / 360.0 + p2 / 7560.0
    half = 0.5 * phi
    cot = math.cos(half) / math.sin(half)
    csc2 = 1.0 / (math.sin(half) ** 2)
    c = 1.0 / (phi * phi) - cot / (2.0 * phi)
    dc = -2.0 / phi**3 + (phi * csc2 + 2.0 * cot) / (4.0 * phi * phi)
    return c, dc / phi


@njit_uncounted()
def jr_inv_into(psi, out):
    """out = Jr^-1(psi), the inverse right Jacobian of SO(3)."""
    phi = math.sqrt(psi[0] ** 2 + psi[1] ** 2 + psi[2] ** 2)
    c, _ = jr_inv_coefficients(phi)
    pp = psi[0] ** 2 + psi[1] ** 2 + psi[2] ** 2
    for i in range(3):
        for j in range(3):
            out[i, j] = c * (psi[i] * psi[j] - (pp if i == j else 0.0))
        out[i, i] += 1.0
    out[0, 1] -= 0.5 * psi[2]
    out[0, 2] += 0.5 * psi[1]
    out[1, 0] += 0.5 * psi[2]
    out[1, 2] -= 0.5 * psi[0]
    out[2, 0] -= 0.5 * psi[1]
    out[2, 1] += 0.5 * psi[0]


def exp_map(v) -> np.ndarray:
    """Python convenience: (3, 3) rotation exp([v]x)."""
    out = np.empty((3, 3))
    exp_into(np.ascontiguousarray(v, dtype=float), out)
    return out


def log_map(r) -> np.ndarray:
    """Python convenience: rotation vector (3,) of a rotation matrix."""
    out = np.empty(3)
    log_into(np.ascontiguousarray(r, dtype=float), out)
    return out
