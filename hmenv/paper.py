"""The paper's data, in one place: its beam, its published designs and errors, and the
(|M|, θᴹ) → M conversion of its hybrid tables.

*Programmable inverse design framework for morphing hard-magnetic soft materials*: the beam of
Sec. 4 (all cases; its shear modulus and the constants of Eq. 15 are in :mod:`hmenv.materials`),
the optimisers' budget (Appendix B), and the best designs of Tables 3 and 4 with the errors the
paper reports. The ``independent_error`` of a published design is its Eq. 17 error from a
planar shooting solver of the exact rod equations, written apart from hmenv (docs/model.md,
"The paper's cases"). hmenv's refined meshes converge to it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from .design import Design
from .materials import DEFAULT_SHEAR_MODULUS
from .structure import Beam

#: Beam length L, m (every case).
LENGTH = 17.5e-3
#: Beam width (along y) and thickness (along z), m (Tables 1-4).
WIDTH = 0.875e-3
THICKNESS = 0.875e-3
#: The gripper fingers' width and thickness, m (Table 5 halves both).
GRIPPER_WIDTH = WIDTH / 2
GRIPPER_THICKNESS = THICKNESS / 2
#: The network walls' width, m (Table 6; their thickness is :data:`THICKNESS`).
NETWORK_WIDTH = 10 * WIDTH
#: Elements of the beam and magnetization segments (of N_ELEMENTS // SEGMENTS elements each).
N_ELEMENTS = 20
SEGMENTS = 10
#: Shear modulus of the fixed-material cases, Pa (:data:`hmenv.materials.DEFAULT_SHEAR_MODULUS`).
SHEAR_MODULUS = DEFAULT_SHEAR_MODULUS
#: Forward solves per optimisation run (GA 100 x 50, PSO 100 x 50, SA 5000).
BUDGET = 5000

#: The best error (fraction: 0.0352 = 3.52 %) the paper reports for each of its cases.
BEST_ERRORS = {
    "table1": 0.0017,
    "table2": 0.0034,
    "table3": 0.0040,
    "swimmer-parabola": 0.0352,
    "swimmer-sine": 0.0285,
    "gripper-sine": 0.0617,
    "gripper-quarter": 0.0174,
    "network-1": 0.0095,
    "network-2": 0.0100,
    "network-3": 0.0110,
    "network-4": 0.0112,
}

#: The error (fraction) of each of the paper's optimisers on Tables 1-4.
ALGORITHM_ERRORS = {
    "table1": {"ga": 0.0066, "pso": 0.0017, "sa": 0.0040},
    "table2": {"ga": 0.0075, "pso": 0.0034, "sa": 0.0071},
    "table3": {"ga": 0.0180, "pso": 0.0040, "sa": 0.0178},
    "swimmer-parabola": {"ga": 0.0414, "pso": 0.0352, "sa": 0.0425},
    "swimmer-sine": {"ga": 0.0285, "pso": 0.0369, "sa": 0.0369},
}


def hybrid_magnetization(
    magnitude_ka_m: npt.ArrayLike, angle_deg: npt.ArrayLike, n_elements: int = N_ELEMENTS
) -> np.ndarray:
    """(n_elements, 3) A/m from per-segment |M| (kA/m) and θᴹ (degrees from +x towards +z).

    ``M = |M| (cos θᴹ, 0, sin θᴹ)`` per segment (Eq. 16), repeated over the segment's
    ``n_elements // n_segments`` elements; ``n_elements`` must be a multiple of the segments.
    """
    mag = np.asarray(magnitude_ka_m, float) * 1e3
    theta = np.radians(np.asarray(angle_deg, float))
    if mag.ndim != 1 or mag.shape != theta.shape or mag.size == 0:
        raise ValueError(
            f"angle_deg: expected one angle per segment magnitude, got shapes {mag.shape} "
            f"and {theta.shape}"
        )
    if isinstance(n_elements, bool) or not isinstance(n_elements, int | np.integer):
        raise ValueError(f"n_elements: expected an int, got {n_elements!r}")
    if n_elements < mag.size or n_elements % mag.size:
        raise ValueError(
            f"n_elements: expected a positive multiple of the {mag.size} segments, got {n_elements}"
        )
    segment = np.stack([mag * np.cos(theta), np.zeros_like(mag), mag * np.sin(theta)], axis=1)
    return np.repeat(segment, n_elements // mag.size, axis=0)


def beam(
    n_elements: int = N_ELEMENTS,
    *,
    width: float = WIDTH,
    thickness: float = THICKNESS,
    **kwargs: Any,
) -> Beam:
    """The paper's cantilever (L and G above) on ``n_elements``, of section ``width`` x
    ``thickness`` m (default Tables 1-4's; Table 5's is :data:`GRIPPER_WIDTH` x
    :data:`GRIPPER_THICKNESS`, Table 6's :data:`NETWORK_WIDTH` x :data:`THICKNESS`);
    ``kwargs`` go to :meth:`hmenv.Beam.cantilever` (e.g. ``torsion="polar"``)."""
    return Beam.cantilever(
        length=LENGTH, width=width, thickness=thickness, n_elements=n_elements,
        shear_modulus=SHEAR_MODULUS, **kwargs,
    )  # fmt: skip


@dataclass(frozen=True)
class PublishedDesign:
    """A design printed in the paper: per-segment |M| (kA/m), θᴹ (deg) and the fields (T).

    ``task``: the registered task it solves; ``published_error``: the paper's error for it;
    ``independent_error``: its error from the independent exact solver (fractions).
    """

    task: str
    magnitudes_ka_m: tuple[float, ...]
    angles_deg: tuple[float, ...]
    fields: tuple[tuple[float, float, float], ...]
    published_error: float
    independent_error: float

    def design(self, n_elements: int = N_ELEMENTS) -> Design:
        """The design on ``n_elements`` (a multiple of the segments)."""
        mag = hybrid_magnetization(self.magnitudes_ka_m, self.angles_deg, n_elements)
        return Design(mag, np.array(self.fields, float))


#: The best designs of Tables 3 (semicircle, B = 30 mT along +x) and 4 (swimmer tentacle).
PUBLISHED_DESIGNS = {
    "table3-ga": PublishedDesign(
        "table3",
        (38, 76, 0, 76, 38, 76, 76, 114, 114, 114),
        (198.3, 158.8, 0, 16.6, 224.5, 240.5, 194.3, 226.3, 168.3, 161.8),
        ((0.03, 0, 0),), 0.0180, 0.0178,
    ),
    "table3-pso": PublishedDesign(
        "table3",
        (114, 76, 114, 76, 114, 114, 76, 114, 114, 114),
        (148.5, 225.5, 0.5, 224.0, 331.9, 215.4, 282.0, 225.3, 135.0, 100.0),
        ((0.03, 0, 0),), 0.0040, 0.0037,
    ),
    "parabola-pso": PublishedDesign(
        "swimmer-parabola",
        (114, 114, 114, 114, 0, 0, 0, 0, 0, 114),
        (0, 0, 105.3, 39.7, 0, 0, 0, 0, 0, 359.5),
        ((0, 0, 23.4e-3), (0, 0, -25.8e-3)), 0.0352, 0.0360,
    ),
    "parabola-ga": PublishedDesign(
        "swimmer-parabola",
        (114, 0, 114, 114, 38, 0, 76, 76, 38, 114),
        (312.1, 217.0, 27.3, 72.2, 33.6, 0, 248.4, 27.5, 276.3, 17.2),
        ((0, 0, 15.8e-3), (0, 0, -29.5e-3)), 0.0414, 0.0420,
    ),
    "sine-ga": PublishedDesign(
        "swimmer-sine",
        (76, 0, 114, 114, 114, 76, 0, 38, 76, 76),
        (55.4, 0, 63.5, 32.2, 36.2, 310.4, 0, 34.4, 242.2, 146.7),
        ((0, 0, 20.8e-3), (0, 0, -24.3e-3)), 0.0285, 0.0292,
    ),
    "sine-pso": PublishedDesign(
        "swimmer-sine",
        (114, 114, 0, 0, 38, 114, 114, 0, 0, 76),
        (15.3, 14.8, 0, 0, 12.4, 353.7, 104.6, 0, 0, 236.0),
        ((0, 0, 23.4e-3), (0, 0, -29.9e-3)), 0.0369, 0.0370,
    ),
}  # fmt: skip


def published_design(name: str, n_elements: int = N_ELEMENTS) -> Design:
    """The published design ``name`` (a key of :data:`PUBLISHED_DESIGNS`) as a Design."""
    if name not in PUBLISHED_DESIGNS:
        raise ValueError(
            f"name: unknown published design {name!r}; known: {list(PUBLISHED_DESIGNS)}"
        )
    return PUBLISHED_DESIGNS[name].design(n_elements)
