"""Argument checks shared by the public API: every failure is a ValueError naming the argument."""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import DTypeLike


def real_array(name: str, value: Any, dtype: DTypeLike = float) -> np.ndarray:
    """``value`` as a new C-contiguous array of ``dtype``, or ValueError naming ``name``.

    Only numbers are read: strings (``"1000"``), bytes and complex values are refused, never
    converted, and so are ragged or non-numeric values.
    """
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: cannot be read as a numeric array ({exc})") from None
    kind = raw.dtype.kind
    if kind == "O":
        flat = raw.ravel()
        if any(isinstance(v, str | bytes | complex | np.complexfloating) for v in flat):
            kind = "U" if any(isinstance(v, str | bytes) for v in flat) else "c"
    if np.dtype(dtype).kind != "b" and (kind == "b" or _has_bool(value)):
        raise ValueError(f"{name}: expected numbers, got booleans ({_short(value)})")
    if kind in "USV":
        raise ValueError(f"{name}: expected numbers, got text ({_short(value)})")
    if kind == "c":
        raise ValueError(f"{name}: expected real numbers, got complex ({_short(value)})")
    try:
        return np.array(raw, dtype=dtype, order="C")
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(
            f"{name}: cannot be read as a {np.dtype(dtype).name} array ({exc})"
        ) from None


def _has_bool(value: Any) -> bool:
    """Whether ``value`` is, or a list or tuple in it holds, a boolean (numpy reads True as 1)."""
    if isinstance(value, list | tuple):
        return any(_has_bool(v) for v in value)
    if isinstance(value, np.ndarray) and value.dtype.kind == "O":
        return any(_has_bool(v) for v in value.ravel())
    return isinstance(value, bool | np.bool_)


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def finite_array(
    name: str, value: Any, shape: tuple[int | None, ...] | None = None, dtype: DTypeLike = float
) -> np.ndarray:
    """Return ``value`` as a new C-contiguous array, or raise ValueError naming ``name``.

    ``shape`` is a tuple whose entries are ints or None (any size along that axis). Text and
    complex values are refused (:func:`real_array`).
    """
    arr = real_array(name, value, dtype)
    if shape is not None:
        ok = arr.ndim == len(shape) and all(
            want is None or want == got for want, got in zip(shape, arr.shape, strict=False)
        )
        if not ok:
            want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
            raise ValueError(f"{name}: expected shape {want}, got {arr.shape}")
    if arr.dtype.kind == "f" and not np.isfinite(arr).all():
        raise ValueError(f"{name}: contains NaN or inf")
    return arr


def positive(name: str, value: Any, shape: tuple[int | None, ...] | None = None) -> np.ndarray:
    """A finite array whose entries are all > 0."""
    arr = finite_array(name, value, shape)
    if np.any(arr <= 0):
        raise ValueError(f"{name}: must be positive, got {arr.min() if arr.size else arr}")
    return arr


def per_element(name: str, value: Any, n_elements: int) -> np.ndarray:
    """A positive scalar or one value per element, returned with shape (n_elements,)."""
    arr = positive(name, value)
    if arr.ndim == 0:
        return np.full(n_elements, float(arr))
    if arr.shape != (n_elements,):
        raise ValueError(f"{name}: expected a scalar or shape ({n_elements},), got {arr.shape}")
    return arr


# --- physical ranges and cost bounds ---------------------------------------------------------


@dataclass(frozen=True)
class Range:
    """The documented finite range [low, high] of a physical input, in ``unit``."""

    low: float
    high: float
    unit: str

    def describe(self, scale: float = 1.0, unit: str | None = None) -> str:
        """The range as text, in units of ``scale`` (e.g. 1e-3 for mm) named ``unit``."""
        unit = self.unit if unit is None else unit
        return f"[{self.low / scale:g}, {self.high / scale:g}]" + (f" {unit}" if unit else "")


#: The ranges of the physical inputs, checked where they enter (docs/model.md, "Input ranges").
#: Wide enough for any soft beam (a gel of 1 Pa to diamond, a 0.1 um film to a 100 m rod), but
#: finite, so that no kernel divides by a subnormal or overflows.
RANGES = {
    "shear_modulus": Range(1.0, 1e12, "Pa"),
    "poisson_ratio": Range(1e-6, 0.5, ""),
    "rigidity": Range(1e-6, 1e12, ""),
    "length": Range(1e-7, 1e2, "m"),  # beam and element lengths, widths, thicknesses, fillets
    "magnetization": Range(0.0, 1e7, "A/m"),  # |M| of each element (NdFeB: 1e6 A/m)
    "field": Range(0.0, 100.0, "T"),  # |B| of each field step (pulsed magnets: 100 T)
    "magnetising_field": Range(1e-3, 100.0, "T"),
    "time_step": Range(1e-12, 1.0, "s"),
    "strain_limit": Range(1e-6, 10.0, ""),
    "allowed_increase": Range(1e-6, 1.0, ""),  # a fraction of the error (1 = 100 points)
    "angle_error": Range(0.0, math.pi, "rad"),  # a Monte Carlo sigma
    "angle": Range(-1e6, 1e6, "deg"),  # before reduction modulo 360 deg
}

#: The bounds on what an option multiplies, above which a run needs ``force=True`` (CLI:
#: ``--force``); docs/model.md, "Input ranges".
COSTS = {
    "explicit_steps": 5_000_000,  # time steps per field step (the paper's: 200,000)
    "monte_carlo_solves": 100_000,  # draws x sigmas of an export (default 600)
    "race_solves": 1_000_000,  # the budgets of the runs a report races, summed
    "planted_solves": 800,  # a planted task's rejection: 200 draws x 4 field steps
    "target_solves": 2_000_000,  # planted targets drawn for a family: draws x field steps
    "train_solves": 5_000_000,  # forward solves of an amortised designer's training run
    "search_bytes": 2**31,  # an agent's largest size (population, ...) x dimension x 8 bytes
}


def bounded(name: str, value: Any, key: str | None = None) -> float:
    """``value`` as a float within ``RANGES[key]`` (default ``key = name``), else ValueError
    naming ``name``. Booleans, text and subnormal numbers are refused."""
    span = RANGES[name if key is None else key]
    if isinstance(value, str | bytes):
        raise ValueError(f"{name}: expected numbers, got text ({_short(value)})")
    v = float(value) if _is_number(value) else math.nan
    if not (span.low <= v <= span.high) or 0 < abs(v) < sys.float_info.min:
        raise ValueError(f"{name}: expected a number in {span.describe()}, got {_short(value)}")
    return v


def _subnormal(arr: np.ndarray) -> np.ndarray:
    """Where ``arr`` holds a non-zero value below the smallest normal float (bool, its shape)."""
    return (arr != 0) & (np.abs(arr) < sys.float_info.min)


def bounded_array(name: str, arr: np.ndarray, key: str | None = None) -> np.ndarray:
    """``arr`` (finite) if every entry lies within ``RANGES[key]``, else ValueError naming
    ``name`` and the first entry outside."""
    span = RANGES[name if key is None else key]
    bad = np.flatnonzero((arr < span.low) | (arr > span.high) | _subnormal(arr))
    if bad.size:
        raise ValueError(
            f"{name}: expected values in {span.describe()}, got {arr.flat[bad[0]]:g}"
            f" (entry {bad[0]})"
        )
    return arr


def row_norms(name: str, arr: np.ndarray, key: str) -> np.ndarray:
    """``arr`` (..., 3) if each row's length lies within ``RANGES[key]`` and no entry is
    subnormal, else ValueError naming ``name`` and the row."""
    span = RANGES[key]
    rows = arr.reshape(-1, arr.shape[-1])
    norms = np.sqrt(np.einsum("ij,ij->i", rows, rows))  # inf past overflow, and no warning
    outside = (norms < span.low) | (norms > span.high)
    subnormal = _subnormal(rows)
    if outside.any() or subnormal.any():  # which row, worked out only where one fails
        bad = np.flatnonzero(outside | subnormal.any(axis=1))
        raise ValueError(
            f"{name}: row {bad[0] + 1} = {_short(rows[bad[0]].tolist())}: its length must lie "
            f"in {span.describe()}, with no subnormal entry"
        )
    return arr


def count(name: str, value: Any) -> int:
    """``value`` as an int, or ValueError naming ``name`` unless it is an int >= 1."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValueError(f"{name}: expected an int, got {value!r}")
    if value < 1:
        raise ValueError(f"{name}: must be >= 1, got {value}")
    return int(value)


def boolean(name: str, value: Any) -> bool:
    """``value`` if it is True or False (numpy's too), else ValueError naming ``name``: a
    string such as "no" is not taken as true."""
    if not isinstance(value, bool | np.bool_):
        raise ValueError(f"{name}: expected true or false, got {_short(value)}")
    return bool(value)


def reduced_angle(name: str, value: Any, turn: float = 360.0) -> float:
    """``value`` reduced into [0, ``turn``) (``turn`` 360 for degrees, 2 pi for rad), after
    checking it against ``RANGES["angle"]`` (±1e6 degrees: beyond, float spacing makes the
    reduction meaningless)."""
    degrees = bounded(name, value * 360.0 / turn if _is_number(value) else value, "angle")
    return degrees % 360.0 * turn / 360.0


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )


def check_cost(name: str, cost: float, key: str, what: str, force: bool = False) -> None:
    """ValueError naming ``name`` if ``cost`` (described by ``what``, e.g. "time steps per
    field step") exceeds ``COSTS[key]`` and not ``force``."""
    limit = COSTS[key]
    if cost > limit and not force:
        raise ValueError(
            f"{name}: this run costs {cost:,.0f} {what}, above the bound of {limit:,}; "
            "pass force=True (CLI: --force) to run it anyway"
        )
