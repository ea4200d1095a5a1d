"""One entry point for every solver: :func:`simulate` and :func:`simulate_batch`."""

from __future__ import annotations

from functools import cache

from ..design import Design
from .result import BatchResult, SimulationResult
from .static import SYMMETRIES, solve_static, solve_static_batch

SOLVERS = ("static", "explicit")


def _check_symmetry(symmetry):
    if symmetry not in SYMMETRIES:
        raise ValueError(f"symmetry: expected one of {SYMMETRIES}, got {symmetry!r}")


def _check_solver(solver):
    if solver not in SOLVERS:
        raise ValueError(f"solver: expected one of {SOLVERS}, got {solver!r}")


@cache
def _structure_class():
    """hmenv.Structure, imported on first use (hmenv.structure imports the physics layout)."""
    from ..structure import Structure

    return Structure


def _check_types(structure, *designs) -> None:
    """ValueError naming the argument unless ``structure`` is a Structure and each of
    ``designs`` a Design."""
    if not isinstance(structure, _structure_class()):
        raise ValueError(f"structure: expected a hmenv.Structure, got {type(structure).__name__}")
    for design in designs:
        if not isinstance(design, Design):
            raise ValueError(f"design: expected a hmenv.Design, got {type(design).__name__}")


def simulate(structure, design, solver="static", record_path=True, **options) -> SimulationResult:
    """Equilibria of ``design`` on ``structure`` at the end of each of its field steps.

    Args:
        structure: a :class:`hmenv.Structure` (e.g. ``hmenv.Beam.cantilever(...)``).
        design: a :class:`hmenv.Design`; step k ramps the field from step k-1's equilibrium.
        solver: "static" (Newton with continuation, the fast default) or "explicit" (the
            paper's central-difference dynamics, Appendix A).
        record_path: keep the morphing sequence along each ramp in ``result.path``.
        **options: solver options: for "static" the fields of
            :class:`hmenv.physics.static.StaticOptions` (or ``options=StaticOptions(...)``),
            ``max_path_frames`` and ``symmetry`` ("auto", the default: planar where stable in
            3-D, else 3-D; "planar": the paper's planar idealisation; "none": 3-D throughout;
            see :func:`hmenv.physics.static.solve_static`); for "explicit" the keywords of
            :func:`hmenv.physics.explicit.solve_explicit`. The explicit dynamics of a problem
            symmetric about the x-z plane never leaves it unless given an ``imperfection``, so
            it takes ``symmetry`` only to check it.
    """
    _check_types(structure, design)
    _check_solver(solver)
    if solver == "static":
        frames = options.pop("max_path_frames", 200)
        symmetry = options.pop("symmetry", "auto")
        opts = options.pop("options", None) or options or None
        return solve_static(structure, design, record_path, frames, opts, symmetry)
    from .explicit import solve_explicit

    _check_symmetry(options.pop("symmetry", "auto"))
    return solve_explicit(structure, design, record_path=record_path, **options)


def simulate_batch(structure, designs, solver="static", **options) -> BatchResult:
    """Equilibria of many designs on one structure, solved in parallel on all cores.

    ``designs`` is a :class:`hmenv.design.DesignBatch` (stacked arrays, as
    ``DesignSpace.decode_arrays`` gives them) or a sequence of :class:`hmenv.Design` with the
    same number of field steps.
    Returns a :class:`BatchResult` whose arrays gain a leading design axis.
    """
    _check_types(structure)
    if isinstance(designs, Design):
        raise ValueError("designs: expected a sequence of designs, got one Design (use simulate)")
    _check_solver(solver)
    if solver == "static":
        symmetry = options.pop("symmetry", "auto")
        opts = options.pop("options", None) or options or None
        return solve_static_batch(structure, designs, opts, symmetry)
    from .explicit import solve_explicit_batch

    _check_symmetry(options.pop("symmetry", "auto"))
    return solve_explicit_batch(structure, designs, **options)
