"""Target shapes: curves from the clamp, sampled at equal arc length (docs/model.md, "Conventions").

The paper gives its targets as formulas in millimetres (``z = 0.03 x^2``). Every function here
takes such a formula, with ``unit`` the size of one formula unit in metres (1e-3 by default), and
returns the N+1 target nodes in metres: node i lies at arc length ``i L / N`` from the clamp,
measured along the curve. Planar targets lie in the x-z plane (y = 0).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from .validation import finite_array, positive

MM = 1e-3
_DENSE = 4001  # points of the dense polyline used to measure arc length


def resample_polyline(points: npt.ArrayLike, length: float, n_elements: int) -> np.ndarray:
    """(n_elements + 1, 3) m: nodes at equal arc length ``length / n_elements`` along ``points``.

    ``points`` is a (K, 3) polyline in metres starting at the clamp; it must be at least
    ``length`` long.
    """
    pts = finite_array("points", points, (None, 3))
    if pts.shape[0] < 2:
        raise ValueError("points: a curve needs at least two points")
    s, s_nodes = _arc_lengths(pts, length, n_elements)
    return np.stack([np.interp(s_nodes, s, pts[:, k]) for k in range(3)], axis=1)


def _arc_lengths(pts, length, n_elements):
    """Arc length (K,) m at each point of the polyline ``pts`` (K, 3) m, and the nodes' arc
    lengths (n_elements + 1,) m; ValueError if the polyline is shorter than ``length``."""
    length = float(positive("length", length))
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
    t = np.linspace(0.0, float(t_end), _DENSE)
    a, b = (np.asarray(c, float) * unit for c in curve(t))
    s, s_nodes = _arc_lengths(_embed(a, b, plane), length, n_elements)
    # The nodes' parameters from a dense polyline, then the curve itself at them: the nodes lie
    # on the curve exactly, at arc lengths within ~1e-7 of equal spacing.
    a, b = (np.asarray(c, float) * unit for c in curve(np.interp(s_nodes, s, t)))
    return _embed(a, b, plane)


def explicit(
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
