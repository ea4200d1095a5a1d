"""Bonded segments: each segment cut from a straight strip magnetised on its own along its
designed direction, the segments then bonded end to end (``Fabrication(process="bonded")``).

The beam is made as designed; the cost is in the steps. Segments whose magnetizations agree
(to :data:`STRIP_TOLERANCE` of the design's largest |M|) are cut from one strip, magnetised in
one step; an unmagnetised segment needs none. Each of the n_segments - 1 joints is one bonding
step.

A strip is magnetised straight, in a fixture whose field B_mag points at ``field_angle`` (x-z
plane, from +x towards +z): a strip whose M points at θᴹ in its own frame (d1 along it, d3 =
d1 x d2) lies with its axis at the tangent ``field_angle - θᴹ``, as a template's straight part
does (:func:`hmenv.makeable.template_turns`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..makeable import DEFAULT_FIELD, local_directions, template_turns
from ..validation import bounded, reduced_angle
from .segments import SegmentTable

#: Relative to the design's largest |M|: segments whose M differ by no more share a strip.
STRIP_TOLERANCE = 1e-9


@dataclass(frozen=True, eq=False)
class Bonding:
    """The strips and steps of a bonded beam (SI units, angles in rad).

    Attributes:
        strip: (n_segments,) int, the strip (and magnetising step, 0-based) each segment is cut
            from; -1 for an unmagnetised segment.
        magnitude: (n_strips,) |M| of each strip, A/m.
        theta: (n_strips,) θᴹ of each strip in [0, 2π).
        tangent: (n_strips,) the strip's axis in the fixture, ``field_angle - theta`` in
            [0, 2π).
        field_angle: β, the direction of B_mag from +x towards +z.
        field: |B_mag|, T.
    """

    strip: np.ndarray
    magnitude: np.ndarray
    theta: np.ndarray
    tangent: np.ndarray
    field_angle: float
    field: float

    @property
    def magnetising_steps(self) -> int:
        """One per strip."""
        return len(self.magnitude)

    @property
    def bonding_steps(self) -> int:
        """One per joint."""
        return max(len(self.strip) - 1, 0)

    def segments(self, strip: int) -> np.ndarray:
        """(k,) int, the segments (0-based) cut from ``strip``."""
        return np.flatnonzero(self.strip == strip)


def strips(magnetization: np.ndarray, tolerance: float = STRIP_TOLERANCE) -> np.ndarray:
    """(n_segments,) int: the strip of each segment of ``magnetization`` (n_segments, 3) A/m,
    numbered in order from the clamp, -1 where |M| = 0; a segment whose M is within
    ``tolerance`` times the largest |M| (each component) of an earlier strip's first segment
    is cut from that strip."""
    m = np.asarray(magnetization, float)
    atol = tolerance * float(np.abs(m).max(initial=0.0))
    strip = np.full(len(m), -1)
    firsts: list[int] = []
    for k in np.flatnonzero(np.linalg.norm(m, axis=1) > 0):
        same = [i for i, f in enumerate(firsts) if np.all(np.abs(m[k] - m[f]) <= atol)]
        if not same:
            firsts.append(int(k))
        strip[k] = same[0] if same else len(firsts) - 1
    return strip


def bonding(
    table: SegmentTable, *, field_angle: float = 0.0, field: float = DEFAULT_FIELD
) -> Bonding:
    """The :class:`Bonding` of ``table``'s design, magnetised at ``field`` T pointing at
    ``field_angle`` rad (reduced into [0, 2π); each in its :data:`~hmenv.validation.RANGES`).
    Raises ValueError naming the argument."""
    field_angle = reduced_angle("field_angle", field_angle, 2 * np.pi)
    field = bounded("field", field, "magnetising_field")
    strip = strips(table.magnetization)
    firsts = np.array([np.flatnonzero(strip == i)[0] for i in range(strip.max() + 1)], int)
    theta = table.theta[firsts]
    return Bonding(
        strip=strip,
        magnitude=table.magnitude[firsts],
        theta=theta,
        tangent=template_turns(theta, field_angle)[0],
        field_angle=field_angle,
        field=field,
    )


def magnetise_strips(bonding: Bonding, table: SegmentTable, n_elements: int) -> np.ndarray:
    """(n_elements, 3) A/m: the magnetization the bonded strips carry, in the reference frame.

    In silico: each strip lies straight at its tangent in the fixture, B_mag's direction is
    expressed in its frame, times its |M|; each segment's elements carry its strip's, an
    unmagnetised segment's none.
    """
    strip_m = bonding.magnitude[:, None] * local_directions(
        (bonding.field_angle - bonding.tangent)[:, None]
    )
    out = np.zeros((n_elements, 3))
    for k, (first, stop) in enumerate(table.elements):
        if bonding.strip[k] >= 0:
            out[first:stop] = strip_m[bonding.strip[k]]
    return out
