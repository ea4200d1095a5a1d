"""Designs that can be made: the beam a fabrication process makes, in the search loop.

A :class:`Fabrication` names how a cantilever is made, by one of two processes:

- ``"template"``: the beam is bent into a magnetising template and magnetised by one uniform
  field (the settings of :func:`hmenv.fabrication.magnetising_template`): one magnetising step,
  but the template's rounded corners are magnetised too and its joints strain;
- ``"bonded"``: each segment is cut from a straight strip magnetised on its own along its
  designed direction, and the segments are bonded end to end: as made = as designed, at one
  magnetising step per distinct segment magnetization and one bonding step per joint
  (:func:`hmenv.fabrication.bonding`).

:func:`as_made` is that process for one task's segments, precomputed once (an
:class:`AsMade`): for a population of designs it gives the magnetization the process programs,
its vector-Jacobian product, and the process's feasibility as constraints ``G <= 0`` (pymoo's
convention). The bonded map is the identity with no constraint (:class:`AsMade`); the
template's (:class:`TemplateMade`) averages each element's M along the bent template, fillets
included, as ``hmenv export`` computes it, and its constraints are the template's.

The template's map (angles in rad, from +x towards +z): segment k's designed M_k has |M_k|
and θ_k; the template's directions ψ_k are the θ_k, a run of unmagnetised segments interpolated
between its magnetised neighbours along the smaller turn (:func:`template_directions`); each
joint turns the template's tangent by ``wrap(ψ_k - ψ_{k+1})`` over a fillet of
``fillet_length`` centred on the joint; along the beam B_mag's angle in the local frame, ψ(s),
is ψ_0 plus the ramped turns, and element e made of segment k carries ``|M_k| mean_s (cos ψ(s),
0, sin ψ(s))``. For a fixed set of magnetised segments ψ(s) is affine in the θ_k (the unwrapping
adds multiples of 2π), so the as-made M is linear in |M_k| and a sum of sines and cosines of
the θ_k: not linear in the designed M, but exactly differentiable
(:meth:`TemplateMade.vjp`). B_mag's direction and strength change neither: the template turns
with the field.

The template's feasibility: a joint's peak surface strain ``(thickness / 2) |turn| /
fillet_length`` at most ``strain_limit``, and a template that does not cross or touch itself.
A design space can keep every turn within the strain limit by construction
(:attr:`TemplateMade.turn_limits`, the turns a :class:`~hmenv.spaces.DesignSpace` with
``turn_limits`` designs).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from .validation import bounded, reduced_angle

#: Default magnetising field, T (jig protocols use about 1.1-1.8 T).
DEFAULT_FIELD = 1.5
#: Default limit on the peak surface strain at a joint.
DEFAULT_STRAIN_LIMIT = 0.5
#: Processes a :class:`Fabrication` knows: the beam bent into one template, one magnetising step;
#: or its segments magnetised one by one and bonded end to end.
PROCESSES = ("template", "bonded")
#: The settings of the template process alone (a bonded beam is bent into no template).
TEMPLATE_ONLY = ("fillet_length", "strain_limit")
#: Samples per element of the mean along the bent template.
SAMPLES = 64
_FILLET_SAMPLES = 16  # polyline pieces per fillet


@dataclass(frozen=True)
class Fabrication:
    """How a beam is made (SI units, angles in rad); ``Task(..., fabrication=...)``.

    Attributes:
        process: ``"template"``: the beam is bent into a magnetising template and magnetised by
            one uniform field (:func:`hmenv.fabrication.magnetising_template`); ``"bonded"``:
            each segment is cut from a straight strip magnetised on its own along its designed
            direction, then the segments are bonded end to end (:func:`hmenv.fabrication.bonding`).
        fillet_length: m of beam over which each template corner is rounded; None: half the
            shortest segment (the task sets it). Template only.
        strain_limit: the largest peak surface strain a joint may take. Template only.
        field: |B_mag|, T, and field_angle: its direction from +x towards +z (reduced into
            [0, 2π)); they place the template (or each strip in its fixture), not the beam it
            makes.

    Raises ValueError naming the attribute (each in its :data:`~hmenv.validation.RANGES`; a
    template-only one, :data:`TEMPLATE_ONLY`, other than its default for another process).
    """

    process: str = "template"
    fillet_length: float | None = None
    strain_limit: float = DEFAULT_STRAIN_LIMIT
    field: float = DEFAULT_FIELD
    field_angle: float = 0.0

    def __post_init__(self):
        if self.process not in PROCESSES:
            raise ValueError(f"process: expected one of {PROCESSES}, got {self.process!r}")
        if self.process != "template":
            self._refuse_template_settings()
        if self.fillet_length is not None:
            fillet = bounded("fillet_length", self.fillet_length, "length")
            object.__setattr__(self, "fillet_length", fillet)
        object.__setattr__(self, "strain_limit", bounded("strain_limit", self.strain_limit))
        object.__setattr__(self, "field", bounded("field", self.field, "magnetising_field"))
        angle = reduced_angle("field_angle", self.field_angle, 2 * np.pi)
        object.__setattr__(self, "field_angle", angle)

    def _refuse_template_settings(self) -> None:
        """ValueError naming a :data:`TEMPLATE_ONLY` setting that is not its default."""
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in TEMPLATE_ONLY and value != f.default:
                raise ValueError(
                    f"{f.name}: applies to the template process only, not to {self.process!r} "
                    f"(which bends no template), got {value!r}"
                )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready, SI (a design file's ``fabrication``): the settings of its process
        (without :data:`TEMPLATE_ONLY` for another process)."""
        doc = dataclasses.asdict(self)
        return {
            k: v for k, v in doc.items() if self.process == "template" or k not in TEMPLATE_ONLY
        }

    def replaced(self, **given: Any) -> Fabrication:
        """These settings with the ``given`` ones (keywords of :class:`Fabrication`; None: not
        given) over them. A ``process`` other than this one keeps only the field (``field``,
        ``field_angle``): the other settings are that process's defaults."""
        given = {k: v for k, v in given.items() if v is not None}
        base = self
        if given.get("process", self.process) != self.process:
            base = Fabrication(field=self.field, field_angle=self.field_angle)
        return dataclasses.replace(base, **given)

    @classmethod
    def from_dict(cls, doc: Any) -> Fabrication:
        """From :meth:`to_dict`'s form; ValueError naming an unknown key."""
        if not isinstance(doc, dict):
            raise ValueError(f"expected an object, got {doc!r}")
        known = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(doc) - set(known))
        if unknown:
            raise ValueError(f"unknown key(s) {unknown}; known: {', '.join(known)}")
        return cls(**doc)


def default_fillet_length(lengths: np.ndarray) -> float:
    """Half the shortest of the segment ``lengths`` (m): every segment keeps at least half its
    length straight."""
    return 0.5 * float(np.min(lengths))


def longest_fillet(lengths: np.ndarray) -> float:
    """m: the bound a fillet must stay below for segments of ``lengths``, the shortest inner
    segment or twice an end one (inf for a single segment)."""
    room = np.array(lengths, float)
    room[[0, -1]] *= 2.0  # an end segment is filleted at one end only
    return float(room.min()) if len(room) > 1 else np.inf


def check_fillet(fillet_length: float, lengths: np.ndarray) -> float:
    """``fillet_length`` (m), or ValueError naming it unless it fits segments of ``lengths``."""
    fillet_length = bounded("fillet_length", fillet_length, "length")
    if fillet_length >= longest_fillet(lengths):
        raise ValueError(
            f"fillet_length: {fillet_length:g} m does not fit; it must be shorter than "
            f"{longest_fillet(lengths):g} m (the shortest inner segment, twice an end segment), "
            "so that every segment keeps a straight part"
        )
    return fillet_length


def template_directions(
    theta: np.ndarray, jacobian: bool = False
) -> tuple[np.ndarray, np.ndarray | None]:
    """The template's directions ψ (n, K) of designs whose segments point along ``theta``
    (n, K) rad, NaN where |M| = 0; with ``jacobian`` also dψ/dθ (n, K, K) (0 for the columns of
    unmagnetised segments).

    The magnetised angles are unwrapped so that each step between them is the smaller turn; a
    run of unmagnetised segments takes angles spaced evenly between its magnetised neighbours,
    or its one neighbour's angle at an end; 0 where no segment is magnetised. ψ is not reduced
    modulo 2π.
    """
    n, k = theta.shape
    full = np.zeros((n, k))
    jac = np.zeros((n, k, k)) if jacobian else None
    index = np.arange(k)
    for r in range(n):
        known = np.flatnonzero(np.isfinite(theta[r]))
        if known.size == 0:
            continue
        steps = np.angle(np.exp(1j * np.diff(theta[r, known])))
        unwrapped = theta[r, known[0]] + np.concatenate([[0.0], np.cumsum(steps)])
        full[r] = np.interp(index, known, unwrapped)
        if jac is not None:
            for j, column in enumerate(known):
                jac[r, :, column] = np.interp(index, known, np.eye(known.size)[j])
    return full, jac


def template_turns(directions: np.ndarray, field_angle: float) -> tuple[np.ndarray, np.ndarray]:
    """(tangent (..., K) in [0, 2π), turn (..., K - 1) in [-π, π]) of the template whose
    segments point along ``directions`` (..., K) in a field at ``field_angle``: each
    segment's straight part has tangent ``field_angle - ψ_k``, each joint turns by the smaller
    of the two equivalent turns."""
    tangent = np.mod(field_angle - directions, 2 * np.pi)
    return tangent, np.angle(np.exp(1j * np.diff(tangent, axis=-1)))


def ramps(s: npt.ArrayLike, joint_s: np.ndarray, fillet_length: float) -> np.ndarray:
    """(..., J) the share of each joint's turn the tangent has taken at arc length ``s`` (m,
    any shape ...): 0 before the joint's fillet, 1 after it, linear in between."""
    s = np.asarray(s, float)
    start = joint_s - 0.5 * fillet_length
    return np.clip((s[..., None] - start) / fillet_length, 0.0, 1.0)


def sample_points(element_lengths: npt.ArrayLike, samples: int = SAMPLES) -> np.ndarray:
    """(n_elements, samples) m: the midpoints of ``samples`` equal parts of each element."""
    lengths = np.asarray(element_lengths, float)
    edges = np.concatenate([[0.0], np.cumsum(lengths)])
    return edges[:-1, None] + lengths[:, None] * ((np.arange(samples) + 0.5) / samples)


def local_directions(local: np.ndarray) -> np.ndarray:
    """(..., 3) the mean over the last axis of B_mag's direction in the local frame, at the
    angles ``local`` (..., samples) rad: (mean cos, 0, mean sin)."""
    return np.stack(
        [np.cos(local).mean(axis=-1), np.zeros(local.shape[:-1]), np.sin(local).mean(axis=-1)],
        axis=-1,
    )


def polyline(tangent, turn, s_start, s_end, fillet):
    """(points (P, 2), s (P,), segment (P,), straight (P,)): the template's centreline from the
    clamp, straight parts of tangent ``tangent`` joined by circular arcs of length ``fillet``
    turning by ``turn``; segment: the segment a point lies in (a joint point: the later one),
    straight: the point lies on a straight part."""
    half = 0.5 * fillet
    n = len(tangent)
    pts, ss, seg, straight = [np.zeros(2)], [0.0], [0], [True]

    def add(p, s, k, is_straight):
        pts.append(p)
        ss.append(s)
        seg.append(k)
        straight.append(is_straight)

    for i in range(n):
        a = tangent[i]
        end = s_end[i] - (half if i < n - 1 else 0.0)
        add(pts[-1] + (end - ss[-1]) * np.array([np.cos(a), np.sin(a)]), end, i, True)
        if i == n - 1:
            break
        origin, s0, d = pts[-1], ss[-1], turn[i]
        for t in np.linspace(0.0, fillet, _FILLET_SAMPLES + 1)[1:]:
            if abs(d) < 1e-12:
                offset = t * np.array([np.cos(a), np.sin(a)])
            else:
                r = fillet / d  # signed radius
                b = a + d * t / fillet
                offset = r * np.array([np.sin(b) - np.sin(a), np.cos(a) - np.cos(b)])
            s = s0 + t
            add(origin + offset, s, i if s < s_end[i] else i + 1, t == fillet)
    return np.array(pts), np.array(ss), np.array(seg), np.array(straight)


def self_crossings(points) -> np.ndarray:
    """(c, 2) int: pairs (p, q), q > p + 1, of polyline pieces that intersect or touch.

    ``points``: (K, 2). Piece p joins points p and p + 1; neighbours (q = p + 1) share a point
    and are not tested.
    """
    p = np.asarray(points, float)
    a, b = p[:-1], p[1:]
    i, j = np.triu_indices(len(a), k=2)
    scale = max(float(np.ptp(p, axis=0).max()), 1e-300)
    tol = 1e-12 * scale * scale

    def cross(o, u, v):
        return (u[..., 0] - o[..., 0]) * (v[..., 1] - o[..., 1]) - (u[..., 1] - o[..., 1]) * (
            v[..., 0] - o[..., 0]
        )

    def on_box(o, u, v):  # v within the bounding box of o-u (for collinear cases)
        lo, hi = np.minimum(o, u), np.maximum(o, u)
        return np.all((v >= lo - 1e-12 * scale) & (v <= hi + 1e-12 * scale), axis=-1)

    d1, d2 = cross(a[j], b[j], a[i]), cross(a[j], b[j], b[i])
    d3, d4 = cross(a[i], b[i], a[j]), cross(a[i], b[i], b[j])
    proper = (((d1 > tol) & (d2 < -tol)) | ((d1 < -tol) & (d2 > tol))) & (
        ((d3 > tol) & (d4 < -tol)) | ((d3 < -tol) & (d4 > tol))
    )
    touch = (
        ((np.abs(d1) <= tol) & on_box(a[j], b[j], a[i]))
        | ((np.abs(d2) <= tol) & on_box(a[j], b[j], b[i]))
        | ((np.abs(d3) <= tol) & on_box(a[i], b[i], a[j]))
        | ((np.abs(d4) <= tol) & on_box(a[i], b[i], b[j]))
    )
    hit = proper | touch
    return np.stack([i[hit], j[hit]], axis=1)


class AsMade:
    """The :class:`Fabrication` ``fabrication`` of a cantilever of ``element_lengths`` (m),
    its segments ``segment_sizes`` (elements each, in order from the clamp), precomputed: for a
    process that makes every segment as designed (``"bonded"``), so that its map is the
    identity and it has no constraint. :class:`TemplateMade` is the template's;
    :func:`as_made` makes the one of a fabrication's process.

    Attributes:
        fabrication: the settings (the task takes them).
        s_start, s_end: (n_segments,) m, each segment's arc-length interval from the clamp.
        starts: (n_segments,) int, each segment's first element.
        element_segment: (n_elements,) int, the segment of each element.
        turn_limits: (J,) rad, the largest turn each of the J joints may take, or None (no
            limit).
    """

    turn_limits: np.ndarray | None = None

    def __init__(
        self,
        fabrication: Fabrication,
        element_lengths: npt.ArrayLike,
        segment_sizes: npt.ArrayLike,
    ):
        lengths = np.asarray(element_lengths, float)
        sizes = np.asarray(segment_sizes, np.int64)
        edges = np.concatenate([[0.0], np.cumsum(lengths)])
        stops = np.cumsum(sizes)
        self.s_start, self.s_end = edges[stops - sizes], edges[stops]
        self.starts = stops - sizes
        self.element_segment = np.repeat(np.arange(len(sizes)), sizes)
        self.fabrication = fabrication

    @property
    def n_segments(self) -> int:
        return len(self.s_start)

    def magnetization(self, seg_m: npt.ArrayLike) -> np.ndarray:
        """(n, n_elements, 3) A/m: the magnetization the process programs for designs whose
        segments carry ``seg_m`` (n, n_segments, 3) A/m: each element its segment's."""
        return np.asarray(seg_m, float)[:, self.element_segment]

    def vjp(self, seg_m: npt.ArrayLike, d_made: npt.ArrayLike) -> np.ndarray:
        """dL/d(designed M_k) (n_segments, 3) of one design whose segments carry ``seg_m``
        (n_segments, 3) A/m, from dL/d(as-made M) ``d_made`` (n_elements, 3): the sum of each
        segment's elements' dL/dM."""
        summed = np.zeros((self.n_segments, 3))
        np.add.at(summed, self.element_segment, np.asarray(d_made, float))
        return summed

    def constraint(self, seg_m: npt.ArrayLike) -> np.ndarray:
        """(n, 0): no constraint (every design of ``seg_m`` (n, n_segments, 3) is feasible)."""
        return np.zeros((len(np.asarray(seg_m)), 0))


class TemplateMade(AsMade):
    """The template process (a :class:`Fabrication` of ``process="template"``) of a cantilever
    of ``element_lengths`` (m), its segments ``segment_sizes`` of ``thickness`` (m, the
    largest section side along d3 of each segment's elements), precomputed: the magnetization
    the template programs, its exact vector-Jacobian product and its feasibility.

    Attributes (and :class:`AsMade`'s):
        fillet_length: m (the fabrication's, or half the shortest segment), checked to fit.
        strain_limit: the fabrication's.
        joint_thickness: (J,) m, the thicker of the two segments at each of the J joints.
        turn_limits: (J,) rad, the largest turn each joint takes within the strain limit
            (at most π).
    """

    def __init__(
        self,
        fabrication: Fabrication,
        element_lengths: npt.ArrayLike,
        segment_sizes: npt.ArrayLike,
        thickness: npt.ArrayLike,
        samples: int = SAMPLES,
    ):
        super().__init__(fabrication, element_lengths, segment_sizes)
        seg_lengths = self.s_end - self.s_start
        fillet = fabrication.fillet_length
        self.fillet_length = check_fillet(
            default_fillet_length(seg_lengths) if fillet is None else fillet, seg_lengths
        )
        self.fabrication = dataclasses.replace(fabrication, fillet_length=self.fillet_length)
        self.strain_limit = fabrication.strain_limit
        thick = np.asarray(thickness, float)
        self.joint_thickness = np.maximum(thick[:-1], thick[1:])
        # a hair inside the limit: a turn at it keeps its strain within it despite rounding
        self.turn_limits = np.minimum(
            (1.0 - 1e-12) * 2.0 * self.strain_limit * self.fillet_length / self.joint_thickness,
            np.pi,
        )
        # (n_elements, samples, J): the ramps at each element's sample points
        lengths = np.asarray(element_lengths, float)
        self.ramp = ramps(sample_points(lengths, samples), self.s_end[:-1], self.fillet_length)

    def _angles(self, seg_m: np.ndarray, jacobian: bool = False):
        magnitude = np.linalg.norm(seg_m, axis=-1)
        theta = np.arctan2(seg_m[..., 2], seg_m[..., 0])  # in [0, 2π), as the segment table
        theta = np.where(magnitude > 0, np.mod(theta, 2 * np.pi), np.nan)
        directions, jac = template_directions(theta, jacobian)
        return magnitude, theta, directions, jac

    def _local(self, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(turn (n, J), local (n, n_elements, samples)): B_mag's angle in the bent beam's
        frame, as :func:`hmenv.fabrication.template.as_made_magnetization` computes it."""
        beta = self.fabrication.field_angle
        tangent, turn = template_turns(directions, beta)
        local = beta - (tangent[:, 0, None, None] + np.einsum("esj,nj->nes", self.ramp, turn))
        return turn, local

    def magnetization(self, seg_m: npt.ArrayLike) -> np.ndarray:
        """(n, n_elements, 3) A/m: the magnetization the template programs for designs whose
        segments carry ``seg_m`` (n, n_segments, 3) A/m (M_y = 0)."""
        seg_m = np.asarray(seg_m, float)
        magnitude, _, directions, _ = self._angles(seg_m)
        _, local = self._local(directions)
        return magnitude[:, self.element_segment, None] * local_directions(local)

    def vjp(self, seg_m: npt.ArrayLike, d_made: npt.ArrayLike) -> np.ndarray:
        """dL/d(designed M_k) (n_segments, 3) of one design whose segments carry ``seg_m``
        (n_segments, 3) A/m, from dL/d(as-made M) ``d_made`` (n_elements, 3): the exact chain
        rule through :meth:`magnetization` (a segment with |M| = 0 has no direction: it gets
        the sum of its elements' dL/dM, the derivative where the as-made M of its elements is
        taken as designed)."""
        seg_m = np.asarray(seg_m, float)
        g = np.asarray(d_made, float)
        magnitude, theta, directions, jac = self._angles(seg_m[None], jacobian=True)
        assert jac is not None
        _, local = self._local(directions)
        mag, local, jac = magnitude[0], local[0], jac[0]
        seg = self.element_segment
        samples = local.shape[-1]
        d_mag = np.bincount(seg, np.sum(g * local_directions(local), axis=-1), self.n_segments)
        # dL/d(local angle) at every sample, then through local = ψ_0 - ramp @ (ψ_k - ψ_{k+1})
        d_local = (mag[seg, None] / samples) * (
            -np.sin(local) * g[:, 0, None] + np.cos(local) * g[:, 2, None]
        )
        d_turn = np.einsum("es,esj->j", d_local, self.ramp)  # dL/d(ψ_j - ψ_{j+1}), negated
        d_dir = np.zeros(self.n_segments)
        d_dir[0] = d_local.sum()
        d_dir[:-1] -= d_turn
        d_dir[1:] += d_turn
        d_theta = jac.T @ d_dir
        out = np.zeros((self.n_segments, 3))
        on = mag > 0
        unit = seg_m[on] / mag[on, None]
        across = np.stack([-np.sin(theta[0, on]), np.zeros(on.sum()), np.cos(theta[0, on])], 1)
        out[on] = d_mag[on, None] * unit + (d_theta[on] / mag[on])[:, None] * across
        out[~on] = super().vjp(seg_m, g)[~on]
        return out

    def constraint(self, seg_m: npt.ArrayLike) -> np.ndarray:
        """(n, J + 1) G <= 0 where feasible: per joint ``strain / strain_limit - 1``, then the
        number of pairs of template pieces that cross or touch."""
        seg_m = np.asarray(seg_m, float)
        _, _, directions, _ = self._angles(seg_m)
        tangent, turn = template_turns(directions, self.fabrication.field_angle)
        strain = 0.5 * self.joint_thickness * np.abs(turn) / self.fillet_length
        crossings = np.zeros(len(seg_m))
        heading = np.concatenate([np.zeros((len(seg_m), 1)), np.cumsum(turn, axis=1)], axis=1)
        # a curve whose tangent stays within less than a half turn cannot meet itself
        for r in np.flatnonzero(np.ptp(heading, axis=1) >= np.pi - 1e-9):
            points = polyline(tangent[r], turn[r], self.s_start, self.s_end, self.fillet_length)
            crossings[r] = len(self_crossings(points[0]))
        return np.concatenate([strain / self.strain_limit - 1.0, crossings[:, None]], axis=1)


def as_made(
    fabrication: Fabrication,
    element_lengths: npt.ArrayLike,
    segment_sizes: npt.ArrayLike,
    thickness: npt.ArrayLike,
) -> AsMade:
    """The :class:`AsMade` of ``fabrication``'s process for a cantilever of ``element_lengths``
    (m), its segments ``segment_sizes`` of ``thickness`` (m) (:class:`TemplateMade` for the
    template; the identity for ``"bonded"``, which takes no thickness). Raises ValueError
    naming a setting that does not fit the segments."""
    if fabrication.process == "template":
        return TemplateMade(fabrication, element_lengths, segment_sizes, thickness)
    return AsMade(fabrication, element_lengths, segment_sizes)


def turned(magnetization: npt.ArrayLike, angles: npt.ArrayLike) -> np.ndarray:
    """``magnetization`` (..., 3) turned about +y by ``angles`` (...,) rad: θᴹ (from +x
    towards +z) grows by the angle, M_y is kept; the two broadcast against each other. Its
    vector-Jacobian product is the turn by ``-angles``."""
    m = np.asarray(magnetization, float)
    c, s = np.cos(angles), np.sin(angles)
    x, z = c * m[..., 0] - s * m[..., 2], s * m[..., 0] + c * m[..., 2]
    return np.stack([x, np.broadcast_to(m[..., 1], x.shape), z], -1)


def element_turns(errors: npt.ArrayLike, element_segment: np.ndarray) -> np.ndarray:
    """(..., n_elements) rad: each element its segment's angle error, from ``errors``
    (..., n_segments) rad and ``element_segment`` (n_elements,) int (-1 for an inert element,
    which takes none)."""
    e = np.asarray(errors, float)
    return np.concatenate([e, np.zeros((*e.shape[:-1], 1))], axis=-1)[..., element_segment]


def violation(constraint: np.ndarray) -> np.ndarray:
    """(n,) the sum of the positive parts of the constraints ``constraint`` (n, m); 0 where
    feasible."""
    return np.maximum(constraint, 0.0).sum(axis=-1)
