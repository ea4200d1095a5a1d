"""One entry point for every solver: :func:`simulate` and :func:`simulate_batch`, and
:func:`prepare`, which checks a structure once for the many solves of a search."""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache
from typing import TypeVar

import numpy as np

from ..design import Design, DesignBatch
from ..structure import Structure
from .compilecache import announce_compile
from .explicit import ExplicitOptions, solve_explicit, solve_explicit_batch
from .result import BatchResult, SimulationResult
from .static import SYMMETRIES, StaticOptions, StaticSolver, static_solver

SOLVERS = ("static", "explicit")
#: Frames of a static solve's path unless ``max_path_frames`` says otherwise.
DEFAULT_PATH_FRAMES = 200

_Options = TypeVar("_Options", StaticOptions, ExplicitOptions)


def check_solver(solver: str) -> None:
    """ValueError naming ``solver`` unless it is one of :data:`SOLVERS`."""
    if solver not in SOLVERS:
        raise ValueError(f"solver: expected one of {SOLVERS}, got {solver!r}")


def _solver_options(kind: type[_Options], solver: str, options: object) -> _Options | None:
    """``options`` if it is None or a ``kind`` (the options class of ``solver``), else
    ValueError naming ``options``."""
    if options is None or isinstance(options, kind):
        return options
    raise ValueError(
        f"options: solver {solver!r} takes {kind.__name__} or None, got {type(options).__name__}"
    )


class PreparedModel:
    """A structure checked once for one solver, its options and ``symmetry``: what
    :func:`simulate` and :func:`simulate_batch` do on every call, less the work that does not
    depend on the design. Made by :func:`prepare`.

    :meth:`solve` gives the :class:`SimulationResult` that :func:`simulate` gives for the
    same arguments, to the bit, and :meth:`solve_batch` the :class:`BatchResult` of
    :func:`simulate_batch`. A design is still checked on every call, cheaply: that it is a
    :class:`hmenv.Design` with one magnetization per element of the structure, and, where a
    step did not converge, that its values are finite (ValueError naming ``design``,
    ``magnetization`` or ``fields``).

    Attributes:
        structure: the :class:`hmenv.Structure` solved.
        solver: "static" or "explicit".
        options: the solver's options as given (None: its defaults).
        symmetry: "auto", "planar" or "none" (see :func:`simulate`).
    """

    __slots__ = (
        "_explicit",
        "_n_elements",
        "_static",
        "options",
        "solver",
        "structure",
        "symmetry",
    )

    def __init__(
        self,
        structure: Structure,
        solver: str = "static",
        *,
        options: StaticOptions | ExplicitOptions | None = None,
        symmetry: str = "auto",
    ) -> None:
        if not isinstance(structure, Structure):
            raise ValueError(
                f"structure: expected a hmenv.Structure, got {type(structure).__name__}"
            )
        check_solver(solver)
        if symmetry not in SYMMETRIES:
            raise ValueError(f"symmetry: expected one of {SYMMETRIES}, got {symmetry!r}")
        self.structure = structure
        self.solver = solver
        self.options = options
        self.symmetry = symmetry
        self._n_elements = structure.n_elements
        self._explicit: ExplicitOptions | None = None
        self._static: StaticSolver | None = None
        if solver == "explicit":
            self._explicit = _solver_options(ExplicitOptions, solver, options)
        else:
            static = _solver_options(StaticOptions, solver, options)
            self._static = static_solver(structure, static, symmetry)
        announce_compile(solver)

    def __repr__(self) -> str:
        return (
            f"PreparedModel({type(self.structure).__name__} of {self._n_elements} elements, "
            f"solver={self.solver!r}, options={self.options!r}, symmetry={self.symmetry!r})"
        )

    def _check(self, design: object) -> Design:
        """``design`` if it is a Design that fits the structure, else ValueError naming the
        argument (a Design checks its values when it is made; :meth:`_check_values` checks
        them again where a solve did not converge)."""
        if not isinstance(design, Design):
            raise ValueError(f"design: expected a hmenv.Design, got {type(design).__name__}")
        shape = design.magnetization.shape
        if shape[0] != self._n_elements:
            raise ValueError(
                f"magnetization: expected shape ({self._n_elements}, 3) for this structure, "
                f"got {shape}"
            )
        return design

    @staticmethod
    def _check_values(design: Design, result: SimulationResult) -> SimulationResult:
        """``result`` unless a step failed on a design whose arrays hold a NaN or an
        infinity (written into them after it was made): then ValueError naming the array.
        A non-finite input always fails, so a solve that converged needs no check: checking
        every design first would cost several per cent of a 20-element planar solve."""
        if result.reason.count("") != len(result.reason):
            for name in ("magnetization", "fields"):
                if not np.isfinite(getattr(design, name)).all():
                    raise ValueError(f"{name}: contains NaN or inf")
        return result

    def solve(
        self, design: Design, *, record_path: bool = True, max_path_frames: int | None = None
    ) -> SimulationResult:
        """Equilibria of ``design`` at the end of each of its field steps: what
        ``simulate(structure, design, solver, options=..., symmetry=..., record_path=...,
        max_path_frames=...)`` returns.

        Args:
            design: a :class:`hmenv.Design` with magnetization (n_elements, 3) A/m and fields
                (n_steps, 3) T.
            record_path: keep the morphing sequence along each ramp in ``result.path``.
            max_path_frames: the most frames a static solve's path keeps (default 200); the
                explicit solver takes none (ValueError naming it).

        Returns:
            A :class:`SimulationResult`: ``nodes`` (n_steps, n_nodes, 3) m, ``rotations``
            (n_steps, n_nodes, 3, 3), and per step ``converged``, ``stable``, ...
        """
        design = self._check(design)
        static = self._static
        if static is None:
            if max_path_frames is not None:
                raise ValueError(
                    "max_path_frames: applies to solver='static' only (the explicit solver "
                    "records a frame every ExplicitOptions.record_every s)"
                )
            result = solve_explicit(
                self.structure,
                design,
                self._explicit,
                record_path=record_path,
                symmetry=self.symmetry,
            )
        else:
            frames = DEFAULT_PATH_FRAMES if max_path_frames is None else max_path_frames
            result = static.solve(design, record_path, frames)
        return self._check_values(design, result)

    def solve_batch(self, designs: DesignBatch | Sequence[Design]) -> BatchResult:
        """Equilibria of many designs, in parallel on all cores (no paths): what
        ``simulate_batch(structure, designs, solver, options=..., symmetry=...)`` returns.

        ``designs``: a :class:`hmenv.design.DesignBatch` (magnetization (D, n_elements, 3)
        A/m, fields (D, n_steps, 3) T) or a sequence of :class:`hmenv.Design` with the same
        number of field steps. The result's arrays have a leading design axis D.
        """
        if isinstance(designs, Design):
            raise ValueError("designs: expected a sequence of designs, got one Design (use solve)")
        if self._static is None:
            return solve_explicit_batch(
                self.structure, designs, self._explicit, symmetry=self.symmetry
            )
        return self._static.solve_batch(designs)


def prepare(
    structure: Structure,
    solver: str = "static",
    *,
    options: StaticOptions | ExplicitOptions | None = None,
    symmetry: str = "auto",
) -> PreparedModel:
    """``structure`` checked once for ``solver``, ``options`` and ``symmetry`` (those of
    :func:`simulate`), for many solves: ``prepare(structure).solve(design)`` equals
    ``simulate(structure, design)`` to the bit, without the per-call work (argument checks,
    the structure's models and the kernel's inputs that do not depend on the design).

    Args:
        structure: a :class:`hmenv.Structure` (e.g. ``hmenv.Beam.cantilever(...)``).
        solver: "static" or "explicit", as in :func:`simulate`.
        options: a :class:`hmenv.physics.static.StaticOptions` for "static", a
            :class:`hmenv.physics.explicit.ExplicitOptions` for "explicit", or None for the
            defaults; another type raises ValueError naming ``options``.
        symmetry: "auto", "planar" or "none", as in :func:`simulate`.

    Returns:
        A :class:`PreparedModel`, made once per (structure, solver, options, symmetry) and
        shared (it holds no state that a solve changes; solves from several threads are
        safe).
    """
    try:
        return _prepared(structure, solver, options, symmetry)
    except TypeError:  # an unhashable argument: not a valid one, and PreparedModel says why
        return PreparedModel(structure, solver, options=options, symmetry=symmetry)


@lru_cache(maxsize=64)
def _prepared(structure: Structure, solver: str, options: object, symmetry: str) -> PreparedModel:
    return PreparedModel(structure, solver, options=options, symmetry=symmetry)  # type: ignore[arg-type]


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

    The same as ``prepare(structure, solver, options=options, symmetry=symmetry).solve(design,
    record_path=record_path, max_path_frames=max_path_frames)``: :func:`prepare` makes the
    :class:`PreparedModel` once per structure, solver, options and symmetry.
    """
    return prepare(structure, solver, options=options, symmetry=symmetry).solve(
        design, record_path=record_path, max_path_frames=max_path_frames
    )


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
    prepared = prepare(structure, solver, options=options, symmetry=symmetry)
    if isinstance(designs, Design):
        raise ValueError("designs: expected a sequence of designs, got one Design (use simulate)")
    return prepared.solve_batch(designs)
