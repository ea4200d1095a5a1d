"""Shared fixtures: the paper's beam and its published designs (SPEC sections 3 and 4)."""

from __future__ import annotations

import numpy as np
import pytest

import hmenv

LENGTH = 17.5e-3
SIDE = 0.875e-3
SHEAR_MODULUS = 303e3


def paper_beam(n_elements=20, **kwargs):
    return hmenv.Beam.cantilever(
        length=LENGTH, width=SIDE, thickness=SIDE, n_elements=n_elements,
        shear_modulus=SHEAR_MODULUS, **kwargs,
    )  # fmt: skip


def hybrid_magnetization(magnitude_ka_m, angle_deg, n_elements=20):
    """(n_elements, 3) A/m from per-segment |M| (kA/m) and theta_M (degrees from +x to +z)."""
    mag = np.asarray(magnitude_ka_m, float) * 1e3
    th = np.radians(angle_deg)
    per_segment = np.stack([mag * np.cos(th), 0.0 * mag, mag * np.sin(th)], axis=1)
    return np.repeat(per_segment, n_elements // len(mag), axis=0)


def semicircle(n_elements=20):
    r = 17.5 / np.pi
    return hmenv.targets.parametric(
        lambda t: (r * np.sin(t), r * (1 - np.cos(t))), np.pi, LENGTH, n_elements
    )


def graph(func, n_elements=20):
    return hmenv.targets.explicit(func, LENGTH, n_elements)


def _parabolas():
    return [graph(lambda x: 0.05 * x**2), graph(lambda x: -0.2 * x**2)]


def _sines():
    return [
        graph(lambda x: 3 * (1 - np.cos(0.06 * np.pi * x))),
        graph(lambda x: -6 * (1 - np.cos(0.07 * np.pi * x))),
    ]


# name: (|M| kA/m, theta_M deg, fields T (n_steps, 3), targets factory, published %, SPEC-4 %)
PUBLISHED = {
    "table3-ga": (
        [38, 76, 0, 76, 38, 76, 76, 114, 114, 114],
        [198.3, 158.8, 0, 16.6, 224.5, 240.5, 194.3, 226.3, 168.3, 161.8],
        [[0.03, 0, 0]], lambda: [semicircle()], 1.80, 1.78,
    ),
    "table3-pso": (
        [114, 76, 114, 76, 114, 114, 76, 114, 114, 114],
        [148.5, 225.5, 0.5, 224.0, 331.9, 215.4, 282.0, 225.3, 135.0, 100.0],
        [[0.03, 0, 0]], lambda: [semicircle()], 0.40, 0.37,
    ),
    "parabola-pso": (
        [114, 114, 114, 114, 0, 0, 0, 0, 0, 114],
        [0, 0, 105.3, 39.7, 0, 0, 0, 0, 0, 359.5],
        [[0, 0, 23.4e-3], [0, 0, -25.8e-3]], _parabolas, 3.52, 3.60,
    ),
    "parabola-ga": (
        [114, 0, 114, 114, 38, 0, 76, 76, 38, 114],
        [312.1, 217.0, 27.3, 72.2, 33.6, 0, 248.4, 27.5, 276.3, 17.2],
        [[0, 0, 15.8e-3], [0, 0, -29.5e-3]], _parabolas, 4.14, 4.20,
    ),
    "sine-ga": (
        [76, 0, 114, 114, 114, 76, 0, 38, 76, 76],
        [55.4, 0, 63.5, 32.2, 36.2, 310.4, 0, 34.4, 242.2, 146.7],
        [[0, 0, 20.8e-3], [0, 0, -24.3e-3]], _sines, 2.85, 2.92,
    ),
    "sine-pso": (
        [114, 114, 0, 0, 38, 114, 114, 0, 0, 76],
        [15.3, 14.8, 0, 0, 12.4, 353.7, 104.6, 0, 0, 236.0],
        [[0, 0, 23.4e-3], [0, 0, -29.9e-3]], _sines, 3.69, 3.70,
    ),
}  # fmt: skip


@pytest.fixture(scope="session")
def beam():
    return paper_beam()


def published_design(name, n_elements=20):
    """The published design ``name`` of :data:`PUBLISHED` as a Design on ``n_elements``."""
    mag, angle, fields, *_ = PUBLISHED[name]
    return hmenv.Design(hybrid_magnetization(mag, angle, n_elements), fields)
