"""Structures of hard-magnetic rods: a graph of nodes and elements, sections, materials, clamps.

A :class:`Structure` holds only primary data (reference geometry, section sides, moduli, clamps).
Stiffnesses are derived on demand by :meth:`Structure.element_properties`, never stored.
All values are SI: metres, pascals.

Networks. Several rods may share nodes: a node's rotation is shared by every element at it, so
a shared node is a rigid joint. :func:`network` joins straight :class:`Rod` pieces at coincident
nodes and clamps any of them. A rigid, non-magnetic body (a swimmer's body, a gripper's ring) is
modelled by elements with a large ``rigidity`` factor, which multiplies every stiffness of the
element (and, in the explicit solver, its mass and rotary inertia, so that its vibration
frequencies and hence the critical time step are those of the unscaled element). Such a body
deforms by ``1 / rigidity`` of what the unscaled elements would: with the default
:data:`RIGID` = 1e6, the swimmer of :func:`hmenv.robots.swimmer` (body bars 4 times as thick as
its tentacles, held at its centre) moves its tentacle tips by 3e-9 L against ideally rigid
roots. Much larger factors gain nothing and lose precision to round-off.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .layout import (
    P_AREA,
    P_EA,
    P_EI2,
    P_EI3,
    P_GJ,
    P_LENGTH,
    P_SHEAR,
    PROPERTY_COLUMNS,
    STIFFNESS_COLUMNS,
)
from .materials import DEFAULT_POISSON_RATIO, young_modulus
from .validation import bounded, bounded_array, count, finite_array, per_element, positive

#: Shear stiffness of the Kirchhoff (no-shear) penalty, as a multiple of EA. Under couples alone
#: (every uniform-field case) the shear force vanishes and the penalty changes nothing; where shear
#: forces exist, the residual shear compliance is below the Timoshenko one (EA > 3.6 kappa G A).
KIRCHHOFF_PENALTY = 1.0
#: Default rigidity factor of the elements of a rigid body (see the module docstring).
RIGID = 1e6


#: The per-element inputs of a Structure and the :data:`~hmenv.validation.RANGES` they lie in.
_RANGED = (
    ("width", "length"),
    ("thickness", "length"),
    ("shear_modulus", "shear_modulus"),
    ("poisson_ratio", "poisson_ratio"),
    ("rigidity", "rigidity"),
)


def _per_element(name: str, value: npt.ArrayLike, n_elements: int, key: str) -> np.ndarray:
    """:func:`~hmenv.validation.per_element` within ``RANGES[key]``."""
    return bounded_array(name, per_element(name, value, n_elements), key)


def saint_venant_torsion_constant(width: npt.ArrayLike, thickness: npt.ArrayLike) -> np.ndarray:
    """Torsion constant J (m^4) of a solid rectangle, a >= b its sides (Roark's formula).

    ``J = a b^3 [1/3 - 0.21 (b/a) (1 - (b/a)^4 / 12)]``; a square gives J = 0.1408 a^4
    (exact: 0.1406 a^4).
    """
    a = np.maximum(width, thickness)
    b = np.minimum(width, thickness)
    r = b / a
    return a * b**3 * (1.0 / 3.0 - 0.21 * r * (1.0 - r**4 / 12.0))


@dataclass(frozen=True, eq=False)
class Structure:
    """A network of straight two-node rod elements.

    Attributes (n = number of nodes, e = number of elements):
        nodes: (n, 3) m, reference positions.
        elements: (e, 2) int, node indices (start, end) of each element.
        frames: (e, 3, 3) reference directors of each element as columns: d1 along the element
            (start to end), d2 across the width, d3 across the thickness.
        width, thickness: (e,) m, rectangular section sides along d2 and d3.
        shear_modulus: (e,) Pa.
        poisson_ratio: (e,) dimensionless; E = 2 (1 + nu) G.
        clamped: (c,) int, nodes whose position and rotation are held at the reference.
        torsion: "saint-venant" (default, the rectangle's torsion constant) or "polar"
            (the paper's Eq. 4, I1 = I2 + I3, for comparison).
        rigidity: (e,) dimensionless factor (default 1) on every stiffness of an element, and
            on its mass in the explicit solver; a large value (:data:`RIGID`) makes the element
            part of a rigid body.
        pinned: (p,) int, nodes whose position is held at the reference while they turn freely
            (a pin joint; a node both clamped and pinned is clamped).

    The constructor takes array-likes (scalars for the per-element values); every attribute is
    then a read-only array of the shape above.
    Lengths (of elements, widths, thicknesses), moduli, Poisson's ratios and rigidities must
    lie in their :data:`~hmenv.validation.RANGES`, else ValueError naming the argument.
    """

    nodes: np.ndarray
    elements: np.ndarray
    frames: np.ndarray
    width: np.ndarray
    thickness: np.ndarray
    shear_modulus: np.ndarray
    poisson_ratio: np.ndarray
    clamped: np.ndarray
    torsion: str = "saint-venant"
    rigidity: np.ndarray = field(default_factory=lambda: np.array(1.0))
    pinned: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64))

    if TYPE_CHECKING:

        def __init__(
            self,
            nodes: npt.ArrayLike,
            elements: npt.ArrayLike,
            frames: npt.ArrayLike,
            width: npt.ArrayLike,
            thickness: npt.ArrayLike,
            shear_modulus: npt.ArrayLike,
            poisson_ratio: npt.ArrayLike,
            clamped: npt.ArrayLike,
            torsion: str = "saint-venant",
            rigidity: npt.ArrayLike = 1.0,
            pinned: npt.ArrayLike = (),
        ) -> None: ...

    def __post_init__(self) -> None:
        nodes = finite_array("nodes", self.nodes, (None, 3))
        elements = finite_array("elements", self.elements, (None, 2), dtype=np.int64)
        n_el = elements.shape[0]
        if n_el == 0:
            raise ValueError("elements: a structure needs at least one element")
        if elements.min() < 0 or elements.max() >= nodes.shape[0]:
            raise ValueError("elements: node index out of range")
        if np.any(elements[:, 0] == elements[:, 1]):
            raise ValueError("elements: an element joins a node to itself")
        frames = finite_array("frames", self.frames, (n_el, 3, 3))
        if not np.allclose(np.einsum("eji,ejk->eik", frames, frames), np.eye(3), atol=1e-9):
            raise ValueError("frames: each element frame must be orthonormal")
        if not np.allclose(np.linalg.det(frames), 1.0, atol=1e-9):
            raise ValueError("frames: each element frame must be right-handed")
        chord = nodes[elements[:, 1]] - nodes[elements[:, 0]]
        length = np.linalg.norm(chord, axis=1)
        if np.any(length <= 0):
            raise ValueError("nodes: an element has zero length")
        if not np.allclose(chord / length[:, None], frames[:, :, 0], atol=1e-9):
            raise ValueError("frames: d1 (first column) must point along each element")
        clamped = _node_set("clamped", self.clamped, nodes.shape[0])
        pinned = _node_set("pinned", self.pinned, nodes.shape[0])
        if self.torsion not in ("saint-venant", "polar"):
            raise ValueError(f"torsion: expected 'saint-venant' or 'polar', got {self.torsion!r}")
        bounded_array("element lengths", length, "length")
        values = {
            "nodes": nodes,
            "elements": elements,
            "frames": frames,
            **{key: _per_element(key, getattr(self, key), n_el, unit) for key, unit in _RANGED},
            "clamped": clamped,
            "pinned": pinned,
        }
        for key, val in values.items():
            val.setflags(write=False)
            object.__setattr__(self, key, val)

    def __setstate__(self, state: dict[str, Any]) -> None:
        # Unpickled arrays come back writable; freeze them again so that the kernels see the
        # same array types as before (numba compiles one version per type).
        for val in state.values():
            if isinstance(val, np.ndarray):
                val.setflags(write=False)
        self.__dict__.update(state)

    @property
    def n_nodes(self) -> int:
        return self.nodes.shape[0]

    @property
    def n_elements(self) -> int:
        return self.elements.shape[0]

    def element_lengths(self) -> np.ndarray:
        """(e,) m, reference element lengths."""
        return self._section[0].copy()

    @cached_property
    def _section(self) -> tuple[np.ndarray, ...]:
        """(lengths, area, I2, I3, J) per element (m, m^2, m^4): the geometry that
        :meth:`element_properties` scales by the moduli, made once (structures are immutable)."""
        chord = self.nodes[self.elements[:, 1]] - self.nodes[self.elements[:, 0]]
        w, h = self.width, self.thickness
        i2 = w * h**3 / 12.0  # bending about d2 (the width axis)
        i3 = h * w**3 / 12.0
        j = i2 + i3 if self.torsion == "polar" else saint_venant_torsion_constant(w, h)
        return np.linalg.norm(chord, axis=1), w * h, i2, i3, j

    def element_properties(self, shear_modulus: npt.ArrayLike | None = None) -> np.ndarray:
        """(e, 7) float64 per-element constants for the kernels, columns :data:`PROPERTY_COLUMNS`.

        ``shear_modulus`` (e,) Pa overrides the structure's (graded designs, paper Eq. 15).
        """
        g = self.shear_modulus if shear_modulus is None else np.asarray(shear_modulus, float)
        e_mod = young_modulus(g, self.poisson_ratio)
        lengths, area, i2, i3, j = self._section
        props = np.empty((self.n_elements, len(PROPERTY_COLUMNS)))
        props[:, P_LENGTH] = lengths
        props[:, P_EA] = e_mod * area
        props[:, P_GJ] = g * j
        props[:, P_EI2] = e_mod * i2
        props[:, P_EI3] = e_mod * i3
        props[:, P_SHEAR] = KIRCHHOFF_PENALTY * e_mod * area
        props[:, STIFFNESS_COLUMNS] *= self.rigidity[:, None]
        props[:, P_AREA] = area
        props.setflags(write=False)  # kernels are compiled for read-only inputs
        return props

    def moved(
        self, rotation: npt.ArrayLike | None = None, offset: npt.ArrayLike | None = None
    ) -> Structure:
        """A copy turned by ``rotation`` (3, 3) about the origin, then shifted by ``offset``
        (3,) m: nodes ``Q X + offset``, frames ``Q E``. Design vectors turn with it: the
        magnetization (e, 3) becomes ``M Q^T``."""
        q = np.eye(3) if rotation is None else _rotation("rotation", rotation)
        shift = np.zeros(3) if offset is None else finite_array("offset", offset, (3,))
        return Structure(
            nodes=self.nodes @ q.T + shift,
            elements=self.elements,
            frames=np.einsum("ij,ejk->eik", q, self.frames),
            width=self.width,
            thickness=self.thickness,
            shear_modulus=self.shear_modulus,
            poisson_ratio=self.poisson_ratio,
            clamped=self.clamped,
            pinned=self.pinned,
            torsion=self.torsion,
            rigidity=self.rigidity,
        )


def _node_set(name: str, value: npt.ArrayLike, n_nodes: int) -> np.ndarray:
    """Sorted unique node indices (k,) int64 from ``value``; ValueError naming ``name``."""
    nodes = np.unique(finite_array(name, value, (None,), dtype=np.int64))
    if nodes.size and (nodes.min() < 0 or nodes.max() >= n_nodes):
        raise ValueError(f"{name}: node index out of range")
    return nodes


def _rotation(name: str, value: npt.ArrayLike) -> np.ndarray:
    q = finite_array(name, value, (3, 3))
    if not np.allclose(q.T @ q, np.eye(3), atol=1e-9) or np.linalg.det(q) < 0:
        raise ValueError(f"{name}: expected a proper rotation matrix (orthonormal, det +1)")
    return q


def rotation_about(axis: npt.ArrayLike, angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` (rad, right-handed) about ``axis`` (3,), Rodrigues' formula."""
    k = finite_array("axis", axis, (3,))
    norm = np.linalg.norm(k)
    if norm == 0:
        raise ValueError("axis: must be a nonzero vector")
    k = k / norm
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * kx + (1.0 - np.cos(angle)) * kx @ kx


def element_frame(direction: npt.ArrayLike, width_axis: npt.ArrayLike | None = None) -> np.ndarray:
    """(3, 3) directors as columns: d1 along ``direction``, d2 the part of ``width_axis`` normal
    to it (default +y, or -x for a rod along y), d3 = d1 x d2."""
    d1 = finite_array("direction", direction, (3,))
    if np.linalg.norm(d1) == 0:
        raise ValueError("direction: must be a nonzero vector")
    d1 = d1 / np.linalg.norm(d1)
    if width_axis is None:
        width_axis = (0.0, 1.0, 0.0) if abs(d1[1]) < 0.9 else (-1.0, 0.0, 0.0)
    w = finite_array("width_axis", width_axis, (3,))
    d2 = w - (w @ d1) * d1
    if np.linalg.norm(d2) < 1e-9 * max(float(np.linalg.norm(w)), 1e-300):
        raise ValueError("width_axis: must not be parallel to the rod")
    d2 /= np.linalg.norm(d2)
    return np.stack([d1, d2, np.cross(d1, d2)], axis=1)


@dataclass(frozen=True, eq=False)
class Rod:
    """A straight rod of a :func:`network`, from ``start`` to ``end`` (m) in equal elements.

    Attributes:
        start, end: (3,) m. n_elements: >= 1.
        width, thickness: m, section sides along d2 and d3. shear_modulus: Pa.
        width_axis: (3,) direction of d2 (its part normal to the rod); default as in
            :func:`element_frame`.
        rigidity: stiffness factor (:class:`Structure`); :data:`RIGID` for a rigid body.
    """

    start: npt.ArrayLike
    end: npt.ArrayLike
    n_elements: int
    width: float
    thickness: float
    shear_modulus: float
    width_axis: npt.ArrayLike | None = None
    rigidity: float = 1.0

    def nodes(self) -> np.ndarray:
        """(n_elements + 1, 3) m, equally spaced from start to end."""
        n = count("n_elements", self.n_elements)
        a = finite_array("start", self.start, (3,))
        b = finite_array("end", self.end, (3,))
        return a + np.linspace(0.0, 1.0, n + 1)[:, None] * (b - a)

    def frame(self) -> np.ndarray:
        """(3, 3) the directors of every element of the rod."""
        chord = finite_array("end", self.end, (3,)) - finite_array("start", self.start, (3,))
        return element_frame(chord, self.width_axis)


@dataclass(frozen=True, eq=False)
class Network:
    """A structure built from rods, with where each rod went.

    Attributes:
        structure: the :class:`Structure`.
        rod_elements: per rod, (n_elements,) int, its elements from start to end.
        rod_nodes: per rod, (n_elements + 1,) int, its nodes from start to end.
    """

    structure: Structure
    rod_elements: tuple[np.ndarray, ...]
    rod_nodes: tuple[np.ndarray, ...]


def network(
    rods: Iterable[Rod],
    clamped: npt.ArrayLike = (),
    *,
    pinned: npt.ArrayLike = (),
    poisson_ratio: npt.ArrayLike = DEFAULT_POISSON_RATIO,
    torsion: str = "saint-venant",
    tolerance: float = 1e-6,
) -> Network:
    """Join straight rods into one structure: nodes closer than ``tolerance`` times the
    shortest element merge into one (a rigid joint).

    Args:
        rods: a sequence of :class:`Rod`; the elements follow in rod order.
        clamped: points (c, 3) m to clamp; each must be a node.
        pinned: points (p, 3) m held in place but free to turn (pin joints); each a node.
        poisson_ratio, torsion: as in :class:`Structure`.
        tolerance: fraction of the shortest element length within which nodes coincide.
    """
    rods = list(rods)
    if not rods or not all(isinstance(r, Rod) for r in rods):
        raise ValueError("rods: expected a non-empty sequence of Rod")
    pieces = [r.nodes() for r in rods]
    shortest = min(np.linalg.norm(p[1] - p[0]) for p in pieces)
    if shortest <= 0:
        raise ValueError("rods: a rod has zero length")
    tol = float(positive("tolerance", tolerance)) * shortest
    points: list[np.ndarray] = []
    rod_nodes: list[np.ndarray] = []
    elements: list[np.ndarray] = []
    frames: list[np.ndarray] = []
    for rod, pts in zip(rods, pieces, strict=True):
        index = np.array([_node_index(points, p, tol) for p in pts])
        rod_nodes.append(index)
        elements.append(np.stack([index[:-1], index[1:]], axis=1))
        frames.append(np.repeat(rod.frame()[None], len(pts) - 1, axis=0))
    nodes = np.array(points)
    clamps = _nodes_at("clamped", clamped, nodes, tol)
    pins = _nodes_at("pinned", pinned, nodes, tol)

    def each(attr: str) -> np.ndarray:
        return np.concatenate([np.full(r.n_elements, float(getattr(r, attr))) for r in rods])

    structure = Structure(
        nodes=nodes,
        elements=np.concatenate(elements),
        frames=np.concatenate(frames),
        width=each("width"),
        thickness=each("thickness"),
        shear_modulus=each("shear_modulus"),
        poisson_ratio=poisson_ratio,
        clamped=clamps,
        torsion=torsion,
        rigidity=each("rigidity"),
        pinned=pins,
    )
    counts = np.cumsum([0] + [r.n_elements for r in rods])
    rod_elements = tuple(np.arange(a, b) for a, b in zip(counts[:-1], counts[1:], strict=True))
    return Network(structure, rod_elements, tuple(rod_nodes))


def _nodes_at(name: str, points: npt.ArrayLike, nodes: np.ndarray, tol: float) -> np.ndarray:
    """(k,) int64 indices of the nodes (n, 3) within ``tol`` m of each of ``points`` (k, 3) m."""
    xyz = finite_array(name, points, dtype=float)
    if xyz.size % 3:
        raise ValueError(f"{name}: expected points of shape (k, 3), got {xyz.shape}")
    found = []
    for p in xyz.reshape(-1, 3):
        dist = np.linalg.norm(nodes - p, axis=1)
        if dist.min() > tol:
            raise ValueError(f"{name}: no node at {p.tolist()} m")
        found.append(int(np.argmin(dist)))
    return np.array(found, np.int64)


def _node_index(nodes: list[np.ndarray], point: np.ndarray, tol: float) -> int:
    """Index of the node of the list ``nodes`` within ``tol`` of ``point``, appended if none."""
    if nodes:
        dist = np.linalg.norm(np.asarray(nodes) - point, axis=1)
        i = int(np.argmin(dist))
        if dist[i] <= tol:
            return i
    nodes.append(point)
    return len(nodes) - 1


class Beam(Structure):
    """A single straight rod (a chain of elements); build one with :meth:`Beam.cantilever`."""

    @classmethod
    def cantilever(
        cls,
        length: float,
        width: npt.ArrayLike,
        thickness: npt.ArrayLike,
        n_elements: int,
        shear_modulus: npt.ArrayLike,
        poisson_ratio: npt.ArrayLike = DEFAULT_POISSON_RATIO,
        torsion: str = "saint-venant",
    ) -> Beam:
        """A cantilever along +x clamped at the origin, width along y, thickness along z.

        Args:
            length: m. width, thickness: m, scalars or one value per element.
            n_elements: number of equal elements (>= 1).
            shear_modulus: Pa, a scalar or one value per element.
            poisson_ratio: dimensionless, default 0.5 (incompressible, E = 3 G).
            torsion: "saint-venant" or "polar" (see :class:`Structure`).
        """
        length = bounded("length", length)
        n = count("n_elements", n_elements)
        x = np.linspace(0.0, length, n + 1)
        nodes = np.zeros((n + 1, 3))
        nodes[:, 0] = x
        elements = np.stack([np.arange(n), np.arange(1, n + 1)], axis=1)
        frames = np.repeat(np.eye(3)[None], n, axis=0)
        return cls(
            nodes=nodes,
            elements=elements,
            frames=frames,
            width=width,
            thickness=thickness,
            shear_modulus=shear_modulus,
            poisson_ratio=poisson_ratio,
            clamped=np.array([0]),
            torsion=torsion,
        )

    @property
    def length(self) -> float:
        """m, total reference length."""
        return float(self.element_lengths().sum())
