"""Tasks: a structure, a design space and one target shape per field step; the paper's cases.

``make("table3")`` builds a registered case (:func:`names` lists them; the paper's data are
in :mod:`hmenv.paper`, the cases in docs/model.md, "The paper's cases"); :meth:`Task.custom`
builds one from any target curves, field steps and segments. :meth:`Task.evaluate` scores a
population of design vectors with paper Eq. 17.

Targets are given as curves in the paper's millimetre formulas and sampled at equal arc length
from the clamp (:mod:`hmenv.targets`): :class:`Graph` (``z = f(x)``), :class:`Parametric`,
:class:`Arc` (circle arcs, through the parametric form) and :class:`Points` (a polyline).

Non-converged solves: a field step whose solve did not converge (or gave non-finite nodes)
scores ``1 + (N + 1) L / sum_i |x_target_i|`` instead of its Eq. 14 error (see
:func:`nonconverged_error`). Every node of the beam lies within L of the clamp, so this is at
least the error of any shape the beam can take: a converged step always scores better.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from . import paper
from . import targets as _targets
from .describe import Domain, FieldSpec
from .design import Design
from .objective import relative_error, relative_error_gradient
from .physics.adjoint import adjoint
from .physics.result import BatchResult, SimulationResult
from .physics.simulate import simulate, simulate_batch
from .physics.static import SYMMETRIES
from .spaces import Continuous, DesignSpace, Discrete, FieldAlong, Hybrid
from .structure import Beam, Structure
from .targets import MM
from .validation import finite_array

#: The paper's beam length, m (all cases): :data:`hmenv.paper.LENGTH`.
PAPER_LENGTH = paper.LENGTH
#: Forward solves per optimisation run in the paper: :data:`hmenv.paper.BUDGET`.
PAPER_BUDGET = paper.BUDGET
#: Largest element count of a task, checked before anything is allocated.
MAX_ELEMENTS = 100_000
#: Random target families of :func:`sample_targets`.
FAMILIES = ("parabola", "cosine", "sine", "arc")


# --- target curves --------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Graph:
    """A graph ``b = func(a)`` in formula units (mm), from a = 0: ``Graph(lambda x: 0.03 * x**2)``.

    ``axis="z"`` reads it as ``x = func(z)``.
    """

    func: Callable
    axis: str = "x"
    unit: float = MM

    def nodes(self, length: float, n_elements: int) -> np.ndarray:
        return _targets.explicit(self.func, length, n_elements, unit=self.unit, axis=self.axis)


@dataclass(frozen=True, eq=False)
class Parametric:
    """A curve ``curve(t) -> (x, z)`` in formula units (mm) for t in [0, t_end]; starts at 0."""

    curve: Callable
    t_end: float
    unit: float = MM

    def nodes(self, length: float, n_elements: int) -> np.ndarray:
        return _targets.parametric(self.curve, self.t_end, length, n_elements, unit=self.unit)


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
        return _targets.parametric(self.point, t_end, length, n_elements, unit=self.unit)


@dataclass(frozen=True, eq=False)
class Points:
    """A polyline from the clamp: (K, 2) x-z pairs or (K, 3) points, in ``unit`` (mm)."""

    points: np.ndarray
    unit: float = MM

    def nodes(self, length: float, n_elements: int) -> np.ndarray:
        pts = finite_array("points", self.points) * self.unit
        if pts.ndim == 2 and pts.shape[1] == 2:
            pts = np.stack([pts[:, 0], np.zeros(len(pts)), pts[:, 1]], axis=1)
        return _targets.resample_polyline(pts, length, n_elements)


CURVES = (Graph, Parametric, Arc, Points)
#: A target curve: one of :data:`CURVES`, or a function z(x) in mm (read as a :class:`Graph`).
Curve = Graph | Parametric | Arc | Points | Callable[[np.ndarray], np.ndarray]


def curve_nodes(curve: Curve, length: float, n_elements: int) -> np.ndarray:
    """(n_elements + 1, 3) m: nodes of one curve spec; a bare callable is a :class:`Graph`."""
    if isinstance(curve, CURVES):
        return curve.nodes(length, n_elements)
    if callable(curve):
        return Graph(curve).nodes(length, n_elements)
    raise ValueError(
        f"targets: expected Graph, Parametric, Arc, Points or a function z(x), got {curve!r}"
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


def nonconverged_error(targets: npt.ArrayLike, length: float) -> np.ndarray:
    """Error charged to a non-converged step: ``1 + (N + 1) L / sum_i |x_target_i|``.

    ``targets``: (..., n_steps, n_nodes, 3) m; returns (..., n_steps).
    """
    t = np.asarray(targets, float)
    return 1.0 + t.shape[-2] * float(length) / np.linalg.norm(t, axis=-1).sum(axis=-1)


class Solution(NamedTuple):
    """One solved design (:meth:`Task.solve`): its penalised error, its info dict (keys as in
    :meth:`Task.evaluate_detailed`) and the solver's result (with ``path`` if recorded)."""

    error: float
    info: dict[str, Any]
    result: SimulationResult


class Score(NamedTuple):
    """Penalised errors of D designs over S steps (dimensionless)."""

    error: np.ndarray  # (D,) shape_error + penalty
    shape_error: np.ndarray  # (D,) Eq. 14 summed over the steps that converged
    penalty: np.ndarray  # (D,) nonconverged_error summed over the steps that did not
    step_errors: np.ndarray  # (D, S) Eq. 14, or the penalty where a step did not converge
    converged: np.ndarray  # (D, S) bool: converged with finite nodes and error


def score(
    nodes: npt.ArrayLike, converged: npt.ArrayLike, targets: npt.ArrayLike, length: float
) -> Score:
    """Eq. 17 with non-converged steps charged :func:`nonconverged_error`; never NaN.

    ``nodes``: (D, S, n_nodes, 3) m; ``converged``: (D, S) bool; ``targets``: (S, n_nodes, 3)
    or (D, S, n_nodes, 3) m.
    """
    nodes = np.asarray(nodes, float)
    ok = np.asarray(converged, bool) & np.isfinite(nodes).all(axis=(-2, -1))
    with np.errstate(over="ignore", invalid="ignore"):
        raw = relative_error(np.where(ok[..., None, None], nodes, 0.0), targets)
    ok &= np.isfinite(raw)
    bound = np.broadcast_to(nonconverged_error(targets, length), ok.shape)
    shape_error = np.where(ok, raw, 0.0).sum(axis=-1)
    penalty = np.where(ok, 0.0, bound).sum(axis=-1)
    return Score(shape_error + penalty, shape_error, penalty, np.where(ok, raw, bound), ok)


# --- tasks ----------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Task:
    """An inverse-design problem: find u in [-1, 1]^d minimising :meth:`evaluate`.

    Attributes:
        name: registry name or a user's label.
        structure: the structure (SI).
        space: the :class:`~hmenv.spaces.DesignSpace` (its field steps: fixed or designed).
        targets: (n_steps, n_nodes, 3) m, target nodes per field step, node 0 at the clamp.
        budget: forward solves per optimisation run (paper: 5000).
        published_error: the paper's best error (fraction: 0.0352 = 3.52 %), or None.
        description: one line on where the case comes from.
        symmetry: how the static solver treats a problem symmetric about the x-z plane:
            "auto" (the default) scores what a real beam does, in the plane while that is stable
            in 3-D and out of it where not; "planar" is the paper's planar idealisation;
            "none" is 3-D throughout (see :func:`hmenv.physics.static.solve_static`).
    """

    name: str
    structure: Structure
    space: DesignSpace
    targets: np.ndarray
    budget: int = PAPER_BUDGET
    published_error: float | None = None
    description: str = ""
    symmetry: str = "auto"

    def __post_init__(self):
        st, sp = self.structure, self.space
        if sp.n_elements != st.n_elements:
            raise ValueError(
                f"space: made for {sp.n_elements} elements, the structure has {st.n_elements}"
            )
        tg = finite_array("targets", self.targets, (sp.n_steps, st.n_nodes, 3)).copy()
        if st.clamped.size:
            clamp = st.nodes[st.clamped[0]]
            reach = np.linalg.norm(tg - clamp, axis=-1)
            if np.any(reach[:, 0] > 1e-9) or np.any(reach > self.length * (1 + 1e-9)):
                raise ValueError(
                    "targets: each step's nodes must start at the clamp and stay within the "
                    "beam's length of it"
                )
        if np.any(np.linalg.norm(tg, axis=-1).sum(axis=-1) == 0):
            raise ValueError(
                "targets: a step whose nodes all sit at the origin has no Eq. 14 error"
            )
        tg.setflags(write=False)
        object.__setattr__(self, "targets", tg)
        if isinstance(self.budget, bool) or not isinstance(self.budget, int) or self.budget < 1:
            raise ValueError(f"budget: expected an int >= 1, got {self.budget!r}")
        if self.symmetry not in SYMMETRIES:
            raise ValueError(f"symmetry: expected one of {SYMMETRIES}, got {self.symmetry!r}")

    @property
    def n_steps(self) -> int:
        return self.space.n_steps

    @property
    def dimension(self) -> int:
        return self.space.dimension

    @property
    def length(self) -> float:
        """L, m: total reference length of the structure."""
        return float(self.structure.element_lengths().sum())

    def with_targets(self, targets: Curve | Sequence[Curve] | npt.ArrayLike) -> Task:
        """A copy with new targets (as in :func:`resolve_targets`)."""
        nodes = resolve_targets(targets, self.n_steps, self.length, self.structure.n_elements)
        return dataclasses.replace(self, targets=nodes)

    def _solve(self, X, solver, targets) -> tuple[list[Design], BatchResult, Score]:
        X = self.space.clip(X, "X", batched=True)
        if targets is None:
            targets = self.targets
        else:
            targets = finite_array("targets", targets, (X.shape[0], *self.targets.shape))
        designs = self.space.decode_batch(X)
        res = simulate_batch(self.structure, designs, solver=solver, symmetry=self.symmetry)
        return designs, res, score(res.nodes, res.converged, targets, self.length)

    def evaluate(self, X: npt.ArrayLike, solver: str = "static") -> np.ndarray:
        """(n,) penalised Eq. 17 errors of the design vectors ``X`` (n, d), one batch solve.

        X is clipped to [-1, 1]; NaN raises ValueError.
        """
        return self._solve(X, solver, None)[2].error

    def evaluate_detailed(
        self, X: npt.ArrayLike, solver: str = "static", targets: npt.ArrayLike | None = None
    ) -> tuple[np.ndarray, list[dict[str, Any]]]:
        """Errors (n,) and one info dict per design; ``targets`` (n, n_steps, n_nodes, 3) m
        optionally replaces the task's targets per design.

        Info keys: ``error``, ``shape_error``, ``penalty`` (floats, error = shape_error +
        penalty), ``step_errors`` (n_steps,), ``converged``, ``stable`` (in 3-D) and
        ``left_plane`` (n_steps,) bool,
        the decoded design in SI (``magnetization`` (n_elements, 3) A/m, ``fields``
        (n_steps, 3) T, ``shear_modulus`` (n_elements,) Pa; ``Design(info["magnetization"],
        info["fields"], info["shear_modulus"])`` rebuilds it) and ``nodes``
        (n_steps, n_nodes, 3) m as the solver returned them.
        """
        designs, res, sc = self._solve(X, solver, targets)
        infos = [self._info(d, sc, i, res, i) for i, d in enumerate(designs)]
        return sc.error, infos

    def _info(self, design: Design, sc: Score, i: int, res, j) -> dict[str, Any]:
        """The info dict of design ``i`` of a score (keys as in :meth:`evaluate_detailed`)."""
        g = self.structure.shear_modulus if design.shear_modulus is None else design.shear_modulus
        return {
            "error": float(sc.error[i]),
            "shape_error": float(sc.shape_error[i]),
            "penalty": float(sc.penalty[i]),
            "step_errors": sc.step_errors[i],
            "converged": sc.converged[i],
            "stable": np.asarray(res.stable[j], bool),
            "left_plane": np.asarray(res.left_plane[j], bool),
            "magnetization": design.magnetization,
            "fields": design.fields,
            "shear_modulus": g.copy(),
            "nodes": res.nodes[j],
        }

    def value_and_grad(self, X: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Errors (n,) of :meth:`evaluate` and their exact gradients (n, d) in u.

        Each design is solved (static solver) and its Eq. 17 error differentiated by the
        adjoint (:func:`hmenv.adjoint`), chained through :meth:`DesignSpace.decode_vjp`; a
        value-and-gradient costs one solve and one back-substitution per field step. Set
        coordinates (|M| levels, discrete M) get 0: use :meth:`relaxed` to move them. A row
        is NaN where the gradient is undefined: a step did not converge (the error then holds
        the constant penalty), jumped, or is unstable.
        """
        X = self.space.clip(X, "X", batched=True)
        errors = np.empty(X.shape[0])
        grads = np.full(X.shape, np.nan)
        for i, x in enumerate(X):
            design = self.space.decode(x)
            result = simulate(self.structure, design, record_path=False, symmetry=self.symmetry)
            sc = score(result.nodes[None], result.converged[None], self.targets, self.length)
            errors[i] = sc.error[0]
            if not result.all_converged:
                continue
            dloss = relative_error_gradient(result.nodes, self.targets)
            g = adjoint(self.structure, design, result, dloss)
            grads[i] = self.space.decode_vjp(x, g.magnetization, g.fields, g.shear_modulus)
        return errors, grads

    def relaxed(self) -> Task:
        """This task on :meth:`DesignSpace.relaxed` (every coordinate continuous)."""
        return dataclasses.replace(self, space=self.space.relaxed())

    def evaluate_one(
        self, x: npt.ArrayLike, solver: str = "static"
    ) -> tuple[float, dict[str, Any]]:
        """(error, info) of one design vector (d,); info as in :meth:`evaluate_detailed`."""
        _, infos = self.evaluate_detailed(self.space.clip(x, "x")[None], solver)
        return infos[0]["error"], infos[0]

    def solve(
        self,
        x: npt.ArrayLike | Design,
        solver: str = "static",
        *,
        record_path: bool = True,
        **options: Any,
    ) -> Solution:
        """One forward solve of a design: its score and its :class:`SimulationResult` together.

        ``x``: a design vector (d,) (clipped to [-1, 1]) or a :class:`~hmenv.design.Design`
        that fits the structure and has one field per step. ``record_path`` keeps the morphing
        sequence in ``result.path``; ``options`` go to :func:`hmenv.simulate` (e.g.
        ``time_step=`` for the explicit solver). The error and info equal those of
        :meth:`evaluate_one` for the same design.
        """
        if isinstance(x, Design):
            design = x
            design.check_fits(self.structure)
            if design.n_steps != self.n_steps:
                raise ValueError(
                    f"x: task {self.name!r} has {self.n_steps} field step(s), "
                    f"the design has {design.n_steps}"
                )
        else:
            design = self.space.decode(self.space.clip(x, "x"))
        options.setdefault("symmetry", self.symmetry)
        result = simulate(self.structure, design, solver, record_path, **options)
        sc = score(result.nodes[None], result.converged[None], self.targets, self.length)
        info = self._info(design, sc, 0, result, slice(None))
        return Solution(info["error"], info, result)

    @classmethod
    def custom(
        cls,
        targets: Curve | Sequence[Curve] | npt.ArrayLike,
        fields: Sequence[FieldSpec | npt.ArrayLike],
        magnetization: Domain | None = None,
        *,
        length: float = PAPER_LENGTH,
        width: float = paper.WIDTH,
        thickness: float = paper.THICKNESS,
        n_elements: int = paper.N_ELEMENTS,
        segments: int | Sequence[int] = paper.SEGMENTS,
        shear_modulus: float = paper.SHEAR_MODULUS,
        graded: bool = False,
        torsion: str = "saint-venant",
        budget: int = PAPER_BUDGET,
        published_error: float | None = None,
        name: str = "custom",
        description: str = "",
        symmetry: str = "auto",
    ) -> Task:
        """A cantilever task from target curves and field steps (defaults: the paper's beam).

        Args:
            targets: one curve per field step: :class:`Graph`, :class:`Parametric`,
                :class:`Arc`, :class:`Points`, or a function ``z(x)`` (mm); or a
                (n_steps, n_elements + 1, 3) array of target nodes in m.
            fields: one spec per step: :class:`~hmenv.spaces.FixedField`,
                :class:`~hmenv.spaces.FieldAlong`, :class:`~hmenv.spaces.FreeField`, or a
                (3,) vector in T (fixed).
            magnetization: the per-segment domain (default :class:`~hmenv.spaces.Hybrid`,
                |M| in {0, 38, 76, 114} kA/m, θᴹ continuous).
            length, width, thickness: m. n_elements: elements. segments: number of segments
                of consecutive elements, or their sizes. shear_modulus: Pa (ignored where
                ``graded``: Eq. 15 sets it from |M|). torsion: see :class:`Structure`.
            budget, published_error, name, description, symmetry: as in :class:`Task`.
        """
        check_count("n_elements", n_elements, MAX_ELEMENTS)  # before the beam is built
        if isinstance(segments, int | np.integer):
            check_count("segments", segments, n_elements)
        elif (
            not isinstance(segments, Sequence | np.ndarray)
            or isinstance(segments, str | bytes)
            or not all(
                isinstance(k, int | np.integer) and not isinstance(k, bool) for k in segments
            )
        ):
            raise ValueError(f"segments: expected an int or a sequence of ints, got {segments!r}")
        beam = Beam.cantilever(length, width, thickness, n_elements, shear_modulus, torsion=torsion)
        domain = Hybrid() if magnetization is None else magnetization
        space = DesignSpace(n_elements, segments, domain, fields, graded)
        nodes = resolve_targets(targets, space.n_steps, beam.length, n_elements)
        return cls(name, beam, space, nodes, budget, published_error, description, symmetry)


# --- the paper's cases (docs/model.md, "The paper's cases") ----------------------------------

_HYBRID_SWIMMER = [FieldAlong(0.0, 0.03), FieldAlong(-0.03, 0.0)]  # Table 4, along +z
_HYBRID_GRIPPER = [FieldAlong(0.0, 0.1, (1, 0, 0)), FieldAlong(0.0, 0.1, (1, 0, 0))]  # Table 5
_NETWORK = {"width": 10 * paper.WIDTH, "thickness": paper.THICKNESS}  # Table 6
_GRIPPER = {"width": paper.WIDTH / 2, "thickness": paper.THICKNESS / 2}  # Table 5


def _semicircle_up(length):  # Table 5 step 2: z = sqrt(R2² - (x - R2)²), R2 = L / π
    return Arc(-length / MM / np.pi, start_angle=90.0)


_CASES: dict[str, Callable[[float], dict]] = {
    "table1": lambda L: {
        "targets": [Graph(lambda x: 0.03 * x**2)],
        "fields": [(0.0, 0.0, 10e-3)],
        "magnetization": Continuous(0.0, 114e3),
        "graded": True,
        "description": "Table 1: continuous |M| along +x, graded G (Eq. 15), B = 10 mT +z, "
        "z = 0.03 x²",
    },
    "table2": lambda L: {
        "targets": [Graph(lambda x: 3 * (1 - np.cos(0.06 * np.pi * x)))],
        "fields": [(0.0, 0.0, 20e-3)],
        "magnetization": Discrete((-114e3, -76e3, -38e3, 0.0, 38e3, 76e3, 114e3)),
        "description": "Table 2: discrete Mx in {-114..114} kA/m, B = 20 mT +z, "
        "z = 3 (1 - cos(0.06 π x))",
    },
    "table3": lambda L: {
        "targets": [Arc(L / MM / np.pi)],
        "fields": [(30e-3, 0.0, 0.0)],
        "description": "Table 3: hybrid, B = 30 mT +x, semicircle x = sqrt(R² - (z - R)²), R = L/π",
    },
    "swimmer-parabola": lambda L: {
        "targets": [Graph(lambda x: 0.05 * x**2), Graph(lambda x: -0.2 * x**2)],
        "fields": _HYBRID_SWIMMER,
        "description": "Table 4 parabola: hybrid, B1 in [0, 30] mT, B2 in [-30, 0] mT along z, "
        "z1 = 0.05 x², z2 = -0.2 x²",
    },
    "swimmer-sine": lambda L: {
        "targets": [
            Graph(lambda x: 3 * (1 - np.cos(0.06 * np.pi * x))),
            Graph(lambda x: -6 * (1 - np.cos(0.07 * np.pi * x))),
        ],
        "fields": _HYBRID_SWIMMER,
        "description": "Table 4 sine: hybrid, B1 in [0, 30] mT, B2 in [-30, 0] mT along z, "
        "z1 = 3 (1 - cos(0.06 π x)), z2 = -6 (1 - cos(0.07 π x))",
    },
    "gripper-sine": lambda L: {
        "targets": [Graph(lambda x: 5.69 * np.sin(0.0306 * np.pi * x)), _semicircle_up(L)],
        "fields": _HYBRID_GRIPPER,
        **_GRIPPER,
        "description": "Table 5 case 1: hybrid, B1, B2 in [0, 100] mT along x, "
        "z1 = 5.69 sin(0.0306 π x), z2 = semicircle of radius L/π",
    },
    "gripper-quarter": lambda L: {
        "targets": [Arc(-2 * L / MM / np.pi, start_angle=90.0), _semicircle_up(L)],
        "fields": _HYBRID_GRIPPER,
        **_GRIPPER,
        "description": "Table 5 case 2: hybrid, B1, B2 in [0, 100] mT along x, "
        "z1 = quarter circle of radius 2L/π, z2 = semicircle of radius L/π",
    },
    "network-1": lambda L: {
        "targets": [Graph(lambda x: -3 * np.sin(0.062 * np.pi * x))],
        "fields": [(0.0, 0.0, 30e-3)],
        **_NETWORK,
        "description": "Table 6 beam 1: hybrid, B = 30 mT +z, z = -3 sin(0.062 π x)",
    },
    "network-2": lambda L: {
        "targets": [Graph(lambda x: 3 * np.sin(0.062 * np.pi * x))],
        "fields": [(0.0, 0.0, 30e-3)],
        **_NETWORK,
        "description": "Table 6 beam 2: hybrid, B = 30 mT +z, z = 3 sin(0.062 π x)",
    },
    # Beams 3 and 4 run along +z in the network, with x = -/+3 sin(0.062 π z) and B along +z.
    # They are designed in the beam's own frame, the rotation (x, y, z) -> (z, y, -x) that
    # takes +z to the cantilever's +x: the target becomes z = +/-3 sin(0.062 π x) and the field
    # 30 mT along +x (along the beam). hmenv.robots.chiral_network turns them back upright.
    "network-3": lambda L: {
        "targets": [Graph(lambda x: 3 * np.sin(0.062 * np.pi * x))],
        "fields": [(30e-3, 0.0, 0.0)],
        **_NETWORK,
        "description": "Table 6 beam 3: hybrid, x = -3 sin(0.062 π z) with B = 30 mT +z, in "
        "the beam's own frame: z = 3 sin(0.062 π x), B = 30 mT +x",
    },
    "network-4": lambda L: {
        "targets": [Graph(lambda x: -3 * np.sin(0.062 * np.pi * x))],
        "fields": [(30e-3, 0.0, 0.0)],
        **_NETWORK,
        "description": "Table 6 beam 4: hybrid, x = 3 sin(0.062 π z) with B = 30 mT +z, in "
        "the beam's own frame: z = -3 sin(0.062 π x), B = 30 mT +x",
    },
}


def check_count(name: str, value: Any, high: int) -> int:
    """``value`` as an int, or ValueError naming ``name`` unless it is an int in [1, high]."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or not 1 <= value <= high:
        raise ValueError(f"{name}: expected an int in [1, {high}], got {value!r}")
    return int(value)


def element_count(name: str, **overrides: Any) -> int:
    """The element count of ``make(name, **overrides)``, checked, without building the task."""
    if name not in _CASES:
        raise ValueError(f"name: unknown task {name!r}; registered: {', '.join(_CASES)}")
    case = _CASES[name](PAPER_LENGTH)
    default = inspect.signature(Task.custom).parameters["n_elements"].default
    return check_count(
        "n_elements", overrides.get("n_elements", case.get("n_elements", default)), MAX_ELEMENTS
    )


def names() -> tuple[str, ...]:
    """Names of the registered tasks."""
    return tuple(_CASES)


def make(name: str, **overrides: Any) -> Task:
    """The registered task ``name``; ``overrides`` are keywords of :meth:`Task.custom`.

    E.g. ``make("table3", n_elements=40, segments=20)``. Targets that depend on L (the arcs)
    follow an overridden ``length``.
    """
    if name not in _CASES:
        raise ValueError(f"name: unknown task {name!r}; registered: {', '.join(_CASES)}")
    allowed = set(inspect.signature(Task.custom).parameters) - {"cls"}
    unknown = set(overrides) - allowed
    if unknown:
        raise ValueError(
            f"overrides: unknown keyword(s) {sorted(unknown)}; allowed: {sorted(allowed)}"
        )
    case = _CASES[name](overrides.get("length", PAPER_LENGTH))
    kwargs = {"name": name, "published_error": paper.BEST_ERRORS[name], **case}
    return Task.custom(**{**kwargs, **overrides})


from .planted import PlantedTask, planted  # noqa: E402, F401  (re-export; planted builds on Task)
