"""One-line, plain-number descriptions of design-space domains (kA/m) and field specs (mT),
for the ``hmenv tasks`` listing and for error messages."""

from __future__ import annotations

from collections.abc import Iterable

from . import spaces

Domain = spaces.Continuous | spaces.Discrete | spaces.Hybrid | spaces.Polar | spaces.Free3D
FieldSpec = spaces.FixedField | spaces.FieldAlong | spaces.FreeField


def vector(v: Iterable[float], scale: float = 1.0) -> str:
    """``(a, b, c)`` with each component times ``scale``, in ``%g`` (no "-0")."""
    return "(" + ", ".join(f"{scale * float(c) + 0.0:g}" for c in v) + ")"


def _ka(values: Iterable[float]) -> str:
    return ", ".join(f"{float(v) / 1e3:g}" for v in values)


def describe_domain(domain: Domain) -> str:
    """One line on a per-segment magnetization domain, in kA/m."""
    if isinstance(domain, spaces.Continuous):
        bounds = _ka([domain.low, domain.high])
        return f"continuous M in [{bounds}] kA/m along {vector(domain.direction)}"
    if isinstance(domain, spaces.Discrete):
        return f"discrete M in {{{_ka(domain.values)}}} kA/m along {vector(domain.direction)}"
    if isinstance(domain, spaces.Hybrid):
        return f"hybrid |M| in {{{_ka(domain.magnitudes)}}} kA/m, θᴹ in [0°, 360°) in x-z"
    if isinstance(domain, spaces.Polar):
        return f"|M| in [0, {domain.high / 1e3:g}] kA/m, θᴹ in [0°, 360°) in x-z"
    return f"free 3-D |M| in [0, {domain.high / 1e3:g}] kA/m, any direction"


def describe_field(spec: FieldSpec) -> str:
    """One line on a field-step spec, in mT."""
    if isinstance(spec, spaces.FixedField):
        return f"fixed {vector(spec.field, 1e3)} mT"
    if isinstance(spec, spaces.FieldAlong):
        return f"B in [{1e3 * spec.low:g}, {1e3 * spec.high:g}] mT along {vector(spec.direction)}"
    return f"|B| in [0, {1e3 * spec.high:g}] mT, any direction"
