"""Plain-number formatting for one-line descriptions (the ``hmenv tasks`` listing, error
messages): each domain and field spec of :mod:`hmenv.spaces` describes itself (``describe()``)."""

from __future__ import annotations

from collections.abc import Iterable


def vector(v: Iterable[float], scale: float = 1.0) -> str:
    """``(a, b, c)`` with each component times ``scale``, in ``%g`` (no "-0")."""
    return "(" + ", ".join(f"{scale * float(c) + 0.0:g}" for c in v) + ")"
