"""The magnetising template: the planar curve a beam is bent into so that one uniform field
magnetises every segment along its θᴹ, its feasibility, and the in-silico magnetisation of it.

Geometry (x-z plane, angles from +x towards +z). A segment whose straight part has tangent α
sees a field at angle β as the angle β - α in its own frame (d1 along the beam, d2 = +y the
width, d3 = d1 x d2), so the template gives segment i the tangent ``α_i = β - θᴹ_i``: it turns
by -θᴹ_i relative to B_mag. Consecutive segments meet at joints, each turned by the smaller
of the two equivalent turns (|Δα| <= π); the corner is rounded by a circular fillet of
``fillet_length`` of beam centred on the joint, curvature ``|Δα| / fillet_length``, peak
surface strain ``(thickness / 2) |Δα| / fillet_length``. A segment with |M| = 0 needs no
direction: its tangent is interpolated between its magnetised neighbours, which splits the
turn between them and lowers the strain.

The template is infeasible if a joint's strain exceeds ``strain_limit`` or if the curve
crosses or touches itself (every two pieces of the polyline that are not neighbours are tested
for intersection).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import makeable
from ..makeable import (
    DEFAULT_FIELD,
    DEFAULT_STRAIN_LIMIT,
    SAMPLES,
    check_fillet,
    default_fillet_length,
    local_directions,
    polyline,
    ramps,
    sample_points,
    self_crossings,
    template_turns,
)
from ..materials import PARTICLE_MAGNETIZATION
from ..validation import bounded, reduced_angle
from .segments import SegmentTable

__all__ = [
    "DEFAULT_FIELD",
    "DEFAULT_STRAIN_LIMIT",
    "Template",
    "as_made_magnetization",
    "magnetise",
    "magnetising_template",
    "template_directions",
]


@dataclass(frozen=True, eq=False)
class Template:
    """A magnetising template (SI units, angles in rad).

    Attributes:
        tangent: (n_segments,) tangent angle α_i of each segment's straight part.
        turn: (n_segments - 1,) Δα at each joint, in [-π, π].
        strain: (n_segments - 1,) peak surface strain at each joint.
        points: (K, 2) m, the centreline polyline (x, z) from the beam's clamped end.
        s: (K,) m, arc length of each point along the beam.
        segment: (K,) int, the segment each point lies in (a joint point: the later one).
        straight: (K,) bool, the point lies on a segment's straight part (not a fillet).
        crossings: (c, 2) int, pairs of polyline pieces (piece p joins points p, p + 1) that
            cross or touch.
        joint_s: (n_segments - 1,) m, arc length of each joint (the centre of its fillet).
        thickness: (n_segments - 1,) m, the beam's thickness at each joint.
        field_angle: β, the direction of B_mag from +x towards +z.
        field: |B_mag|, T.
        fillet_length: m of beam over which each corner is rounded.
        strain_limit: the feasibility limit on ``strain``.
    """

    tangent: np.ndarray
    turn: np.ndarray
    strain: np.ndarray
    points: np.ndarray
    s: np.ndarray
    segment: np.ndarray
    straight: np.ndarray
    crossings: np.ndarray
    joint_s: np.ndarray
    thickness: np.ndarray
    field_angle: float
    field: float
    fillet_length: float
    strain_limit: float

    @property
    def peak_strain(self) -> float:
        return float(self.strain.max()) if self.strain.size else 0.0

    @property
    def shortest_feasible_fillet(self) -> float:
        """m: the fillet length that brings the peak strain down to the limit (the turns and
        crossings aside; it may not fit the segments)."""
        return float(np.max(0.5 * self.thickness * np.abs(self.turn), initial=0.0)) / (
            self.strain_limit
        )

    def tangent_angle(self, s) -> np.ndarray:
        """Tangent angle (rad) of the template at arc length ``s`` (m, any shape)."""
        return self.tangent[0] + ramps(s, self.joint_s, self.fillet_length) @ self.turn

    @property
    def feasible(self) -> bool:
        return not self.problems

    @property
    def problems(self) -> list[str]:
        """Why the template is infeasible, one sentence each (empty if feasible)."""
        out = []
        for j in np.flatnonzero(self.strain > self.strain_limit):
            out.append(
                f"joint {j + 1}-{j + 2}: peak strain {self.strain[j]:.3g} exceeds the limit "
                f"{self.strain_limit:g}"
            )
        if len(self.crossings):
            p, q = self.crossings[0]
            out.append(
                f"the template crosses itself ({len(self.crossings)} pair(s) of pieces; first "
                f"at s = {1e3 * self.s[p]:.3g} mm and s = {1e3 * self.s[q]:.3g} mm)"
            )
        return out


def template_directions(table: SegmentTable) -> np.ndarray:
    """(n_segments,) θ used for the template, rad in [0, 2π): θᴹ, interpolated where |M| = 0
    (:func:`hmenv.makeable.template_directions`)."""
    return np.mod(makeable.template_directions(table.theta[None])[0][0], 2 * np.pi)


def magnetising_template(
    table: SegmentTable,
    *,
    field_angle: float = 0.0,
    field: float = DEFAULT_FIELD,
    fillet_length: float | None = None,
    strain_limit: float = DEFAULT_STRAIN_LIMIT,
) -> Template:
    """The template of ``table``'s design for a field of ``field`` T at ``field_angle`` rad.

    ``fillet_length`` (m, default :func:`default_fillet_length`) must fit: shorter than the
    shortest inner segment and than twice the end segments. ``field_angle`` is reduced into
    [0, 2 pi) (at most 1e6 degrees before); it, ``field``, ``fillet_length`` and
    ``strain_limit`` lie in their :data:`~hmenv.validation.RANGES`. Raises ValueError naming
    the argument.
    """
    field_angle = reduced_angle("field_angle", field_angle, 2 * np.pi)
    field = bounded("field", field, "magnetising_field")
    strain_limit = bounded("strain_limit", strain_limit)
    if fillet_length is None:
        fillet_length = default_fillet_length(table.lengths)
    fillet_length = check_fillet(fillet_length, table.lengths)
    tangent, turn = template_turns(template_directions(table), field_angle)
    thickness = np.maximum(table.thickness[:-1], table.thickness[1:])
    strain = 0.5 * thickness * np.abs(turn) / fillet_length
    points, s, segment, straight = polyline(
        tangent, turn, table.s_start, table.s_end, fillet_length
    )
    return Template(
        tangent=tangent,
        turn=turn,
        strain=strain,
        points=points,
        s=s,
        segment=segment,
        straight=straight,
        crossings=self_crossings(points),
        joint_s=table.s_end[:-1].copy(),
        thickness=thickness,
        field_angle=field_angle,
        field=field,
        fillet_length=fillet_length,
        strain_limit=strain_limit,
    )


def magnetise(template: Template, table: SegmentTable, n_elements: int) -> np.ndarray:
    """(n_elements, 3) A/m: the magnetization the template programs, in the reference frame.

    In silico: each segment's frame is read off the template's polyline (d1 along its straight
    part, d2 = +y, d3 = d1 x d2), B_mag's direction is expressed in it, and |M| = φ Mp.
    """
    b = np.array([np.cos(template.field_angle), 0.0, np.sin(template.field_angle)])
    out = np.zeros((n_elements, 3))
    for k, (first, stop) in enumerate(table.elements):
        idx = np.flatnonzero(template.straight & (template.segment == k))
        chord = template.points[idx[-1]] - template.points[idx[0]]  # its straight part
        d1 = np.array([chord[0], 0.0, chord[1]]) / np.linalg.norm(chord)
        d2 = np.array([0.0, 1.0, 0.0])
        d3 = np.cross(d1, d2)
        direction = np.array([b @ d1, b @ d2, b @ d3])
        out[first:stop] = table.phi[k] * PARTICLE_MAGNETIZATION * direction
    return out


def as_made_magnetization(
    template: Template, table: SegmentTable, element_lengths, samples: int = SAMPLES
) -> np.ndarray:
    """(n_elements, 3) A/m: the magnetization the template programs, fillets included.

    Each element's M is φ Mp times the mean, over its length (``samples`` midpoints), of
    B_mag's direction in the local frame of the bent beam; inside a fillet that frame turns
    with the tangent, so elements at a joint get a blend of their neighbours' directions.
    ``element_lengths``: (n_elements,) m along the beam.
    """
    local = template.field_angle - template.tangent_angle(sample_points(element_lengths, samples))
    phi = np.repeat(table.phi, np.diff(table.elements, axis=1)[:, 0])
    return (phi * PARTICLE_MAGNETIZATION)[:, None] * local_directions(local)
