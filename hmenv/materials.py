"""Material laws: isotropic moduli and the graded hard-magnetic elastomer of paper Eq. 15."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from . import paper

#: Magnetization of the pure magnetic particles, A/m (:data:`hmenv.paper.PARTICLE_MAGNETIZATION`).
PARTICLE_MAGNETIZATION = paper.PARTICLE_MAGNETIZATION
#: Shear modulus of the particle-free matrix, Pa (:data:`hmenv.paper.MATRIX_SHEAR_MODULUS`).
MATRIX_SHEAR_MODULUS = paper.MATRIX_SHEAR_MODULUS
#: Shear modulus of the paper's fixed-material cases, Pa (:data:`hmenv.paper.SHEAR_MODULUS`).
DEFAULT_SHEAR_MODULUS = paper.SHEAR_MODULUS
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
