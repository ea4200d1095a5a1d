"""Argument checks shared by the public API: every failure is a ValueError naming the argument."""

from __future__ import annotations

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
    if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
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
