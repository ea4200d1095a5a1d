"""One entry point for every solver: :func:`simulate` and :func:`simulate_batch`."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TypeVar

from ..design import Design, DesignBatch, as_design
from ..structure import Structure
from .compilecache import announce_compile
from .explicit import ExplicitOptions, solve_explicit, solve_explicit_batch
from .result import BatchResult, SimulationResult
from .static import SYMMETRIES, StaticOptions, solve_static, solve_static_batch

SOLVERS = ("static", "explicit")
#: Frames of a static solve's path unless ``max_path_frames`` says otherwise.
DEFAULT_PATH_FRAMES = 200

_Options = TypeVar("_Options", StaticOptions, ExplicitOptions)


def check_solver(solver: str) -> None:
    """ValueError naming ``solver`` unless it is one of :data:`SOLVERS`."""
    if solver not in SOLVERS:
        raise ValueError(f"solver: expected one of {SOLVERS}, got {solver!r}")


def _check(structure, designs, solver, symmetry) -> None:
    """ValueError naming the argument unless ``structure`` is a Structure, each of ``designs``
    a Design, ``solver`` one of :data:`SOLVERS` and ``symmetry`` one of ``static.SYMMETRIES``."""
    if not isinstance(structure, Structure):
        raise ValueError(f"structure: expected a hmenv.Structure, got {type(structure).__name__}")
    for design in designs:
        as_design("design", design)
    check_solver(solver)
    if symmetry not in SYMMETRIES:
        raise ValueError(f"symmetry: expected one of {SYMMETRIES}, got {symmetry!r}")


def _solver_options(kind: type[_Options], solver: str, options: object) -> _Options | None:
    """``options`` if it is None or a ``kind`` (the options class of ``solver``), else
    ValueError naming ``options``."""
    if options is None or isinstance(options, kind):
        return options
    raise ValueError(
        f"options: solver {solver!r} takes {kind.__name__} or None, got {type(options).__name__}"
    )


def simulate(
    structure: Structure,
    design: Design,
    solver: str = "static",
    *,
    options: StaticOptions | ExplicitOptions | None = None,
    symmetry: str = "auto",
    record_path: bool = True,
    max_path_frames: int | None = None,
) -> SimulationResult:
    """Equilibria of ``design`` on ``structure`` at the end of each of its field steps.

    Args:
        structure: a :class:`hmenv.Structure` (e.g. ``hmenv.Beam.cantilever(...)``).
        design: a :class:`hmenv.Design`; step k ramps the field from step k-1's equilibrium.
        solver: "static" (Newton with continuation, the fast default) or "explicit" (the
            paper's central-difference dynamics, Appendix A).
        options: the solver's settings: a :class:`hmenv.physics.static.StaticOptions` for
            "static", a :class:`hmenv.physics.explicit.ExplicitOptions` for "explicit"; None
            takes the defaults. Another type raises ValueError naming ``options``.
        symmetry: "auto" (the default: planar where stable in 3-D, else 3-D), "planar" (the
            paper's planar idealisation) or "none" (3-D throughout); see
            :func:`hmenv.physics.static.solve_static`. The explicit solver under "auto" and
            "none" gives a problem symmetric about the x-z plane a small out-of-plane
            imperfection, so that it too leaves the plane where the plane is unstable; see
            :func:`hmenv.physics.explicit.solve_explicit`.
        record_path: keep the morphing sequence along each ramp in ``result.path``.
        max_path_frames: the most frames a static solve's path keeps (default 200); the
            explicit solver records one every ``ExplicitOptions.record_every`` s instead and
            takes no ``max_path_frames``.
    """
    _check(structure, [design], solver, symmetry)
    announce_compile(solver)
    if solver == "explicit":
        explicit = _solver_options(ExplicitOptions, solver, options)
        if max_path_frames is not None:
            raise ValueError(
                "max_path_frames: applies to solver='static' only (the explicit solver records "
                "a frame every ExplicitOptions.record_every s)"
            )
        return solve_explicit(
            structure, design, explicit, record_path=record_path, symmetry=symmetry
        )
    static = _solver_options(StaticOptions, solver, options)
    frames = DEFAULT_PATH_FRAMES if max_path_frames is None else max_path_frames
    return solve_static(structure, design, record_path, frames, static, symmetry)


def simulate_batch(
    structure: Structure,
    designs: DesignBatch | Sequence[Design],
    solver: str = "static",
    *,
    options: StaticOptions | ExplicitOptions | None = None,
    symmetry: str = "auto",
) -> BatchResult:
    """Equilibria of many designs on one structure, solved in parallel on all cores.

    ``designs`` is a :class:`hmenv.design.DesignBatch` (stacked arrays, as
    ``DesignSpace.decode_arrays`` gives them) or a sequence of :class:`hmenv.Design` with the
    same number of field steps; ``solver``, ``options`` and ``symmetry`` are those of
    :func:`simulate` (no paths are recorded). Returns a :class:`BatchResult` whose arrays gain
    a leading design axis.
    """
    _check(structure, [], solver, symmetry)
    announce_compile(solver)
    if isinstance(designs, Design):
        raise ValueError("designs: expected a sequence of designs, got one Design (use simulate)")
    if solver == "explicit":
        explicit = _solver_options(ExplicitOptions, solver, options)
        return solve_explicit_batch(structure, designs, explicit, symmetry=symmetry)
    static = _solver_options(StaticOptions, solver, options)
    return solve_static_batch(structure, designs, static, symmetry)
