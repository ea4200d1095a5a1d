"""Tasks: a structure, a design space and one target shape per field step; the paper's cases.

``make("table3")`` builds a registered case (:func:`names` lists them; the paper's data are
in :mod:`hmenv.paper`, the cases in docs/model.md, "The paper's cases" and "Whole-structure
tasks"); :meth:`Task.custom` builds a cantilever task from any target curves, field steps and
segments. :meth:`Task.evaluate` scores a population of design vectors with paper Eq. 17.

Each registered case is a typed object (:class:`CantileverCase`, :class:`NetworkCase`,
:class:`RobotCase`) whose ``build(**overrides)`` returns the :class:`Task`; :func:`case`
gives it by name. The whole-structure cases (``chiral-network``, ``swimmer-robot-*``,
``gripper-robot-*``) solve the assembled structure of :mod:`hmenv.robots` and compare it
with its target through a comparison of :mod:`hmenv.objective` (Kabsch-aligned whole
network; each arm in its own frame).

Targets are given as curves of :mod:`hmenv.targets` (``Graph``, ``Parametric``, ``Arc``,
``Points``; :func:`~hmenv.targets.sample_targets` draws random ones) or as node arrays; tasks
with a known solution are :mod:`hmenv.planted`'s. Non-converged steps are charged
:func:`~hmenv.objective.nonconverged_error` (see :func:`~hmenv.objective.score`).
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, NamedTuple, cast, overload

import numpy as np
import numpy.typing as npt

from . import atomic, makeable, paper, robots, taskfile
from .design import Design, DesignBatch
from .makeable import AsMade, Fabrication, element_turns, turned, violation
from .objective import (
    WHOLE,
    Aligned,
    Arms,
    Comparison,
    Score,
    nonconverged_error,
    score,
)
from .physics.adjoint import DesignGradient, adjoint
from .physics.result import BatchResult, SimulationResult
from .physics.simulate import simulate, simulate_batch
from .physics.static import SYMMETRIES
from .spaces import (
    Continuous,
    DesignSpace,
    Discrete,
    Domain,
    FieldAlong,
    FieldSpec,
    FixedField,
    Free3D,
    Hybrid,
    Polar,
)
from .structure import Beam, Structure
from .targets import MM, Arc, Curve, Graph, resolve_targets
from .taskfile import TaskSource
from .validation import bounded, finite_array

__all__ = [
    "MAX_ELEMENTS",
    "PAPER_BUDGET",
    "PAPER_LENGTH",
    "CantileverCase",
    "NetworkCase",
    "RobotCase",
    "Solution",
    "Task",
    "case",
    "check_count",
    "element_count",
    "make",
    "names",
]

#: The paper's beam length, m (all cases): :data:`hmenv.paper.LENGTH`.
PAPER_LENGTH = paper.LENGTH
#: Forward solves per optimisation run in the paper: :data:`hmenv.paper.BUDGET`.
PAPER_BUDGET = paper.BUDGET
#: Largest element count of a task, checked before anything is allocated.
MAX_ELEMENTS = 100_000


class Solution(NamedTuple):
    """One solved design (:meth:`Task.solve`): its penalised error, its info dict (keys as in
    :meth:`Task.evaluate_detailed`) and the solver's result (with ``path`` if recorded)."""

    error: float
    info: dict[str, Any]
    result: SimulationResult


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
        comparison: which nodes are compared with which (:mod:`hmenv.objective`):
            :data:`~hmenv.objective.WHOLE` (every node as solved, the default; the targets
            must then start at the clamp), :class:`~hmenv.objective.Aligned` or
            :class:`~hmenv.objective.Arms`.
        recipe: the keywords of :meth:`custom` that made the task (None for a task made
            otherwise); :meth:`to_file` writes them.
        source: the task file the task was loaded from (:class:`hmenv.taskfile.TaskSource`),
            or None.
        fabrication: how the beam is made (:class:`hmenv.makeable.Fabrication`), or None (the
            design is scored as designed). With it the task is *makeable*: every design is
            scored as its process makes it (:attr:`as_made`). With the template process an
            infeasible template scores :meth:`infeasible_error` (above any feasible design's
            error, by its :meth:`constraint` violation), and a Hybrid or Polar domain designs
            each segment's turn from the one before within the strain limit
            (``DesignSpace.turn_limits``); the fillet length is set (default half the shortest
            segment) and checked to fit. A bonded beam is made as designed, with no
            constraint. A cantilever on consecutive segments, M in the x-z plane.
        angle_errors: (n_segments,) rad, or None: the beam solved is made with each segment's
            magnetization turned by its angle about +y (θᴹ grows by it), after the template's
            as-made map; the constraints are the design's own. :class:`hmenv.robust.RobustTask`
            averages over copies of a task with random angle errors.
    """

    name: str
    structure: Structure
    space: DesignSpace
    targets: np.ndarray
    budget: int = PAPER_BUDGET
    published_error: float | None = None
    description: str = ""
    symmetry: str = "auto"
    comparison: Comparison = WHOLE
    recipe: dict[str, Any] | None = dataclasses.field(default=None, repr=False)
    source: TaskSource | None = dataclasses.field(default=None, repr=False)
    fabrication: Fabrication | None = None
    angle_errors: tuple[float, ...] | None = None

    def __post_init__(self):
        st, sp = self.structure, self.space
        if sp.n_elements != st.n_elements:
            raise ValueError(
                f"space: made for {sp.n_elements} elements, the structure has {st.n_elements}"
            )
        tg = finite_array("targets", self.targets, (sp.n_steps, st.n_nodes, 3)).copy()
        if self.comparison == WHOLE and st.clamped.size:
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
        if not isinstance(self.comparison, Comparison):
            raise ValueError(
                f"comparison: expected Whole, Aligned or Arms, got {self.comparison!r}"
            )
        object.__setattr__(self, "_as_made", None)
        if self.fabrication is not None:
            self._make_makeable()
        if self.angle_errors is not None:
            if sp.rotations is not None:
                raise ValueError("angle_errors: needs a design space without rotations")
            errors = finite_array("angle_errors", self.angle_errors, (sp.n_segments,))
            object.__setattr__(self, "angle_errors", tuple(float(v) for v in errors))

    def _make_makeable(self) -> None:
        """Check the fabrication against the task, set its settings (a template's fillet) and
        its process's turn limits."""
        fab, sp = self.fabrication, self.space
        if not isinstance(fab, Fabrication):
            raise ValueError(f"fabrication: expected a Fabrication or None, got {fab!r}")
        direction = getattr(sp.magnetization, "direction", (0.0, 0.0, 0.0))
        if (
            sp.element_map is not None
            or sp.rotations is not None
            or isinstance(sp.magnetization, Free3D)
            or direction[1] != 0.0
            or not isinstance(self.structure, Beam)
        ):
            raise ValueError(
                "fabrication: needs a cantilever beam on consecutive segments with M in the x-z "
                "plane (a magnetising template, and the export's segment table, are planar)"
            )
        sizes = np.asarray(sp.segment_sizes)
        thickness = np.maximum.reduceat(self.structure.thickness, np.cumsum(sizes) - sizes)
        try:
            made = makeable.as_made(fab, self.structure.element_lengths(), sizes, thickness)
        except ValueError as exc:
            raise ValueError(f"fabrication.{exc}") from None
        object.__setattr__(self, "fabrication", made.fabrication)
        object.__setattr__(self, "_as_made", made)
        if isinstance(sp.magnetization, Hybrid | Polar) and sp.n_segments > 1:
            # the process's limits, none for a bonded beam (a space a template limited is freed)
            limits = None if made.turn_limits is None else tuple(made.turn_limits)
            object.__setattr__(self, "space", dataclasses.replace(sp, turn_limits=limits))

    @property
    def as_made(self) -> AsMade | None:
        """The task's fabrication precomputed (:func:`hmenv.makeable.as_made`), or None."""
        return cast(AsMade | None, self.__dict__["_as_made"])

    def infeasible_error(
        self, violation: npt.ArrayLike, targets: npt.ArrayLike | None = None
    ) -> np.ndarray:
        """The error charged to designs whose fabrication violates its constraints by
        ``violation`` (n,) > 0: 1 + the error of a design none of whose steps converge (at
        least any feasible design's error, :func:`~hmenv.objective.nonconverged_error`) + the
        violation, so that an infeasible design never beats a feasible one and a smaller
        violation scores better. ``targets``: as scored (default the task's)."""
        targets = self.targets if targets is None else targets
        bound = nonconverged_error(targets, self.length).sum(axis=-1)
        return 1.0 + bound + np.asarray(violation, float)

    def constraint(self, X: npt.ArrayLike) -> np.ndarray:
        """(n, m) constraints of the design vectors X (n, d), feasible where every one is
        <= 0 (pymoo's G): per joint of the magnetising template ``strain / strain_limit - 1``,
        then the number of pairs of its pieces that cross or touch; (n, 0) for a task without
        ``fabrication`` or with a bonded one."""
        X = self.space.clip(X, "X", batched=True)
        made = self.as_made
        if made is None:
            return np.zeros((X.shape[0], 0))
        mag, _, _ = self.space.decode_arrays(X)
        return made.constraint(mag[:, made.starts])

    @property
    def n_steps(self) -> int:
        return self.space.n_steps

    @property
    def dimension(self) -> int:
        return self.space.dimension

    @cached_property
    def length(self) -> float:
        """L, m: total reference length of the structure."""
        return float(self.structure.element_lengths().sum())

    def with_targets(self, targets: Curve | Sequence[Curve] | npt.ArrayLike) -> Task:
        """A copy with new targets (as in :func:`resolve_targets`)."""
        nodes = resolve_targets(targets, self.n_steps, self.length, self.structure.n_elements)
        return dataclasses.replace(self, targets=nodes)

    def _solve(self, X, solver, targets) -> tuple[DesignBatch, BatchResult, Score]:
        X = self.space.clip(X, "X", batched=True)
        if targets is None:
            targets = self.targets
        else:
            targets = finite_array("targets", targets, (X.shape[0], *self.targets.shape))
        designs = DesignBatch(*self.space.decode_clipped(X))  # no Design objects per candidate
        made = self._made(designs.magnetization)
        solved = (
            designs if made is None else DesignBatch(made, designs.fields, designs.shear_modulus)
        )
        # simulate_batch is the structure's prepared model (hmenv.prepare, made once and
        # cached), which checks only the designs per call; tests patch it here.
        res = simulate_batch(self.structure, solved, solver=solver, symmetry=self.symmetry)
        sc = score(res.nodes, res.converged, targets, self.length, self.comparison)
        return designs, res, self._penalised(sc, designs.magnetization, targets)

    def _made(self, magnetization: np.ndarray) -> np.ndarray | None:
        """(n, n_elements, 3) the magnetization the solver takes for designs of
        ``magnetization`` (n, n_elements, 3): as made (with ``fabrication``), turned by the
        ``angle_errors``; None where the task has neither. ValueError unless each segment's
        elements carry one M."""
        made = self.as_made
        if made is None and self.angle_errors is None:
            return None
        m = magnetization
        if made is not None:
            seg_m = magnetization[:, made.starts]
            scale = max(float(np.abs(magnetization).max(initial=0.0)), 1.0)
            if np.any(np.abs(seg_m[:, made.element_segment] - magnetization) > 1e-9 * scale):
                raise ValueError(
                    "x: each segment's elements must carry one magnetization to be made"
                )
            m = made.magnetization(seg_m)
        if self.angle_errors is not None:
            m = turned(m, self._element_angle_errors)
        return m

    @cached_property
    def _element_angle_errors(self) -> np.ndarray:
        """(n_elements,) rad: each element's segment's angle error (0 for an inert one)."""
        assert self.angle_errors is not None  # read only where the task has them
        return element_turns(self.angle_errors, self.space.element_segment())

    def _solved(self, design: Design) -> Design:
        """The design the solver takes: ``design`` as made, with its angle errors (as designed
        without ``fabrication`` and ``angle_errors``)."""
        made = self._made(design.magnetization[None])
        return design if made is None else Design(made[0], design.fields, design.shear_modulus)

    def _penalised(self, sc: Score, magnetization: np.ndarray, targets: np.ndarray) -> Score:
        """``sc`` of designs of ``magnetization`` (n, n_elements, 3) scored on ``targets``,
        with the error of every infeasible design :meth:`infeasible_error`."""
        made = self.as_made
        if made is None:
            return sc
        excess = violation(made.constraint(magnetization[:, made.starts]))
        bad = excess > 0
        if not bad.any():
            return sc
        error = np.where(bad, self.infeasible_error(excess, targets), sc.error)
        return sc._replace(error=error, penalty=error - sc.shape_error)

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
            **self._made_info(design.magnetization),
        }

    def _made_info(self, magnetization: np.ndarray) -> dict[str, Any]:
        """A makeable task's info keys of a design of ``magnetization`` (n_elements, 3)."""
        made = self.as_made
        if made is None:
            return {}
        seg_m = magnetization[None, made.starts]
        constraint = made.constraint(seg_m)[0]
        return {
            "as_made_magnetization": made.magnetization(seg_m)[0],
            "constraint": constraint,
            "feasible": bool(violation(constraint) == 0),
        }

    def value_and_grad(self, X: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Errors (n,) of :meth:`evaluate` and their exact gradients (n, d) in u.

        Each design is solved (static solver) and differentiated by :meth:`gradient`; a
        value-and-gradient costs one solve and one back-substitution per field step. Set
        coordinates (|M| levels, discrete M) get 0: use :meth:`relaxed` to move them. A row
        is NaN where the gradient is undefined: a step did not converge (the error then holds
        the constant penalty), jumped, or is unstable.
        """
        X = self.space.clip(X, "X", batched=True)
        errors = np.empty(X.shape[0])
        grads = np.empty(X.shape)
        for i, x in enumerate(X):
            solution = self.solve(x, record_path=False)
            errors[i] = solution.error
            grads[i] = self.gradient(x, solution)
        return errors, grads

    @overload
    def gradient(self, x: Design, solution: Solution | None = None) -> DesignGradient: ...
    @overload
    def gradient(self, x: npt.ArrayLike, solution: Solution | None = None) -> np.ndarray: ...

    def gradient(
        self, x: npt.ArrayLike | Design, solution: Solution | None = None
    ) -> np.ndarray | DesignGradient:
        """The exact gradient of the Eq. 17 error of one design: the one loss-gradient path.

        The error of the static solve is differentiated by the adjoint (:func:`hmenv.adjoint`)
        through the task's comparison (every one is differentiated: the whole-node one, the
        Kabsch alignment through the rotation's derivative, the per-arm frames).

        ``x``: a design vector (d,) (clipped to [-1, 1]): returns dE/du (d,), chained through
        :meth:`DesignSpace.decode_vjp` (set coordinates get 0), NaN where undefined. Or a
        :class:`~hmenv.design.Design`: returns its :class:`~hmenv.DesignGradient` in SI
        (NaN, with the reason per step, where undefined). Undefined: a step did not converge,
        jumped, or is unstable. ``solution``: this design's static :meth:`solve`, if already
        made (it is solved otherwise).
        """
        if solution is None:
            solution = self.solve(x, record_path=False)
        result = solution.result
        design = x if isinstance(x, Design) else self.space.decode(self.space.clip(x, "x"))
        reason = tuple(f"the step did not converge ({why})" if why else "" for why in result.reason)
        if solution.info.get("feasible") is False:  # its penalty has no shape to differentiate
            reason = ("the magnetising template is infeasible",) * self.n_steps
        if any(reason):
            if not isinstance(x, Design):
                return np.full(self.dimension, np.nan)
            return DesignGradient(
                np.full(design.magnetization.shape, np.nan),
                np.full(design.fields.shape, np.nan),
                np.full(self.structure.n_elements, np.nan),
                reason,
            )
        dloss = self.comparison.gradient(result.nodes, self.targets)
        grad = adjoint(self.structure, self._solved(design), result, dloss)
        if self.angle_errors is not None:  # back through the turn of the errors
            grad = dataclasses.replace(
                grad, magnetization=turned(grad.magnetization, -self._element_angle_errors)
            )
        if self.as_made is not None:  # through the as-made map, spread over each segment
            made = self.as_made
            d_seg = made.vjp(design.magnetization[made.starts], grad.magnetization)
            sizes = np.asarray(self.space.segment_sizes, float)
            d_m = (d_seg / sizes[:, None])[made.element_segment]
            grad = dataclasses.replace(grad, magnetization=d_m)
        if isinstance(x, Design):
            return grad
        return self.space.decode_vjp(
            self.space.clip(x, "x"), grad.magnetization, grad.fields, grad.shear_modulus
        )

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
        ``options=ExplicitOptions(time_step=...)`` for the explicit solver). The error and
        info equal those of :meth:`evaluate_one` for the same design.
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
        result = simulate(
            self.structure, self._solved(design), solver, record_path=record_path, **options
        )
        sc = score(
            result.nodes[None], result.converged[None], self.targets, self.length, self.comparison
        )
        sc = self._penalised(sc, design.magnetization[None], self.targets)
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
        fabrication: Fabrication | None = None,
    ) -> Task:
        """A cantilever task from target curves and field steps (defaults: the paper's beam).

        Args:
            targets: one curve per field step (:mod:`hmenv.targets`: ``Graph``,
                ``Parametric``, ``Arc``, ``Points``), or a function ``z(x)`` (mm); or a
                (n_steps, n_elements + 1, 3) array of target nodes in m.
            fields: one spec per step: :class:`~hmenv.spaces.FixedField`,
                :class:`~hmenv.spaces.FieldAlong`, :class:`~hmenv.spaces.FreeField`, or a
                (3,) vector in T (fixed).
            magnetization: the per-segment domain (default :class:`~hmenv.spaces.Hybrid`,
                |M| in {0, 38, 76, 114} kA/m, θᴹ continuous).
            length, width, thickness: m. n_elements: elements. segments: number of segments
                of consecutive elements, or their sizes. shear_modulus: Pa (ignored where
                ``graded``: Eq. 15 sets it from |M|). torsion: see :class:`Structure`.
            budget, published_error, name, description, symmetry, fabrication: as in
                :class:`Task`.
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
        recipe = {
            "targets": targets, "fields": fields, "magnetization": domain, "length": length,
            "width": width, "thickness": thickness, "n_elements": n_elements,
            "segments": segments, "shear_modulus": shear_modulus, "graded": graded,
            "torsion": torsion,
        }  # fmt: skip
        return cls(
            name, beam, space, nodes, budget, published_error, description, symmetry,
            recipe=recipe, fabrication=fabrication,
        )  # fmt: skip

    @classmethod
    def from_file(cls, path: str | Path, **overrides: Any) -> Task:
        """The task of a task file (TOML, docs/taskfile.md): :func:`load`."""
        return load(path, **overrides)

    def to_file(self, path: str | Path) -> None:
        """Write the task as a task file (:func:`hmenv.taskfile.dumps`) that loads back to it."""
        atomic.write_text(path, taskfile.dumps(self))


# --- the paper's cases (docs/model.md, "The paper's cases") ----------------------------------

_HYBRID_SWIMMER = [FieldAlong(0.0, 0.03), FieldAlong(-0.03, 0.0)]  # Table 4, along +z
_HYBRID_GRIPPER = [FieldAlong(0.0, 0.1, (1, 0, 0)), FieldAlong(0.0, 0.1, (1, 0, 0))]  # Table 5
_NETWORK = {"width": paper.NETWORK_WIDTH, "thickness": paper.THICKNESS}  # Table 6
_GRIPPER = {"width": paper.GRIPPER_WIDTH, "thickness": paper.GRIPPER_THICKNESS}  # Table 5


def _semicircle_up(length):  # Table 5 step 2: z = sqrt(R2² - (x - R2)²), R2 = L / π
    return Arc(-length / MM / np.pi, start_angle=90.0)


_CANTILEVERS: dict[str, Callable[[float], dict]] = {
    "table1": lambda L: {
        "targets": [Graph("0.03 * x**2")],
        "fields": [(0.0, 0.0, 10e-3)],
        "magnetization": Continuous(0.0, 114e3),
        "graded": True,
        "description": "Table 1: continuous |M| along +x, graded G (Eq. 15), B = 10 mT +z, "
        "z = 0.03 x²",
    },
    "table2": lambda L: {
        "targets": [Graph("3 * (1 - cos(0.06 * pi * x))")],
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
        "targets": [Graph("0.05 * x**2"), Graph("-0.2 * x**2")],
        "fields": _HYBRID_SWIMMER,
        "description": "Table 4 parabola: hybrid, B1 in [0, 30] mT, B2 in [-30, 0] mT along z, "
        "z1 = 0.05 x², z2 = -0.2 x²",
    },
    "swimmer-sine": lambda L: {
        "targets": [
            Graph("3 * (1 - cos(0.06 * pi * x))"),
            Graph("-6 * (1 - cos(0.07 * pi * x))"),
        ],
        "fields": _HYBRID_SWIMMER,
        "description": "Table 4 sine: hybrid, B1 in [0, 30] mT, B2 in [-30, 0] mT along z, "
        "z1 = 3 (1 - cos(0.06 π x)), z2 = -6 (1 - cos(0.07 π x))",
    },
    "gripper-sine": lambda L: {
        "targets": [Graph("5.69 * sin(0.0306 * pi * x)"), _semicircle_up(L)],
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
        "targets": [Graph("-3 * sin(0.062 * pi * x)")],
        "fields": [(0.0, 0.0, 30e-3)],
        **_NETWORK,
        "description": "Table 6 beam 1: hybrid, B = 30 mT +z, z = -3 sin(0.062 π x)",
    },
    "network-2": lambda L: {
        "targets": [Graph("3 * sin(0.062 * pi * x)")],
        "fields": [(0.0, 0.0, 30e-3)],
        **_NETWORK,
        "description": "Table 6 beam 2: hybrid, B = 30 mT +z, z = 3 sin(0.062 π x)",
    },
    # Beams 3 and 4 run along +z in the network, with x = -/+3 sin(0.062 π z) and B along +z.
    # They are designed in the beam's own frame, the rotation (x, y, z) -> (z, y, -x) that
    # takes +z to the cantilever's +x: the target becomes z = +/-3 sin(0.062 π x) and the field
    # 30 mT along +x (along the beam). hmenv.robots.chiral_network turns them back upright.
    "network-3": lambda L: {
        "targets": [Graph("3 * sin(0.062 * pi * x)")],
        "fields": [(30e-3, 0.0, 0.0)],
        **_NETWORK,
        "description": "Table 6 beam 3: hybrid, x = -3 sin(0.062 π z) with B = 30 mT +z, in "
        "the beam's own frame: z = 3 sin(0.062 π x), B = 30 mT +x",
    },
    "network-4": lambda L: {
        "targets": [Graph("-3 * sin(0.062 * pi * x)")],
        "fields": [(30e-3, 0.0, 0.0)],
        **_NETWORK,
        "description": "Table 6 beam 4: hybrid, x = 3 sin(0.062 π z) with B = 30 mT +z, in "
        "the beam's own frame: z = -3 sin(0.062 π x), B = 30 mT +x",
    },
}


@dataclass(frozen=True)
class CantileverCase:
    """A registered cantilever task: :meth:`Task.custom` with the case's keywords.

    ``options(L)`` gives the keywords for a beam of length L (m): targets that depend on L
    (the arcs) follow an overridden ``length``.
    """

    name: str
    options: Callable[[float], dict]

    def allowed(self) -> tuple[str, ...]:
        """The override keywords (those of :meth:`Task.custom`)."""
        return tuple(p for p in inspect.signature(Task.custom).parameters if p != "cls")

    def element_count(self, **overrides: Any) -> int:
        """The built task's element count, checked, without building it."""
        _check_overrides(self, overrides)
        default = inspect.signature(Task.custom).parameters["n_elements"].default
        n = overrides.get("n_elements", self.options(PAPER_LENGTH).get("n_elements", default))
        return check_count("n_elements", n, MAX_ELEMENTS)

    def build(self, **overrides: Any) -> Task:
        """The task; ``overrides`` are keywords of :meth:`Task.custom`."""
        _check_overrides(self, overrides)
        length = bounded("length", overrides.get("length", PAPER_LENGTH))  # the targets scale
        kwargs = {
            "name": self.name,
            "published_error": paper.BEST_ERRORS.get(self.name),
            **self.options(length),
        }
        return Task.custom(**{**kwargs, **overrides})


#: Lattice cells per side of :class:`NetworkCase`, at most.
MAX_CELLS = 20
_TASK_KEYWORDS = ("budget", "symmetry", "name", "description")


@dataclass(frozen=True)
class NetworkCase:
    """The chiral network of paper Fig. 8 designed whole (docs/model.md, "Whole-structure
    tasks").

    The lattice of :func:`hmenv.robots.chiral_network`, held by one clamped node (its corner
    (0, 0)), under fixed fields (Table 6: 30 mT along +z). Design: the 4 wall types' Table 6
    beam designs (``network-1`` ... ``network-4``: 10 segments each, hybrid domain, 80
    coordinates), every wall of a type carrying its type's, turned with the wall; with
    ``per_wall`` every wall its own (240 coordinates for 2 x 2 cells). Target: the lattice
    whose walls take the Table 6 shapes with the joints where those walls' ends put them
    (:meth:`hmenv.robots.Robot.assembled_targets`), the same at every field step. Error: Eq. 14
    over all nodes after the best rigid alignment of the whole network
    (:class:`~hmenv.objective.Aligned`), summed over steps.

    Overrides: ``per_wall`` (bool), ``fields`` ((n_steps, 3) T, each fixed; e.g. the Fig. 8d
    sweep 50, 100, 150, 200 mT along +z), ``cells`` ((n_x, n_z), each 1..:data:`MAX_CELLS`),
    and the :class:`Task` keywords ``budget``, ``symmetry``, ``name``, ``description``.
    """

    name: str
    per_wall: bool = False

    def allowed(self) -> tuple[str, ...]:
        return ("per_wall", "fields", "cells", *_TASK_KEYWORDS)

    def robot(self, fields: npt.ArrayLike, cells: Sequence[int]) -> robots.Robot:
        """The lattice (with zero magnetization) under ``fields`` (n_steps, 3) T."""
        cells = tuple(cells) if isinstance(cells, Sequence | np.ndarray) else (cells,)
        if len(cells) != 2 or not all(
            isinstance(c, int) and not isinstance(c, bool) and 1 <= c <= MAX_CELLS for c in cells
        ):
            raise ValueError(f"cells: expected two ints in [1, {MAX_CELLS}], got {cells!r}")
        b = finite_array("fields", fields, (None, 3))
        beam = make("network-1").structure
        zero = Design(np.zeros((beam.n_elements, 3)), b)
        return robots.chiral_network([zero] * 4, fields=b, cells=cells, clamp="corner")

    def element_count(self, **overrides: Any) -> int:
        return self.build(**overrides).structure.n_elements

    def build(self, **overrides: Any) -> Task:
        _check_overrides(self, overrides)
        fields = overrides.get("fields", [(0.0, 0.0, 30e-3)])
        per_wall = overrides.get("per_wall", self.per_wall)
        if not isinstance(per_wall, bool):
            raise ValueError(f"per_wall: expected a bool, got {per_wall!r}")
        robot = self.robot(fields, overrides.get("cells", (2, 2)))
        beams = [make(f"network-{k}") for k in range(1, 5)]
        n_steps = robot.design.n_steps
        beam_targets = [np.repeat(t.targets[:1], n_steps, axis=0) for t in beams]
        space = arm_space(
            robot, beams[0].space, [FixedField(b) for b in robot.design.fields], per_wall
        )
        kind = "each wall its own design" if per_wall else "one design per wall type"
        return Task(
            name=overrides.get("name", self.name),
            structure=robot.structure,
            space=space,
            targets=robot.assembled_targets(beam_targets),
            budget=overrides.get("budget", PAPER_BUDGET),
            description=overrides.get(
                "description",
                f"Fig. 8 / Table 6 chiral network designed whole ({kind}), corner clamped, "
                "Kabsch-aligned Eq. 14 over all nodes",
            ),
            symmetry=overrides.get("symmetry", "auto"),
            comparison=Aligned(),
        )


@dataclass(frozen=True)
class RobotCase:
    """A robot of :mod:`hmenv.robots` designed whole (docs/model.md, "Whole-structure tasks").

    The single-beam case ``beam_task``'s design vector (the tentacle's or finger's), every arm
    carrying it turned with the arm, the rigid body none, solved on the whole robot under the
    beam task's field steps. Targets: each arm's beam target placed where the arm is. Error:
    the mean over arms of Eq. 14, each arm in its own frame (:class:`~hmenv.objective.Arms`),
    summed over steps (Eq. 17). Overrides: the :class:`Task` keywords ``budget``,
    ``symmetry``, ``name``, ``description``.
    """

    name: str
    robot_builder: Callable[[Design], robots.Robot]
    beam_task: str

    def allowed(self) -> tuple[str, ...]:
        return _TASK_KEYWORDS

    def element_count(self, **overrides: Any) -> int:
        return self.build(**overrides).structure.n_elements

    def robot(self) -> robots.Robot:
        """The robot (with zero magnetization and fields) whose arms carry ``beam_task``'s beam."""
        beam = make(self.beam_task)
        zero = Design(np.zeros((beam.structure.n_elements, 3)), np.zeros((beam.n_steps, 3)))
        return self.robot_builder(zero)

    def build(self, **overrides: Any) -> Task:
        _check_overrides(self, overrides)
        beam = make(self.beam_task)
        robot = self.robot()
        space = arm_space(robot, beam.space, beam.space.fields)
        return Task(
            name=overrides.get("name", self.name),
            structure=robot.structure,
            space=space,
            targets=robot.targets([beam.targets]),
            budget=overrides.get("budget", beam.budget),
            description=overrides.get(
                "description",
                f"{self.beam_task} designed on the whole {robot.name} (3-D), mean arm Eq. 17; "
                f"the paper's lone-beam error {100 * paper.BEST_ERRORS[self.beam_task]:.2f} %",
            ),
            symmetry=overrides.get("symmetry", "auto"),
            comparison=Arms(robot.arm_nodes, robot.arm_rotations, beam.length),
        )


Case = CantileverCase | NetworkCase | RobotCase


def arm_space(
    robot: robots.Robot, beam_space: DesignSpace, fields: Sequence, per_arm: bool = False
) -> DesignSpace:
    """The design space of a robot whose arms carry ``beam_space``'s segments.

    Segment s of arm kind k (in kind order) magnetizes segment s's stretch of every arm of
    kind k, turned with the arm; with ``per_arm`` each arm has its own segments. Elements
    of no arm (rigid bodies) are inert. ``fields``: the robot's field-step specs.
    """
    beam_segment = beam_space.element_segment()
    if robot.arm_elements.shape[1] != beam_segment.size:
        raise ValueError(
            f"beam_space: made for {beam_segment.size} elements, the arms have "
            f"{robot.arm_elements.shape[1]}"
        )
    groups = (
        [[a] for a in range(len(robot.arm_kinds))]
        if per_arm
        else [
            np.flatnonzero(robot.arm_kinds == k).tolist()
            for k in range(int(robot.arm_kinds.max()) + 1)
        ]
    )
    element_map = [
        np.concatenate([robot.arm_elements[a][beam_segment == s] for a in arms])
        for arms in groups
        for s in range(beam_space.n_segments)
    ]
    n_el = robot.structure.n_elements
    rotations = np.repeat(np.eye(3)[None], n_el, axis=0)
    for elements, q in zip(robot.arm_elements, robot.arm_rotations, strict=True):
        rotations[elements] = q
    inert = np.setdiff1d(np.arange(n_el), robot.arm_elements.ravel())
    return DesignSpace.mapped(
        element_map,
        n_el,
        beam_space.magnetization,
        fields,
        inert=inert,
        rotations=rotations,
        graded=beam_space.graded,
    )


def _check_overrides(case: Case, overrides: dict) -> None:
    unknown = set(overrides) - set(case.allowed())
    if unknown:
        raise ValueError(
            f"overrides: unknown keyword(s) {sorted(unknown)} for task {case.name!r}; "
            f"allowed: {sorted(case.allowed())}"
        )


_CASES: dict[str, Case] = {
    **{name: CantileverCase(name, options) for name, options in _CANTILEVERS.items()},
    "chiral-network": NetworkCase("chiral-network"),
    "chiral-network-per-wall": NetworkCase("chiral-network-per-wall", per_wall=True),
    "swimmer-robot-parabola": RobotCase(
        "swimmer-robot-parabola", robots.swimmer, "swimmer-parabola"
    ),
    "swimmer-robot-sine": RobotCase("swimmer-robot-sine", robots.swimmer, "swimmer-sine"),
    "gripper-robot-sine": RobotCase("gripper-robot-sine", robots.gripper, "gripper-sine"),
    "gripper-robot-quarter": RobotCase("gripper-robot-quarter", robots.gripper, "gripper-quarter"),
}


def check_count(name: str, value: Any, high: int) -> int:
    """``value`` as an int, or ValueError naming ``name`` unless it is an int in [1, high]."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or not 1 <= value <= high:
        raise ValueError(f"{name}: expected an int in [1, {high}], got {value!r}")
    return int(value)


def case(name: str) -> Case:
    """The registered case ``name``; ValueError naming it if unknown."""
    if not isinstance(name, str) or name not in _CASES:
        raise ValueError(f"name: unknown task {name!r}; registered: {', '.join(_CASES)}")
    return _CASES[name]


def element_count(name: str, **overrides: Any) -> int:
    """The element count of ``make(name, **overrides)``, checked (a cantilever's without
    building the task)."""
    return case(name).element_count(**overrides)


def names() -> tuple[str, ...]:
    """Names of the registered tasks."""
    return tuple(_CASES)


def load(path: str | Path | TaskSource, **overrides: Any) -> Task:
    """The task of the task file at ``path`` (TOML, docs/taskfile.md), or of a recorded
    :class:`~hmenv.taskfile.TaskSource`; ``overrides`` (keywords of :meth:`Task.custom`, or
    of the base task's case) apply on top of the file's keys."""
    spec = taskfile.read_source(path) if isinstance(path, TaskSource) else taskfile.read(path)
    keywords = {**spec.keywords, **overrides}
    name = keywords.pop("name", spec.name)
    try:
        if spec.base is None:
            task = Task.custom(name=name, **keywords)
        else:
            task = dataclasses.replace(make(spec.base, **keywords), name=name)
    except ValueError as exc:
        raise ValueError(f"{spec.source.path}: {exc}") from None
    spec.warn_lengths(task.length)
    return dataclasses.replace(task, source=spec.source)


def is_task_file(name: str | Path) -> bool:
    """Whether ``name`` names a task file (ends in ``.toml``) rather than a registered task."""
    return str(name).endswith(".toml")


def make(name: str | Path, **overrides: Any) -> Task:
    """The registered task ``name`` built with ``overrides`` (the keywords its case takes), or,
    where ``name`` ends in ``.toml``, the task of that task file (:func:`load`).

    E.g. ``make("table3", n_elements=40, segments=20)`` (a cantilever case takes the keywords
    of :meth:`Task.custom`; targets that depend on L follow an overridden ``length``), or
    ``make("chiral-network", fields=[(0, 0, 0.05)])``. Unknown names and keywords raise
    ValueError naming them.
    """
    if is_task_file(name):
        return load(name, **overrides)
    return case(str(name)).build(**overrides)
