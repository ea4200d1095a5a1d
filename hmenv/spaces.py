"""Design spaces: a flat vector u in [-1, 1]^d  <->  a :class:`~hmenv.design.Design` (SI).

A :class:`DesignSpace` has a magnetization *domain* applied per segment (a run of consecutive
elements sharing one magnetization, or any elements given by an explicit element-to-segment
map, :meth:`DesignSpace.mapped`) and one *field step* spec per applied field. The vector is
laid out as ``[segment 0 | segment 1 | ... | field step 0 | field step 1 | ...]``; fixed field
steps take no coordinates. :attr:`DesignSpace.labels` names every coordinate.

How a coordinate u decodes (all maps are elementwise, vectorised over a population):

- *interval* ``[lo, hi]``: ``v = lo + (u + 1) / 2 (hi - lo)``; encoding is the inverse, with v
  clipped to ``[lo, hi]`` first.
- *set* of k values ``v_0 < ... < v_{k-1}``: [-1, 1] is cut into k equal bins and bin
  ``i = min(floor((u + 1) k / 2), k - 1)`` picks ``v_i``. Bin i is
  ``[-1 + 2 i / k, -1 + 2 (i + 1) / k)``: a boundary belongs to the upper bin (up to rounding),
  u = 1 to the last. Encoding picks the nearest value and returns its bin centre
  ``-1 + (2 i + 1) / k``. :attr:`DesignSpace.levels` is k for such a coordinate, 0 otherwise.
- *angle* θ in [0, 360°): ``θ = π (u + 1)`` (u = 1 gives 360°, the same as 0°); encoding
  returns ``θ / π - 1`` with θ wrapped to [0, 2π).
- *direction* on the unit sphere, two coordinates ``(u_a, u_c)``: azimuth ``φ = π (u_a + 1)``
  and ``c = u_c``, the y component (equal-area), giving
  ``(sqrt(1 - c²) cos φ, c, sqrt(1 - c²) sin φ)``. The x-z plane is c = 0, where φ is the
  paper's θᴹ (from +x towards +z).

Out-of-range input: every coordinate is clipped to [-1, 1] before decoding (±inf → ±1); NaN and
wrong shapes raise ValueError. Round trip: ``decode(encode(decode(u)))`` equals ``decode(u)``
(set coordinates exactly, the others up to floating-point rounding). Encoding a design that is
not of the space's form projects it: each segment's magnetization is the mean over its
elements, values are clipped or snapped to the nearest allowed one, fixed field steps are
ignored.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import cast

import numpy as np
import numpy.typing as npt

from .describe import vector
from .design import Design, DesignBatch
from .makeable import template_directions
from .materials import PARTICLE_MAGNETIZATION, graded_shear_modulus, graded_shear_modulus_slope
from .validation import boolean, finite_array, real_array

#: |M| values of the paper's hybrid domain (Tables 3-6), A/m.
PAPER_MAGNITUDES = (0.0, 38e3, 76e3, 114e3)
#: Largest |M| of the paper's continuous domain (Table 1), A/m.
PAPER_MAX_MAGNETIZATION = 114e3


# --- coordinate maps ------------------------------------------------------------------------


def interval_decode(u: npt.ArrayLike, low: float, high: float) -> np.ndarray:
    """Map u in [-1, 1] linearly onto [low, high]."""
    return low + (np.asarray(u, float) + 1.0) * 0.5 * (high - low)


def interval_encode(v: npt.ArrayLike, low: float, high: float) -> np.ndarray:
    """Inverse of :func:`interval_decode`, v clipped to [low, high] first."""
    return 2.0 * (np.clip(v, low, high) - low) / (high - low) - 1.0


def bin_index(u: npt.ArrayLike, k: npt.ArrayLike) -> np.ndarray:
    """Index in 0..k-1 of the equal bin of [-1, 1] that holds u (int array, shape of u; k
    broadcasts against u)."""
    k = np.asarray(k)
    i = np.floor((np.asarray(u, float) + 1.0) * (0.5 * k)).astype(np.int64)
    return np.minimum(np.maximum(i, 0), k - 1)  # np.clip's, without its slower dispatch


def bin_centre(i: npt.ArrayLike, k: npt.ArrayLike) -> np.ndarray:
    """Centre of bin i of k equal bins of [-1, 1] (i and k broadcast)."""
    return -1.0 + (2.0 * np.asarray(i, float) + 1.0) / k


def angle_decode(u: npt.ArrayLike) -> np.ndarray:
    """θ = π (u + 1) in rad, in [0, 2π]."""
    return np.pi * (np.asarray(u, float) + 1.0)


def angle_encode(theta: npt.ArrayLike) -> np.ndarray:
    """Inverse of :func:`angle_decode` with θ wrapped to [0, 2π): u in [-1, 1)."""
    return np.mod(theta, 2.0 * np.pi) / np.pi - 1.0


def sphere_decode(u_azimuth: npt.ArrayLike, u_y: npt.ArrayLike) -> np.ndarray:
    """(..., 3) unit vectors from the two direction coordinates (see the module docstring)."""
    phi = angle_decode(u_azimuth)
    c = np.asarray(u_y, float)
    s = np.sqrt(np.maximum(1.0 - c * c, 0.0))
    return np.stack([s * np.cos(phi), c, s * np.sin(phi)], axis=-1)


def sphere_encode(vectors: npt.ArrayLike) -> np.ndarray:
    """(..., 2) direction coordinates (u_azimuth, u_y) of (..., 3) vectors (zero -> (-1, 0))."""
    v = np.asarray(vectors, float)
    norm = np.linalg.norm(v, axis=-1)
    unit = v / np.where(norm > 0, norm, 1.0)[..., None]
    u_az = angle_encode(np.arctan2(unit[..., 2], unit[..., 0]))
    return np.stack([u_az, np.clip(unit[..., 1], -1.0, 1.0)], axis=-1)


def _unit_vector(name, value):
    v = finite_array(name, value, (3,))
    n = np.linalg.norm(v)
    if n == 0:
        raise ValueError(f"{name}: must be a nonzero vector")
    return v / n


def _sorted_values(name, values, nonnegative=False):
    v = np.unique(finite_array(name, values, (None,)))
    if v.size == 0:
        raise ValueError(f"{name}: needs at least one value")
    if nonnegative and v[0] < 0:
        raise ValueError(f"{name}: magnitudes must be >= 0, got {v[0]}")
    return tuple(float(x) for x in v)


def _check_interval(name, low, high):
    low, high = float(low), float(high)
    if not (np.isfinite(low) and np.isfinite(high) and high > low):
        raise ValueError(f"{name}: expected finite bounds with high > low, got [{low}, {high}]")
    return low, high


def _ka(values) -> str:
    """Values in A/m as ``a, b, c`` in kA/m (``%g``)."""
    return ", ".join(f"{float(v) / 1e3:g}" for v in values)


def _nearest(values, v):
    """Index of the nearest entry of the sorted tuple ``values`` to each v."""
    vals = np.asarray(values)
    return np.abs(np.asarray(v, float)[..., None] - vals).argmin(axis=-1)


# --- magnetization domains (per segment) ----------------------------------------------------


@dataclass(frozen=True)
class Continuous:
    """|M| along ``direction``, one interval coordinate: M = v d, v in [low, high] A/m.

    Paper Table 1: ``Continuous(0, 114e3)`` along the beam axis (+x), usually with a graded
    material (``DesignSpace(..., graded=True)``, Eq. 15).
    """

    low: float = 0.0
    high: float = PAPER_MAX_MAGNETIZATION
    direction: tuple = (1.0, 0.0, 0.0)

    labels = ("M",)
    levels = (0,)

    def __post_init__(self):
        low, high = _check_interval("Continuous bounds", self.low, self.high)
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)
        object.__setattr__(self, "direction", tuple(_unit_vector("direction", self.direction)))

    @property
    def max_magnitude(self) -> float:
        return max(abs(self.low), abs(self.high))

    def describe(self) -> str:
        """One line, in kA/m."""
        return f"continuous M in [{_ka([self.low, self.high])}] kA/m along {vector(self.direction)}"

    def decode(self, u: np.ndarray) -> np.ndarray:
        """(..., 1) coordinates -> (..., 3) A/m."""
        return interval_decode(u[..., 0], self.low, self.high)[..., None] * np.array(self.direction)

    def encode(self, m: np.ndarray) -> np.ndarray:
        """(..., 3) A/m -> (..., 1): the component along ``direction``, clipped."""
        return interval_encode(m @ np.array(self.direction), self.low, self.high)[..., None]

    def vjp(self, u: np.ndarray, d_m: np.ndarray, d_mag: np.ndarray) -> np.ndarray:
        """dL/du (..., 1) from dL/dM (..., 3) and dL/d|M| (...,) at u (..., 1)."""
        v = interval_decode(u[..., 0], self.low, self.high)
        d_v = d_m @ np.array(self.direction) + d_mag * np.where(v < 0, -1.0, 1.0)
        return (0.5 * (self.high - self.low) * d_v)[..., None]


@dataclass(frozen=True)
class Discrete:
    """M = v d, v from a set of ``values`` (A/m; sorted, duplicates dropped); one set coordinate.

    Paper Table 2: ``Discrete((-114e3, -76e3, -38e3, 0, 38e3, 76e3, 114e3))`` along +x.
    """

    values: tuple
    direction: tuple = (1.0, 0.0, 0.0)

    labels = ("M",)

    def __post_init__(self):
        object.__setattr__(self, "values", _sorted_values("values", self.values))
        object.__setattr__(self, "direction", tuple(_unit_vector("direction", self.direction)))

    @property
    def levels(self) -> tuple[int, ...]:
        return (len(self.values),)

    @property
    def max_magnitude(self) -> float:
        return max(abs(v) for v in self.values)

    def describe(self) -> str:
        """One line, in kA/m."""
        return f"discrete M in {{{_ka(self.values)}}} kA/m along {vector(self.direction)}"

    def decode(self, u: np.ndarray) -> np.ndarray:
        k = len(self.values)
        v = np.asarray(self.values)[bin_index(u[..., 0], k)]
        return v[..., None] * np.array(self.direction)

    def encode(self, m: np.ndarray) -> np.ndarray:
        i = _nearest(self.values, m @ np.array(self.direction))
        return bin_centre(i, len(self.values))[..., None]

    def vjp(self, u: np.ndarray, d_m: np.ndarray, d_mag: np.ndarray) -> np.ndarray:
        """Zero: a set coordinate is piecewise constant (see :meth:`relaxed`)."""
        return np.zeros((*d_mag.shape, 1))

    def relaxed(self) -> Continuous:
        """The continuous relaxation: M along ``direction`` anywhere between the extreme values."""
        return Continuous(self.values[0], self.values[-1], self.direction)


@dataclass(frozen=True)
class Hybrid:
    """|M| from a set of ``magnitudes`` (A/m) and a continuous angle θᴹ in [0°, 360°).

    Two coordinates: (set |M|, angle θᴹ); ``M = |M| (cos θᴹ, 0, sin θᴹ)`` (paper Eq. 16).
    Encoding a zero magnetization gives θᴹ = 0 (u = -1).
    """

    magnitudes: tuple = PAPER_MAGNITUDES

    labels = ("|M|", "theta")

    def __post_init__(self):
        mags = _sorted_values("magnitudes", self.magnitudes, nonnegative=True)
        object.__setattr__(self, "magnitudes", mags)

    @property
    def levels(self) -> tuple[int, ...]:
        return (len(self.magnitudes), 0)

    @property
    def max_magnitude(self) -> float:
        return self.magnitudes[-1]

    def describe(self) -> str:
        """One line, in kA/m."""
        return f"hybrid |M| in {{{_ka(self.magnitudes)}}} kA/m, θᴹ in [0°, 360°) in x-z"

    def decode(self, u: np.ndarray) -> np.ndarray:
        mag = np.asarray(self.magnitudes)[bin_index(u[..., 0], len(self.magnitudes))]
        theta = angle_decode(u[..., 1])
        out = np.zeros((*theta.shape, 3))
        np.multiply(mag, np.cos(theta), out=out[..., 0])
        np.multiply(mag, np.sin(theta), out=out[..., 2])
        return out

    def encode(self, m: np.ndarray) -> np.ndarray:
        i = _nearest(self.magnitudes, np.linalg.norm(m, axis=-1))
        u_theta = angle_encode(np.arctan2(m[..., 2], m[..., 0]))
        return np.stack([bin_centre(i, len(self.magnitudes)), u_theta], axis=-1)

    def vjp(self, u: np.ndarray, d_m: np.ndarray, d_mag: np.ndarray) -> np.ndarray:
        """dL/du (..., 2): zero for the set |M|, the angle's through M = |M| (cos, 0, sin)."""
        mag = np.asarray(self.magnitudes)[bin_index(u[..., 0], len(self.magnitudes))]
        return np.stack([np.zeros_like(mag), _angle_vjp(u[..., 1], mag, d_m)], axis=-1)

    def relaxed(self) -> Polar:
        """The continuous relaxation: |M| anywhere in [0, max magnitude], the same angle."""
        return Polar(self.magnitudes[-1])


@dataclass(frozen=True)
class Polar:
    """|M| in [0, ``high``] A/m and an angle θᴹ in [0°, 360°): the hybrid domain relaxed.

    Two coordinates (interval |M|, angle θᴹ); ``M = |M| (cos θᴹ, 0, sin θᴹ)``.
    """

    high: float = PAPER_MAX_MAGNETIZATION

    labels = ("|M|", "theta")
    levels = (0, 0)

    def __post_init__(self):
        object.__setattr__(self, "high", _check_interval("Polar high", 0.0, self.high)[1])

    @property
    def max_magnitude(self) -> float:
        return self.high

    def describe(self) -> str:
        """One line, in kA/m."""
        return f"|M| in [0, {self.high / 1e3:g}] kA/m, θᴹ in [0°, 360°) in x-z"

    def decode(self, u: np.ndarray) -> np.ndarray:
        mag = interval_decode(u[..., 0], 0.0, self.high)
        theta = angle_decode(u[..., 1])
        return mag[..., None] * np.stack([np.cos(theta), np.zeros_like(theta), np.sin(theta)], -1)

    def encode(self, m: np.ndarray) -> np.ndarray:
        u_mag = interval_encode(np.linalg.norm(m, axis=-1), 0.0, self.high)
        return np.stack([u_mag, angle_encode(np.arctan2(m[..., 2], m[..., 0]))], axis=-1)

    def vjp(self, u: np.ndarray, d_m: np.ndarray, d_mag: np.ndarray) -> np.ndarray:
        mag = interval_decode(u[..., 0], 0.0, self.high)
        theta = angle_decode(u[..., 1])
        unit = np.stack([np.cos(theta), np.zeros_like(theta), np.sin(theta)], -1)
        d_u0 = 0.5 * self.high * (np.sum(d_m * unit, axis=-1) + d_mag)
        return np.stack([d_u0, _angle_vjp(u[..., 1], mag, d_m)], axis=-1)


def _angle_vjp(u_theta, mag, d_m):
    """dL/du_theta of M = |M| (cos θ, 0, sin θ), θ = π (u + 1)."""
    theta = angle_decode(u_theta)
    return np.pi * mag * (-d_m[..., 0] * np.sin(theta) + d_m[..., 2] * np.cos(theta))


def _sphere_vjp(u_azimuth, u_y, scale, d_v):
    """dL/d(u_azimuth, u_y) (..., 2) of v = scale * sphere_decode(u_azimuth, u_y)."""
    phi = angle_decode(u_azimuth)
    c = np.clip(np.asarray(u_y, float), -1.0 + 1e-12, 1.0 - 1e-12)
    s = np.sqrt(1.0 - c * c)
    d_phi = np.pi * scale * s * (-d_v[..., 0] * np.sin(phi) + d_v[..., 2] * np.cos(phi))
    d_c = scale * (-c / s * (d_v[..., 0] * np.cos(phi) + d_v[..., 2] * np.sin(phi)) + d_v[..., 1])
    return np.stack([d_phi, d_c], axis=-1)


@dataclass(frozen=True)
class Free3D:
    """M anywhere on the sphere: |M| in [0, ``high``] A/m and a direction (3 coordinates).

    Coordinates (interval |M|, direction u_azimuth, direction u_y); beyond the paper.
    """

    high: float = PAPER_MAX_MAGNETIZATION

    labels = ("|M|", "azimuth", "y")
    levels = (0, 0, 0)

    def __post_init__(self):
        object.__setattr__(self, "high", _check_interval("Free3D high", 0.0, self.high)[1])

    @property
    def max_magnitude(self) -> float:
        return self.high

    def describe(self) -> str:
        """One line, in kA/m."""
        return f"free 3-D |M| in [0, {self.high / 1e3:g}] kA/m, any direction"

    def decode(self, u: np.ndarray) -> np.ndarray:
        mag = interval_decode(u[..., 0], 0.0, self.high)
        return mag[..., None] * sphere_decode(u[..., 1], u[..., 2])

    def encode(self, m: np.ndarray) -> np.ndarray:
        u_mag = interval_encode(np.linalg.norm(m, axis=-1), 0.0, self.high)
        return np.concatenate([u_mag[..., None], sphere_encode(m)], axis=-1)

    def vjp(self, u: np.ndarray, d_m: np.ndarray, d_mag: np.ndarray) -> np.ndarray:
        mag = interval_decode(u[..., 0], 0.0, self.high)
        unit = sphere_decode(u[..., 1], u[..., 2])
        d_u0 = 0.5 * self.high * (np.sum(d_m * unit, axis=-1) + d_mag)
        return np.concatenate([d_u0[..., None], _sphere_vjp(u[..., 1], u[..., 2], mag, d_m)], -1)


# --- field steps ----------------------------------------------------------------------------


@dataclass(frozen=True)
class FixedField:
    """A field step that is not designed: ``field`` (3,) T. No coordinates."""

    field: tuple

    labels = ()

    def __post_init__(self):
        object.__setattr__(self, "field", tuple(finite_array("field", self.field, (3,))))

    levels = ()

    def describe(self) -> str:
        """One line, in mT."""
        return f"fixed {vector(self.field, 1e3)} mT"

    def decode(self, u: np.ndarray) -> np.ndarray:
        return np.full((*u.shape[:-1], 3), self.field)

    def encode(self, b: np.ndarray) -> np.ndarray:
        return np.zeros((*np.shape(b)[:-1], 0))

    def vjp(self, u: np.ndarray, d_b: np.ndarray) -> np.ndarray:
        return np.zeros((*np.shape(d_b)[:-1], 0))


@dataclass(frozen=True)
class FieldAlong:
    """A designed field of signed magnitude in [low, high] T along ``direction``; 1 coordinate.

    Paper Table 4: ``FieldAlong(0, 0.03)`` then ``FieldAlong(-0.03, 0)`` along +z.
    """

    low: float
    high: float
    direction: tuple = (0.0, 0.0, 1.0)

    labels = ("B",)

    def __post_init__(self):
        low, high = _check_interval("FieldAlong bounds", self.low, self.high)
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)
        object.__setattr__(self, "direction", tuple(_unit_vector("direction", self.direction)))

    levels = (0,)

    def describe(self) -> str:
        """One line, in mT."""
        return f"B in [{1e3 * self.low:g}, {1e3 * self.high:g}] mT along {vector(self.direction)}"

    def decode(self, u: np.ndarray) -> np.ndarray:
        return interval_decode(u[..., 0], self.low, self.high)[..., None] * np.array(self.direction)

    def encode(self, b: np.ndarray) -> np.ndarray:
        return interval_encode(np.asarray(b) @ np.array(self.direction), self.low, self.high)[
            ..., None
        ]

    def vjp(self, u: np.ndarray, d_b: np.ndarray) -> np.ndarray:
        """dL/du (..., 1) from dL/dB (..., 3)."""
        return (0.5 * (self.high - self.low) * (d_b @ np.array(self.direction)))[..., None]


@dataclass(frozen=True)
class FreeField:
    """A designed field anywhere: |B| in [0, ``high``] T and a direction; 3 coordinates."""

    high: float

    labels = ("|B|", "azimuth", "y")

    def __post_init__(self):
        object.__setattr__(self, "high", _check_interval("FreeField high", 0.0, self.high)[1])

    levels = (0, 0, 0)

    def describe(self) -> str:
        """One line, in mT."""
        return f"|B| in [0, {1e3 * self.high:g}] mT, any direction"

    def decode(self, u: np.ndarray) -> np.ndarray:
        mag = interval_decode(u[..., 0], 0.0, self.high)
        return mag[..., None] * sphere_decode(u[..., 1], u[..., 2])

    def encode(self, b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, float)
        u_mag = interval_encode(np.linalg.norm(b, axis=-1), 0.0, self.high)
        return np.concatenate([u_mag[..., None], sphere_encode(b)], axis=-1)

    def vjp(self, u: np.ndarray, d_b: np.ndarray) -> np.ndarray:
        mag = interval_decode(u[..., 0], 0.0, self.high)
        d_u0 = 0.5 * self.high * np.sum(d_b * sphere_decode(u[..., 1], u[..., 2]), axis=-1)
        return np.concatenate([d_u0[..., None], _sphere_vjp(u[..., 1], u[..., 2], mag, d_b)], -1)


#: A per-segment magnetization domain.
Domain = Continuous | Discrete | Hybrid | Polar | Free3D
#: A field-step spec.
FieldSpec = FixedField | FieldAlong | FreeField


def _field_step(spec):
    """A field-step spec, or a bare 3-vector (T) read as a :class:`FixedField`."""
    if isinstance(spec, FieldSpec):
        return spec
    return FixedField(spec)


# --- the design space -----------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class DesignSpace:
    """Maps u in [-1, 1]^d to a :class:`Design` and back (rules in the module docstring).

    Args:
        n_elements: elements of the structure.
        segments: number of segments of consecutive elements (split as evenly as possible,
            earlier segments one element longer when it does not divide), or their sizes.
        magnetization: the per-segment domain: :class:`Continuous`, :class:`Discrete`,
            :class:`Hybrid` or :class:`Free3D`.
        fields: one spec per field step: :class:`FixedField`, :class:`FieldAlong`,
            :class:`FreeField`, or a bare (3,) vector in T (fixed).
        graded: shear modulus of each element from its |M| (paper Eq. 15), set as
            ``Design.shear_modulus``; otherwise the structure's moduli are used.
        element_map: the explicit element-to-segment map: per segment, the elements (any,
            not necessarily consecutive) it magnetizes. With it, ``segments`` is None or the
            segments' sizes, and every element is in exactly one segment or in ``inert``.
        inert: elements without design variables (rigid bodies): zero magnetization.
        rotations: (n_elements, 3, 3), turns each element's decoded magnetization, ``Q m``
            (the domain's m is in the frame of the beam an arm is a turned copy of); default
            none.
        turn_limits: (n_segments - 1,) rad in (0, π]: the angle coordinate of each segment
            after the first designs its *turn* from the one before, ``θ_k = θ_{k-1} +
            turn_limits[k - 1] u`` (labels ``seg{k}.turn``), so that no two neighbours differ by
            more than the limit (a magnetising template within its strain limit,
            :class:`hmenv.makeable.TemplateMade`); for a :class:`Hybrid` or :class:`Polar`
            domain on consecutive segments. Default None: every θ its own coordinate.

    Build a space over a structure's rods with :meth:`mapped`.
    """

    n_elements: int
    segments: int | Sequence[int] | None
    magnetization: Domain
    fields: Sequence
    graded: bool = False
    element_map: Sequence[npt.ArrayLike] | None = None
    inert: npt.ArrayLike = ()
    rotations: npt.ArrayLike | None = None
    turn_limits: npt.ArrayLike | None = None

    def __post_init__(self):
        n_el = self.n_elements
        if isinstance(n_el, bool) or not isinstance(n_el, int | np.integer) or n_el < 1:
            raise ValueError(f"n_elements: expected an int >= 1, got {n_el!r}")
        segs = self.segments
        groups = self._check_map(int(n_el))
        if groups is not None:
            sizes = tuple(len(g) for g in groups)
            if segs is not None and tuple(np.atleast_1d(segs)) != sizes:
                raise ValueError(
                    f"segments: expected None or the map's sizes {sizes}, got {segs!r}"
                )
        elif isinstance(segs, int | np.integer) and not isinstance(segs, bool):
            if not 1 <= segs <= n_el:
                raise ValueError(f"segments: expected 1..{n_el}, got {segs}")
            sizes = tuple(len(a) for a in np.array_split(np.arange(n_el), int(segs)))
        else:
            sizes = tuple(int(s) for s in segs)
            if not sizes or min(sizes) < 1 or sum(sizes) != n_el:
                raise ValueError(
                    f"segments: sizes must be >= 1 and add up to {n_el}, got {self.segments!r}"
                )
        if not isinstance(self.magnetization, Domain):
            raise ValueError(
                "magnetization: expected Continuous, Discrete, Hybrid, Polar or Free3D, "
                f"got {self.magnetization!r}"
            )
        fields = tuple(_field_step(f) for f in self.fields)
        if not fields:
            raise ValueError("fields: at least one field step is needed")
        object.__setattr__(self, "graded", boolean("graded", self.graded))
        if self.graded and self.magnetization.max_magnitude >= PARTICLE_MAGNETIZATION / 3.5:
            raise ValueError(
                "graded: |M| must stay below Mp / 3.5 = "
                f"{PARTICLE_MAGNETIZATION / 3.5:.0f} A/m for Eq. 15"
            )
        rotations = None
        if self.rotations is not None:
            rotations = finite_array("rotations", self.rotations, (n_el, 3, 3)).copy()
            if not np.allclose(
                np.einsum("eji,ejk->eik", rotations, rotations), np.eye(3), atol=1e-9
            ) or not np.allclose(np.linalg.det(rotations), 1.0, atol=1e-9):
                raise ValueError("rotations: expected proper rotation matrices")
            rotations.setflags(write=False)
        object.__setattr__(self, "n_elements", int(n_el))
        object.__setattr__(self, "segments", sizes)
        object.__setattr__(self, "turn_limits", self._check_turn_limits(len(sizes), groups))
        object.__setattr__(self, "fields", fields)
        object.__setattr__(self, "element_map", groups)
        object.__setattr__(self, "rotations", rotations)

    def _check_map(self, n_el: int) -> tuple[tuple[int, ...], ...] | None:
        """The element map as tuples, or ValueError naming the missing or repeated elements."""
        inert = [int(e) for e in np.asarray(self.inert, dtype=np.int64).ravel()]
        if self.element_map is None:
            if inert:
                raise ValueError("inert: needs an element_map")
            object.__setattr__(self, "inert", ())
            return None
        groups = tuple(
            tuple(int(e) for e in np.asarray(g, np.int64).ravel()) for g in self.element_map
        )
        if not groups or not all(groups):
            raise ValueError("element_map: expected a non-empty list of non-empty segments")
        listed = np.concatenate([np.array(inert, np.int64), *map(np.array, groups)])
        outside = sorted(set(listed[(listed < 0) | (listed >= n_el)].tolist()))
        counts = np.bincount(listed[(listed >= 0) & (listed < n_el)], minlength=n_el)
        missing, repeated = np.flatnonzero(counts == 0), np.flatnonzero(counts > 1)
        if outside or missing.size or repeated.size:
            raise ValueError(
                "element_map: every element must be in exactly one segment or in inert; "
                f"missing {missing.tolist()}, repeated {repeated.tolist()}, "
                f"out of range {outside}"
            )
        object.__setattr__(self, "inert", tuple(sorted(inert)))
        return groups

    def _check_turn_limits(self, n_segments: int, groups) -> tuple[float, ...] | None:
        """``turn_limits`` as a tuple, or ValueError naming it."""
        if self.turn_limits is None:
            return None
        if not isinstance(self.magnetization, Hybrid | Polar) or groups is not None:
            raise ValueError(
                "turn_limits: needs a Hybrid or Polar domain on consecutive segments, got "
                f"{type(self.magnetization).__name__}"
                + (" with an element_map" if groups is not None else "")
            )
        limits = finite_array("turn_limits", self.turn_limits, (n_segments - 1,))
        if np.any(limits <= 0) or np.any(limits > np.pi):
            raise ValueError(f"turn_limits: expected angles in (0, π] rad, got {limits.tolist()}")
        return tuple(float(v) for v in limits)

    @cached_property
    def _turn_matrix(self) -> np.ndarray:
        """(n_segments, n_segments): each segment's angle coordinate as decoded (θ = π (u + 1))
        from the designed ones (the first angle, then the turns)."""
        scale = np.concatenate([[1.0], np.asarray(self.turn_limits, float) / np.pi])
        return np.tril(np.ones((self.n_segments, self.n_segments))) * scale

    def _absolute(self, seg_u: np.ndarray) -> np.ndarray:
        """The per-segment coordinates (..., n_segments, k) with designed turns made angles."""
        if self.turn_limits is None:
            return seg_u
        out = seg_u.copy()
        out[..., 1] = seg_u[..., 1] @ self._turn_matrix.T
        return out

    @classmethod
    def mapped(
        cls,
        element_map: Sequence[npt.ArrayLike],
        n_elements: int,
        magnetization: Domain,
        fields: Sequence,
        *,
        inert: npt.ArrayLike = (),
        rotations: npt.ArrayLike | None = None,
        graded: bool = False,
    ) -> DesignSpace:
        """A space whose segment k magnetizes the elements ``element_map[k]`` (e.g. the same
        stretch of every arm of a robot); ``inert`` elements carry none (rigid bodies)."""
        return cls(n_elements, None, magnetization, fields, graded, element_map, inert, rotations)

    @property
    def segment_sizes(self) -> tuple[int, ...]:
        """Elements per segment (``segments`` as a tuple of sizes, as ``__post_init__`` sets)."""
        return cast(tuple[int, ...], self.segments)

    @property
    def n_segments(self) -> int:
        return len(self.segment_sizes)

    @property
    def n_steps(self) -> int:
        return len(self.fields)

    @cached_property
    def dimension(self) -> int:
        """d, the length of the design vector."""
        return len(self.levels)

    @cached_property
    def levels(self) -> np.ndarray:
        """(d,) int: k for a coordinate that decodes to one of k values, 0 if continuous."""
        per_seg = list(self.magnetization.levels) * self.n_segments
        levels = np.array(per_seg + [lv for f in self.fields for lv in f.levels], dtype=np.int64)
        levels.setflags(write=False)
        return levels

    @property
    def labels(self) -> tuple:
        """(d,) names of the coordinates, e.g. ``"seg3.theta"``, ``"B1.B"``."""
        seg = [
            f"seg{i}.{'turn' if lab == 'theta' and i and self.turn_limits else lab}"
            for i in range(self.n_segments)
            for lab in self.magnetization.labels
        ]
        return tuple(seg + [f"B{k}.{lab}" for k, f in enumerate(self.fields) for lab in f.labels])

    def element_segment(self) -> np.ndarray:
        """(n_elements,) int, the segment of each element (-1 for an inert one)."""
        return self._element_segment.copy()

    @cached_property
    def _element_segment(self) -> np.ndarray:
        if self.element_map is None:
            return np.repeat(np.arange(self.n_segments), self.segment_sizes)
        out = np.full(self.n_elements, -1, np.int64)
        for k, group in enumerate(self.element_map):
            out[np.asarray(group, np.int64)] = k
        return out

    def clip(self, u: npt.ArrayLike, name: str = "u", batched: bool = False) -> np.ndarray:
        """``u`` as a float64 copy clipped to [-1, 1]: shape (d,), or (n, d) if ``batched``.

        Raises ValueError naming ``name`` if u is not numeric, has the wrong shape or holds NaN.
        """
        arr = real_array(name, u)  # text and complex values are refused
        d = self.dimension
        ok = arr.ndim == 2 and arr.shape[1] == d if batched else arr.shape == (d,)
        if not ok:
            want = f"(n, {d})" if batched else f"({d},)"
            raise ValueError(f"{name}: expected shape {want}, got {arr.shape}")
        if np.isnan(arr).any():
            raise ValueError(f"{name}: contains NaN")
        return np.clip(arr, -1.0, 1.0, out=arr)

    def decode_arrays(self, u: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Decode a population without building Designs.

        ``u``: (n, d). Returns magnetization (n, n_elements, 3) A/m, fields (n, n_steps, 3) T
        and shear modulus (n, n_elements) Pa, or None when not graded.
        """
        return self.decode_clipped(self.clip(u, "u", batched=True))

    def decode_clipped(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """:meth:`decode_arrays` of ``u`` that :meth:`clip` (``batched``) has made already:
        (n, d) float64 in [-1, 1], not checked again."""
        n, k = u.shape[0], len(self.magnetization.levels)
        n_mag = k * self.n_segments
        seg_u = self._absolute(u[:, :n_mag].reshape(n, self.n_segments, k))
        seg_m = self.magnetization.decode(seg_u)
        seg_m = np.concatenate([seg_m, np.zeros((n, 1, 3))], axis=1)  # index -1: inert
        mag = seg_m[:, self._element_segment]
        if self.rotations is not None:
            mag = np.einsum("eij,nej->nei", np.asarray(self.rotations), mag)
        fields, start = np.empty((n, self.n_steps, 3)), n_mag
        for j, spec in enumerate(self.fields):
            fields[:, j] = spec.decode(u[:, start : start + len(spec.levels)])
            start += len(spec.levels)
        g = graded_shear_modulus(np.linalg.norm(mag, axis=-1)) if self.graded else None
        return mag, fields, g

    def decode_vjp(
        self,
        u: npt.ArrayLike,
        d_magnetization: np.ndarray,
        d_fields: np.ndarray,
        d_shear_modulus: np.ndarray | None = None,
    ) -> np.ndarray:
        """dL/du (d,) at u (d,) from dL/d(Design): the chain rule through :meth:`decode`.

        ``d_magnetization`` (n_elements, 3) per A/m, ``d_fields`` (n_steps, 3) per T,
        ``d_shear_modulus`` (n_elements,) per Pa (used where the space is ``graded``), e.g.
        the fields of :class:`hmenv.DesignGradient`. Set coordinates (|M| levels, discrete M)
        are piecewise constant and get 0: :meth:`relaxed` gives the space in which they move.
        """
        u = self.clip(u, "u")
        mag, _, _ = self.decode_arrays(u[None])
        k = len(self.magnetization.levels)
        n_mag = k * self.n_segments
        seg = self.element_segment()
        d_mag_abs = np.zeros(self.n_elements)
        if self.graded:
            d_mag_abs = d_shear_modulus * graded_shear_modulus_slope(
                np.linalg.norm(mag[0], axis=-1)
            )
        d_m = np.asarray(d_magnetization, float)
        if self.rotations is not None:  # M_e = Q_e M_segment
            d_m = np.einsum("eji,ej->ei", np.asarray(self.rotations), d_m)
        active = seg >= 0  # inert elements carry no design variable
        seg_dm = np.zeros((self.n_segments, 3))
        seg_dabs = np.zeros(self.n_segments)
        np.add.at(seg_dm, seg[active], d_m[active])
        np.add.at(seg_dabs, seg[active], d_mag_abs[active])
        seg_u = self._absolute(u[:n_mag].reshape(self.n_segments, k))
        d_seg = self.magnetization.vjp(seg_u, seg_dm, seg_dabs)
        if self.turn_limits is not None:
            d_seg[:, 1] = self._turn_matrix.T @ d_seg[:, 1]
        parts = [d_seg]
        start = n_mag
        for j, spec in enumerate(self.fields):
            parts.append(spec.vjp(u[start : start + len(spec.levels)], d_fields[j]))
            start += len(spec.levels)
        return np.concatenate([p.ravel() for p in parts])

    def _turns(self, seg_u: np.ndarray) -> np.ndarray:
        """Absolute per-segment coordinates (n_segments, 2) with the angles made turns: the
        unmagnetised segments' angles interpolated as a template's, each turn clipped to its
        limit."""
        out = seg_u.copy()
        magnitude = np.linalg.norm(self.magnetization.decode(seg_u), axis=-1)
        theta = np.where(magnitude > 0, angle_decode(seg_u[:, 1]), np.nan)
        directions = template_directions(theta[None])[0][0]
        out[0, 1] = angle_encode(directions[0])
        out[1:, 1] = np.clip(np.diff(directions) / np.asarray(self.turn_limits), -1.0, 1.0)
        return out

    def relaxed(self) -> DesignSpace:
        """The space with every set coordinate made continuous (Discrete -> Continuous between
        its extreme values, Hybrid -> :class:`Polar`), for gradient methods; a relaxed design
        goes back by ``encode(relaxed.decode(u))``, which snaps to the nearest levels."""
        domain = self.magnetization
        if isinstance(domain, Discrete | Hybrid):
            domain = domain.relaxed()
        return dataclasses.replace(self, magnetization=domain)

    def decode_batch(self, u: npt.ArrayLike) -> list[Design]:
        """(n, d) -> n Designs (their arrays checked together, as a :class:`DesignBatch`)."""
        return list(DesignBatch(*self.decode_arrays(u)))

    def decode(self, u: npt.ArrayLike) -> Design:
        """(d,) -> one Design."""
        return DesignBatch(*self.decode_clipped(self.clip(u, "u")[None]))[0]

    def encode(self, design: Design) -> np.ndarray:
        """(d,) coordinates of ``design`` (projected onto the space, see the module docstring)."""
        if design.magnetization.shape[0] != self.n_elements:
            raise ValueError(
                f"design: magnetization has {design.magnetization.shape[0]} elements, "
                f"the space {self.n_elements}"
            )
        if design.n_steps != self.n_steps:
            raise ValueError(f"design: has {design.n_steps} field steps, the space {self.n_steps}")
        m = np.asarray(design.magnetization, float)
        if self.rotations is not None:
            m = np.einsum(
                "eji,ej->ei", np.asarray(self.rotations), m
            )  # back into the domain's frame
        seg = self.element_segment()
        seg_m = np.zeros((self.n_segments + 1, 3))
        np.add.at(seg_m, seg, m)  # index -1 collects the inert elements, dropped below
        seg_m = seg_m[:-1] / np.asarray(self.segments, float)[:, None]
        seg_u = self.magnetization.encode(seg_m)
        if self.turn_limits is not None:
            seg_u = self._turns(seg_u)
        parts = [seg_u.ravel()]
        parts += [spec.encode(b) for spec, b in zip(self.fields, design.fields, strict=True)]
        return np.concatenate(parts)
