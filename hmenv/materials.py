"""Material laws: isotropic moduli and the graded hard-magnetic elastomer of paper Eq. 15."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

#: Magnetization of the pure magnetic particles, A/m (paper Eq. 15, Sec. 4.1.1).
PARTICLE_MAGNETIZATION = 513e3
#: Shear modulus of the particle-free matrix, Pa (paper Eq. 15, Sec. 4.1.1).
MATRIX_SHEAR_MODULUS = 137e3
#: Shear modulus of the paper's fixed-material cases (its beam, Sec. 4), Pa.
DEFAULT_SHEAR_MODULUS = 303e3
#: Poisson's ratio of an incompressible elastomer (E = 3 G).
DEFAULT_POISSON_RATIO = 0.5


def young_modulus(
    shear_modulus: npt.ArrayLike, poisson_ratio: npt.ArrayLike = DEFAULT_POISSON_RATIO
) -> np.ndarray:
    """E = 2 (1 + nu) G, in Pa (same shape as the inputs)."""
    return 2.0 * (1.0 + np.asarray(poisson_ratio, float)) * np.asarray(shear_modulus, float)


def graded_shear_modulus(
    magnetization_magnitude: npt.ArrayLike,
    matrix_shear_modulus: float = MATRIX_SHEAR_MODULUS,
    particle_magnetization: float = PARTICLE_MAGNETIZATION,
) -> np.ndarray:
    """Shear modulus of a particle-filled elastomer, paper Eq. 15, in Pa.

    ``phi = |M| / Mp`` is the particle volume fraction and
    ``G = G0 exp(2.5 phi / (1 - 3.5 phi))``. ``magnetization_magnitude`` is |M| in A/m,
    any shape; ``phi`` must stay below 1/3.5.
    """
    m = np.abs(np.asarray(magnetization_magnitude, float))
    phi = m / particle_magnetization
    if np.any(phi >= 1.0 / 3.5):
        raise ValueError(
            "magnetization_magnitude: particle fraction |M|/Mp must stay below 1/3.5 "
            f"(|M| < {particle_magnetization / 3.5:.0f} A/m)"
        )
    return matrix_shear_modulus * np.exp(2.5 * phi / (1.0 - 3.5 * phi))


def graded_shear_modulus_slope(
    magnetization_magnitude: npt.ArrayLike,
    particle_magnetization: float = PARTICLE_MAGNETIZATION,
) -> np.ndarray:
    """dG/d|M| of Eq. 15, in Pa / (A/m): ``G 2.5 / (1 - 3.5 phi)^2 / Mp``, any shape."""
    phi = np.abs(np.asarray(magnetization_magnitude, float)) / particle_magnetization
    g = graded_shear_modulus(magnetization_magnitude, particle_magnetization=particle_magnetization)
    return g * 2.5 / (1.0 - 3.5 * phi) ** 2 / particle_magnetization


def particle_fraction(magnetization_magnitude, particle_magnetization=PARTICLE_MAGNETIZATION):
    """Particle volume fraction ``phi = |M| / Mp`` (paper Sec. 4.1.1), same shape as the input.

    ``magnetization_magnitude``: |M| in A/m (its absolute value is used).
    """
    return np.abs(np.asarray(magnetization_magnitude, float)) / particle_magnetization


def graded_particle_fraction(shear_modulus, matrix_shear_modulus=MATRIX_SHEAR_MODULUS):
    """Inverse of Eq. 15: the particle fraction phi whose graded shear modulus is ``shear_modulus``.

    With ``y = ln(G / G0)``, ``phi = y / (2.5 + 3.5 y)``; ``shear_modulus`` in Pa, any shape,
    at least G0 (phi >= 0). ``graded_shear_modulus(particle_magnetization * phi)`` gives G back.
    """
    g = np.asarray(shear_modulus, float)
    if not np.all(np.isfinite(g)) or np.any(g < matrix_shear_modulus):
        raise ValueError(
            f"shear_modulus: expected finite values >= G0 = {matrix_shear_modulus:g} Pa for Eq. 15"
        )
    y = np.log(g / matrix_shear_modulus)
    return y / (2.5 + 3.5 * y)
