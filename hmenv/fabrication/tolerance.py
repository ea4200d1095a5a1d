"""Fabrication tolerances: how the error (Eq. 17) responds to each segment's θᴹ and |M|.

The derivatives come from :func:`error_derivatives`: the exact adjoint gradient
(:func:`hmenv.adjoint`) where it is defined; otherwise central finite differences through
:meth:`hmenv.tasks.Task.evaluate` on a *twin* of the task whose segments are continuous in |M|
and θᴹ (a :class:`~hmenv.spaces.Free3D` domain kept in the x-z plane, the design's fields
fixed), so that |M| can be perturbed off the hybrid domain's set of values. Angles are perturbed
through their wrapped coordinate, and |M| - h below 0 is the same magnetization turned by 180°.

Tolerances, for an allowed error increase ΔE (default 0.01, one percentage point), assuming
independent errors:

- per segment, first order: ``δθ_i = ΔE / |dE/dθ_i|``, the angle error of that segment alone
  that raises the error by ΔE to first order (∞ where the derivative is 0, e.g. |M| = 0);
- combined: the common standard deviation σ of independent angle errors in every segment at
  which the first-order error change, ``Σ_i dE/dθ_i δθ_i``, has standard deviation ΔE:
  ``σ = ΔE / sqrt(Σ_i (dE/dθ_i)²)`` (root-sum-square of the per-segment sensitivities);
- per segment, direct: the smallest turn of that segment alone, either way, found by
  re-evaluating the error (:func:`direct_angle_tolerances`);
- the worst segment: the one with the smallest tolerance (direct where computed).

At an optimised design dE/dθ is near 0 and the error rises quadratically and through the
kinks of Eq. 14's norms, so first-order tolerances can be far too loose: compare them with
the direct ones and the Monte Carlo.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .. import spaces
from ..design import Design, DesignBatch
from ..makeable import element_turns, turned
from ..materials import PARTICLE_MAGNETIZATION, graded_shear_modulus_slope
from ..objective import score
from ..physics.adjoint import DesignGradient
from ..physics.simulate import simulate_batch
from ..tasks import Task
from ..validation import bounded, bounded_array, check_cost, finite_array
from .segments import SegmentTable

#: Default allowed error increase: one percentage point of Eq. 17.
DEFAULT_ALLOWED_INCREASE = 0.01
#: Central-difference steps: angle (rad) and |M| (A/m); the Table 3 PSO derivatives converge
#: to 1e-5 from 1e-4 rad down (1e-3 rad is off by up to 4 %).
ANGLE_STEP = 1e-5
MAGNITUDE_STEP = 1.0
#: Monte Carlo default angle errors σ, rad (1°, 2°, 5°), and draws per σ.
DEFAULT_SIGMAS = tuple(float(v) for v in np.radians([1.0, 2.0, 5.0]))
DEFAULT_DRAWS = 200
#: Direct tolerance search: scan range and grid, rad.
DIRECT_MAX_ANGLE = float(np.radians(45.0))
DIRECT_GRID = float(np.radians(0.5))


def continuous_twin(task: Task, design: Design) -> Task:
    """``task`` with a continuous |M|, θᴹ per segment and ``design``'s fields held fixed.

    The twin's domain is ``Free3D`` (|M| up to 1.25 times the task's largest, below Mp / 3.5
    if graded); its designs in the x-z plane are those of the task, so that
    ``twin.evaluate(twin.space.encode(design))`` scores ``design`` as the task does.
    """
    high = 1.25 * max(task.space.magnetization.max_magnitude, 1.0)
    if task.space.graded:
        high = min(high, 0.999 * PARTICLE_MAGNETIZATION / 3.5)
    space = spaces.DesignSpace(
        task.space.n_elements,
        task.space.segments,
        spaces.Free3D(high),
        [spaces.FixedField(b) for b in design.fields],
        graded=task.space.graded,
    )
    return dataclasses.replace(task, name=f"{task.name}-twin", space=space)


def _vectors(twin: Task, design: Design, seg_m) -> np.ndarray:
    """(n, d) twin coordinates of ``design`` with its segments' M replaced by ``seg_m``."""
    sizes = np.asarray(twin.space.segments)
    rows = []
    for m in seg_m:
        rows.append(twin.space.encode(Design(np.repeat(m, sizes, axis=0), design.fields)))
    return np.array(rows)


def in_plane(magnitude, theta) -> np.ndarray:
    """(..., 3) A/m: ``magnitude * (cos θ, 0, sin θ)`` (θ in rad)."""
    magnitude, theta = np.broadcast_arrays(np.asarray(magnitude, float), np.asarray(theta, float))
    return magnitude[..., None] * np.stack([np.cos(theta), 0 * theta, np.sin(theta)], axis=-1)


@dataclass(frozen=True, eq=False)
class Derivatives:
    """Error (Eq. 17) and its first derivatives per segment (arrays (n_segments,)).

    Attributes:
        error: the design's error.
        d_theta: dE/dθᴹ, 1/rad.
        d_magnitude: dE/d|M|, m/A.
        method: how they were computed.
    """

    error: float
    d_theta: np.ndarray
    d_magnitude: np.ndarray
    method: str


def error_derivatives(task: Task, design: Design, table: SegmentTable) -> Derivatives:
    """dE/dθᴹ and dE/d|M| of every segment.

    Exactly, by the adjoint (:meth:`hmenv.tasks.Task.gradient` of the Eq. 17 error: one solve
    and one back-substitution per field step), chained through each segment's
    ``M = |M| (cos θᴹ, 0, sin θᴹ)`` (and Eq. 15's modulus where the task is graded). Where the
    adjoint is undefined (a step did not converge or jumped), by central differences through
    ``Task.evaluate`` on :func:`continuous_twin` instead. θᴹ of a segment with |M| = 0 has no
    effect (derivative 0).
    """
    solution = task.solve(design, record_path=False)
    grad = task.gradient(design, solution)
    if grad.defined:
        return _adjoint_derivatives(task, design, table, solution.error, grad)
    return _difference_derivatives(task, design, table)


def _adjoint_derivatives(
    task: Task, design: Design, table: SegmentTable, error: float, grad: DesignGradient
) -> Derivatives:
    segment = task.space.element_segment()
    d_m = np.zeros((table.n_segments, 3))
    np.add.at(d_m, segment, grad.magnetization)
    d_abs = np.zeros(table.n_segments)
    if task.space.graded:
        slope = graded_shear_modulus_slope(np.linalg.norm(design.magnetization, axis=1))
        np.add.at(d_abs, segment, grad.shear_modulus * slope)
    theta = np.nan_to_num(table.theta)
    unit = in_plane(np.ones(table.n_segments), theta)
    turn = in_plane(table.magnitude, theta + 0.5 * np.pi)  # d M / d theta
    return Derivatives(
        error=error,
        d_theta=np.sum(d_m * turn, axis=1),
        d_magnitude=np.sum(d_m * unit, axis=1) + d_abs,
        method="exact adjoint (hmenv.adjoint)",
    )


def _difference_derivatives(task: Task, design: Design, table: SegmentTable) -> Derivatives:
    twin = continuous_twin(task, design)
    theta = np.nan_to_num(table.theta)
    steps = ((0.0, ANGLE_STEP), (0.0, -ANGLE_STEP), (MAGNITUDE_STEP, 0.0), (-MAGNITUDE_STEP, 0.0))
    base = in_plane(table.magnitude, theta)
    rows = [base]
    for k in range(table.n_segments):
        for dm, dt in steps:
            m = base.copy()
            m[k] = in_plane(table.magnitude[k] + dm, theta[k] + dt)
            rows.append(m)
    errors = twin.evaluate(_vectors(twin, design, rows))
    e = errors[1:].reshape(table.n_segments, len(steps))
    return Derivatives(
        error=float(errors[0]),
        d_theta=(e[:, 0] - e[:, 1]) / (2 * ANGLE_STEP),
        d_magnitude=(e[:, 2] - e[:, 3]) / (2 * MAGNITUDE_STEP),
        method=f"central differences through Task.evaluate, h = {ANGLE_STEP:g} rad and "
        f"{MAGNITUDE_STEP:g} A/m",
    )


def _angle_errors(twin, design, table, segment, deltas) -> np.ndarray:
    """(len(deltas),) errors with θᴹ of ``segment`` turned by each of ``deltas`` (rad)."""
    theta = np.nan_to_num(table.theta)
    base = in_plane(table.magnitude, theta)
    rows = []
    for d in deltas:
        m = base.copy()
        m[segment] = in_plane(table.magnitude[segment], theta[segment] + d)
        rows.append(m)
    return twin.evaluate(_vectors(twin, design, rows))


def direct_angle_tolerances(
    task: Task,
    design: Design,
    table: SegmentTable,
    allowed_increase: float = DEFAULT_ALLOWED_INCREASE,
    max_angle: float = DIRECT_MAX_ANGLE,
    grid: float = DIRECT_GRID,
    iterations: int = 20,
) -> np.ndarray:
    """(n_segments,) rad: the smallest turn of one segment's θᴹ, either way, that raises the
    error by ``allowed_increase``, by re-evaluation (not from derivatives).

    Each segment is scanned on a ``grid`` up to ``max_angle`` both ways, and the first
    crossing is bisected ``iterations`` times; inf if none up to ``max_angle`` (and for
    |M| = 0).
    """
    allowed = _allowed(allowed_increase)
    twin = continuous_twin(task, design)
    if not (0 < grid <= max_angle < np.inf):
        raise ValueError(
            f"grid, max_angle: expected 0 < grid <= max_angle, got {grid}, {max_angle}"
        )
    e0 = float(_angle_errors(twin, design, table, 0, [0.0])[0])  # the design itself
    steps = np.arange(1, int(np.ceil(max_angle / grid)) + 1) * grid
    out = np.full(table.n_segments, np.inf)
    for k in np.flatnonzero(table.magnitude > 0):
        deltas = np.concatenate([steps, -steps])
        over = _angle_errors(twin, design, table, k, deltas).reshape(2, -1) - e0 >= allowed
        for side, sign in enumerate((1.0, -1.0)):
            if not over[side].any():
                continue
            i = int(np.argmax(over[side]))
            lo, hi = (steps[i - 1] if i else 0.0), steps[i]
            for _ in range(iterations):
                mid = 0.5 * (lo + hi)
                if _angle_errors(twin, design, table, k, [sign * mid])[0] - e0 >= allowed:
                    hi = mid
                else:
                    lo = mid
            out[k] = min(out[k], hi)
    return out


def _allowed(value) -> float:
    return bounded("allowed_increase", value)


def monte_carlo_inputs(sigmas, draws: int, force: bool = False) -> np.ndarray:
    """``sigmas`` (rad) as an (n,) array, once ``sigmas`` and ``draws`` are checked: each σ in
    ``RANGES["angle_error"]`` ([0, pi]), ``draws`` an int >= 1, and the n x draws solves at most
    ``COSTS["monte_carlo_solves"]`` unless ``force``. ValueError naming the argument."""
    sigmas = bounded_array("sigmas", finite_array("sigmas", sigmas, (None,)), "angle_error")
    if isinstance(draws, bool) or not isinstance(draws, int | np.integer) or draws < 1:
        raise ValueError(f"draws: expected an int >= 1, got {draws!r}")
    what = f"solves ({draws} draws x {len(sigmas)} sigmas)"
    check_cost("draws", len(sigmas) * draws, "monte_carlo_solves", what, force)
    return sigmas


@dataclass(frozen=True, eq=False)
class Tolerances:
    """Angle tolerances (rad) for an allowed error increase; see the module docstring.

    Attributes:
        allowed_increase: ΔE (0.01 = one percentage point).
        first_order: (n_segments,) ΔE / |dE/dθ_i| (inf where the derivative is 0).
        combined: σ = ΔE / sqrt(Σ (dE/dθ_i)²), common to every segment (first order).
        direct: (n_segments,) from :func:`direct_angle_tolerances`, or None if not computed.
        worst_segment: 0-based index of the smallest tolerance (direct if computed).
    """

    allowed_increase: float
    first_order: np.ndarray
    combined: float
    direct: np.ndarray | None
    worst_segment: int


def angle_tolerances(
    derivatives: Derivatives,
    allowed_increase: float = DEFAULT_ALLOWED_INCREASE,
    direct: np.ndarray | None = None,
) -> Tolerances:
    """First-order per-segment and combined tolerances from ``derivatives``, the worst
    segment (by ``direct`` tolerances where given, see :func:`direct_angle_tolerances`)."""
    allowed = _allowed(allowed_increase)
    g = np.abs(derivatives.d_theta)
    with np.errstate(divide="ignore"):
        first = np.where(g > 0, allowed / np.where(g > 0, g, 1.0), np.inf)
    norm = float(np.sqrt(np.sum(g * g)))
    return Tolerances(
        allowed_increase=allowed,
        first_order=first,
        combined=allowed / norm if norm > 0 else np.inf,
        direct=direct,
        worst_segment=int(np.argmin(first if direct is None else direct)),
    )


def angle_monte_carlo(
    task: Task,
    design: Design,
    table: SegmentTable,
    sigmas=DEFAULT_SIGMAS,
    draws: int = DEFAULT_DRAWS,
    seed: int = 0,
    force: bool = False,
) -> np.ndarray:
    """(len(sigmas), draws) errors with a normal angle error N(0, σ²) on every segment's θᴹ.

    The same σ on every segment, drawn independently (one ``numpy`` generator seeded with
    ``seed``); each σ is one batch through ``Task.evaluate`` on :func:`continuous_twin`.
    Inputs and cost as in :func:`monte_carlo_inputs`.
    """
    sigmas = monte_carlo_inputs(sigmas, draws, force)
    twin = continuous_twin(task, design)
    rng = np.random.default_rng(seed)
    theta = np.nan_to_num(table.theta)
    out = np.empty((len(sigmas), draws))
    for i, sigma in enumerate(sigmas):
        noisy = theta + sigma * rng.standard_normal((draws, table.n_segments))
        out[i] = twin.evaluate(_vectors(twin, design, in_plane(table.magnitude, noisy)))
    return out


def made_monte_carlo(
    task: Task,
    design: Design,
    magnetization: np.ndarray,
    sigmas=DEFAULT_SIGMAS,
    draws: int = DEFAULT_DRAWS,
    seed: int = 0,
    force: bool = False,
) -> np.ndarray:
    """(len(sigmas), draws) errors of the beam as made, with a normal angle error N(0, σ²) on
    every segment.

    ``magnetization`` (n_elements, 3) A/m is the beam the process makes (``design``'s fields
    and shear modulus); a draw turns all of a segment's elements about +y by that segment's
    error, as :attr:`hmenv.tasks.Task.angle_errors` does in the search loop
    (:class:`hmenv.robust.RobustTask`). The draws are those of :func:`angle_monte_carlo`
    (one ``numpy`` generator seeded with ``seed``, σ by σ), so a beam made as designed scores
    as it does there. Inputs and cost as in :func:`monte_carlo_inputs`.
    """
    sigmas = monte_carlo_inputs(sigmas, draws, force)
    rng = np.random.default_rng(seed)
    element_segment = task.space.element_segment()
    fields = np.repeat(design.fields[None], draws, axis=0)
    shear = design.shear_modulus
    shear = None if shear is None else np.repeat(shear[None], draws, axis=0)
    out = np.empty((len(sigmas), draws))
    for i, sigma in enumerate(sigmas):
        errors = sigma * rng.standard_normal((draws, task.space.n_segments))
        turns = element_turns(errors, element_segment)
        batch = DesignBatch(turned(magnetization[None], turns), fields, shear)
        res = simulate_batch(task.structure, batch, symmetry=task.symmetry)
        out[i] = score(res.nodes, res.converged, task.targets, task.length, task.comparison).error
    return out
