"""Target shapes: curves from the clamp, sampled at equal arc length (docs/model.md, "Conventions").

The paper gives its targets as formulas in millimetres (``z = 0.03 x^2``). Every function here
takes such a formula, with ``unit`` the size of one formula unit in metres (1e-3 by default), and
returns the N+1 target nodes in metres: node i lies at arc length ``i L / N`` from the clamp,
measured along the curve. Planar targets lie in the x-z plane (y = 0).

The curve specs that tasks take: :class:`Graph` (``z = f(x)``, sampled by :func:`graph`),
:class:`Parametric`, :class:`Arc` (circle arcs, through the parametric form) and
:class:`Points` (a polyline); :func:`sample_targets` draws random ones.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .formula import Formula
from .validation import count, finite_array, positive

MM = 1e-3
#: A polyline target may be this fraction shorter than the beam: it is extended along its last
#: chord (measured nodes of a beam are: their chords are shorter than its arc).
SHORT_POLYLINE = 0.05
#: Random target families of :func:`sample_targets`.
FAMILIES = ("parabola", "cosine", "sine", "arc")
_DENSE = 4001  # points of the dense polyline used to measure arc length


def resample_polyline(points: npt.ArrayLike, length: float, n_elements: int) -> np.ndarray:
    """(n_elements + 1, 3) m: nodes at equal arc length ``length / n_elements`` along ``points``.

    ``points`` is a (K, 3) polyline in metres starting at the clamp. One up to
    :data:`SHORT_POLYLINE` shorter than ``length`` is extended along its last chord; a shorter
    one is refused.
    """
    pts = finite_array("points", points, (None, 3))
    if pts.shape[0] < 2:
        raise ValueError("points: a curve needs at least two points")
    pts = _extended(pts, float(positive("length", length)))
    s, s_nodes = _arc_lengths(pts, length, n_elements)
    return np.stack([np.interp(s_nodes, s, pts[:, k]) for k in range(3)], axis=1)


def _extended(pts: np.ndarray, length: float) -> np.ndarray:
    """``pts`` with its last point moved out along the last chord until the polyline is
    ``length`` long, where it is shorter by at most :data:`SHORT_POLYLINE`."""
    chords = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    short = length - chords.sum()
    if short <= 0.0 or short > SHORT_POLYLINE * length or chords[-1] == 0.0:
        return pts
    out = pts.copy()
    out[-1] += (pts[-1] - pts[-2]) * (short / chords[-1])
    return out


def _arc_lengths(pts, length, n_elements):
    """Arc length (K,) m at each point of the polyline ``pts`` (K, 3) m, and the nodes' arc
    lengths (n_elements + 1,) m; ValueError if the polyline is shorter than ``length``."""
    length = float(positive("length", length))
    n_elements = count("n_elements", n_elements)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] < length * (1.0 - 1e-6):
        raise ValueError(
            f"points: the curve is {s[-1] * 1e3:.4g} mm long, shorter than the beam "
            f"({length * 1e3:.4g} mm)"
        )
    s_nodes = np.linspace(0.0, length, n_elements + 1)
    s_nodes[-1] = min(s_nodes[-1], s[-1])
    return s, s_nodes


def _check_callable(name: str, value: object) -> None:
    if not callable(value):
        raise ValueError(f"{name}: expected a function, got {type(value).__name__}")


def parametric(
    curve: Callable,
    t_end: float,
    length: float,
    n_elements: int,
    unit: float = MM,
    plane: str = "xz",
) -> np.ndarray:
    """Target nodes of a parametric curve ``curve(t) -> (a, b)`` for t in [0, t_end].

    ``(a, b)`` are the in-plane coordinates in formula units (``plane="xz"``: a = x, b = z).
    The curve must start at the clamp and be at least ``length`` long.
    """
    _check_callable("curve", curve)
    t = np.linspace(0.0, float(t_end), _DENSE)
    a, b = (np.asarray(c, float) * unit for c in curve(t))
    s, s_nodes = _arc_lengths(_embed(a, b, plane), length, n_elements)
    # The nodes' parameters from a dense polyline, then the curve itself at them: the nodes lie
    # on the curve exactly, at arc lengths within ~1e-7 of equal spacing.
    a, b = (np.asarray(c, float) * unit for c in curve(np.interp(s_nodes, s, t)))
    return _embed(a, b, plane)


def graph(
    func: Callable,
    length: float,
    n_elements: int,
    unit: float = MM,
    axis: str = "x",
    plane: str = "xz",
) -> np.ndarray:
    """Target nodes of a graph ``b = func(a)`` from a = 0, e.g. ``z = 0.03 x^2`` (axis="x").

    ``axis="z"`` reads the formula as ``x = func(z)`` instead. The range of a is extended until
    the curve is as long as the beam.
    """
    _check_callable("func", func)
    if axis not in ("x", "z"):
        raise ValueError(f"axis: expected 'x' or 'z', got {axis!r}")
    a_end = float(length) / unit
    for _ in range(60):
        a = np.linspace(0.0, a_end, _DENSE)
        b = np.asarray(func(a), float)
        if not np.all(np.isfinite(b)):
            raise ValueError("func: the curve is undefined (NaN) before it reaches the beam length")
        pts = (
            _embed(a * unit, b * unit, plane) if axis == "x" else _embed(b * unit, a * unit, plane)
        )
        if np.linalg.norm(np.diff(pts, axis=0), axis=1).sum() >= length:
            s, s_nodes = _arc_lengths(pts, length, n_elements)
            a_nodes = np.interp(s_nodes, s, a)  # then on the curve exactly (as in parametric)
            b_nodes = np.asarray(func(a_nodes), float)
            if axis == "x":
                return _embed(a_nodes * unit, b_nodes * unit, plane)
            return _embed(b_nodes * unit, a_nodes * unit, plane)
        a_end *= 1.5
    raise ValueError("func: the curve never reaches the beam length")


def _embed(a, b, plane):
    pts = np.zeros((a.shape[0], 3))
    if plane == "xz":
        pts[:, 0], pts[:, 2] = a, b
    elif plane == "xy":
        pts[:, 0], pts[:, 1] = a, b
    else:
        raise ValueError(f"plane: expected 'xz' or 'xy', got {plane!r}")
    return pts


# --- target curves --------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Graph:
    """A graph ``b = func(a)`` in formula units (mm), from a = 0: ``Graph("0.03 * x**2")``.

    ``func`` is a formula in the graph's variable (:class:`hmenv.formula.Formula`) or a Python
    function. ``axis="z"`` reads it as ``x = func(z)``.
    """

    func: Callable | str
    axis: str = "x"
    unit: float = MM

    def __post_init__(self):
        if isinstance(self.func, str):
            object.__setattr__(self, "func", Formula(self.func, self.axis, "func"))

    def nodes(self, length: float, n_elements: int) -> np.ndarray:
        func = self.func
        assert callable(func)  # a formula's text became a Formula in __post_init__
        return graph(func, length, n_elements, unit=self.unit, axis=self.axis)


@dataclass(frozen=True, eq=False)
class Parametric:
    """A curve ``curve(t) -> (x, z)`` in formula units (mm) for t in [0, t_end]; starts at 0.

    ``curve`` is a Python function, or a pair of formulas in t, ``("t", "0.1 * t**2")``.
    """

    curve: Callable | tuple[str, str]
    t_end: float
    unit: float = MM

    def __post_init__(self):
        if isinstance(self.curve, tuple | list):
            object.__setattr__(self, "curve", FormulaCurve(*self.curve))

    def nodes(self, length: float, n_elements: int) -> np.ndarray:
        curve = self.curve
        assert callable(curve)  # formulas' texts became a FormulaCurve in __post_init__
        return parametric(curve, self.t_end, length, n_elements, unit=self.unit)


@dataclass(frozen=True)
class Arc:
    """A circle arc from the clamp in the x-z plane, sampled through its parametric form.

    ``radius`` in formula units (mm): > 0 turns counterclockwise (from +x towards +z), < 0
    clockwise. ``start_angle``: the tangent at the clamp, degrees from +x towards +z.
    Table 3's semicircle ``x = sqrt(R² - (z - R)²)`` is ``Arc(R)``; Table 5's
    ``z = sqrt(R² - (x - R)²)`` is ``Arc(-R, start_angle=90)``.
    """

    radius: float
    start_angle: float = 0.0
    unit: float = MM

    def point(self, s: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(x, z) in formula units at arc length s (formula units) from the clamp."""
        r, a = float(self.radius), np.radians(self.start_angle)
        return r * (np.sin(a + s / r) - np.sin(a)), r * (np.cos(a) - np.cos(a + s / r))

    def nodes(self, length: float, n_elements: int) -> np.ndarray:
        if not np.isfinite(self.radius) or self.radius == 0:
            raise ValueError(f"radius: expected a finite nonzero radius, got {self.radius}")
        t_end = 1.05 * length / self.unit  # a little past the beam's length
        return parametric(self.point, t_end, length, n_elements, unit=self.unit)


@dataclass(frozen=True, eq=False)
class Points:
    """A polyline from the clamp: (K, 2) x-z pairs or (K, 3) points, in ``unit`` (mm)."""

    points: np.ndarray
    unit: float = MM

    def nodes(self, length: float, n_elements: int) -> np.ndarray:
        pts = finite_array("points", self.points) * self.unit
        if pts.ndim == 2 and pts.shape[1] == 2:
            pts = np.stack([pts[:, 0], np.zeros(len(pts)), pts[:, 1]], axis=1)
        return resample_polyline(pts, length, n_elements)


class FormulaCurve:
    """A parametric curve ``t -> (x(t), z(t))`` from two formulas in t."""

    def __init__(self, x: str, z: str):
        self.x, self.z = Formula(x, "t", "curve.x"), Formula(z, "t", "curve.z")

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.x(t), self.z(t)


@dataclass(frozen=True, eq=False)
class Nodes:
    """Target nodes given exactly: (n_elements + 1, 3) m, taken as they are."""

    values: np.ndarray

    def nodes(self, length: float, n_elements: int) -> np.ndarray:
        return finite_array("nodes", self.values, (n_elements + 1, 3))


CURVES = (Graph, Parametric, Arc, Points, Nodes)
#: A target curve: one of :data:`CURVES`, or a function z(x) in mm (read as a :class:`Graph`).
Curve = Graph | Parametric | Arc | Points | Nodes | Callable[[np.ndarray], np.ndarray]


def curve_nodes(curve: Curve, length: float, n_elements: int) -> np.ndarray:
    """(n_elements + 1, 3) m: nodes of one curve spec; a bare callable is a :class:`Graph`."""
    if isinstance(curve, CURVES):
        return curve.nodes(length, n_elements)
    if callable(curve):
        return Graph(curve).nodes(length, n_elements)
    raise ValueError(
        f"targets: expected Graph, Parametric, Arc, Points, Nodes or a function z(x), got {curve!r}"
    )


def _is_curve(value) -> bool:
    return isinstance(value, CURVES) or callable(value)


def resolve_targets(
    targets: Curve | Sequence[Curve] | npt.ArrayLike, n_steps: int, length: float, n_elements: int
) -> np.ndarray:
    """(n_steps, n_elements + 1, 3) m target nodes from one curve per step (a single curve for
    one step) or from an array of nodes in m, returned as given."""
    curves = [targets] if _is_curve(targets) else targets
    if isinstance(curves, Sequence) and all(_is_curve(c) for c in curves):
        if len(curves) != n_steps:
            raise ValueError(f"targets: expected {n_steps} curves, one per step, got {len(curves)}")
        return np.stack([curve_nodes(c, length, n_elements) for c in curves])  # type: ignore[arg-type]
    return finite_array("targets", targets, (n_steps, n_elements + 1, 3))


def check_families(families: Iterable[str]) -> tuple[str, ...]:
    """``families`` as a tuple, or ValueError unless it is a non-empty subset of FAMILIES."""
    families = tuple(families)
    if not families or not set(families) <= set(FAMILIES):
        raise ValueError(f"families: expected a non-empty subset of {FAMILIES}, got {families!r}")
    return families


def sample_targets(
    rng: np.random.Generator,
    n_steps: int,
    length: float,
    n_elements: int,
    families: Iterable[str] = FAMILIES,
) -> tuple[np.ndarray, tuple[str, ...]]:
    """Random target nodes (n_steps, n_elements + 1, 3) m, and each step's family name.

    Each step draws a family from ``families`` and its coefficients (x, z and L in mm):
    ``parabola`` z = a x², |a| in [0.01, 0.2]; ``cosine`` z = a (1 - cos(b π x)), |a| in [1, 6],
    b in [0.03, 0.07]; ``sine`` z = a sin(b π x), |a| in [1, 6], b in [0.02, 0.065]; ``arc`` a
    circle of radius ±R from the clamp along +x, turning by L / R in [π/4, π]. Signs are +/- with
    equal odds. Draws only from ``rng``.
    """
    families = check_families(families)
    nodes, picked = [], []
    for _ in range(n_steps):
        family = families[int(rng.integers(len(families)))]
        sign = 1.0 if rng.random() < 0.5 else -1.0
        curve: Curve
        if family == "parabola":
            a = sign * rng.uniform(0.01, 0.2)
            curve = Graph(lambda x, a=a: a * x**2)
        elif family == "cosine":
            a, b = sign * rng.uniform(1.0, 6.0), rng.uniform(0.03, 0.07)
            curve = Graph(lambda x, a=a, b=b: a * (1.0 - np.cos(b * np.pi * x)))
        elif family == "sine":
            a, b = sign * rng.uniform(1.0, 6.0), rng.uniform(0.02, 0.065)
            curve = Graph(lambda x, a=a, b=b: a * np.sin(b * np.pi * x))
        else:
            curve = Arc(sign * (length / MM) / rng.uniform(np.pi / 4, np.pi))
        nodes.append(curve_nodes(curve, length, n_elements))
        picked.append(family)
    return np.stack(nodes), tuple(picked)
