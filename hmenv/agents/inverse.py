"""Inverse statics: designs that hold the target in equilibrium, refined on true solves.

The equilibrium gap (:class:`hmenv.physics.gap.EquilibriumGap`) predicts where a design would
move the beam off its target, to first order, from the equilibrium equations at the target
shape: microseconds and no solve. This agent lets the gap propose designs and the true solver
judge them:

0. *The least-squares proposal.* Where each segment's magnetization is free in direction (a
   Hybrid or Polar domain) and each field is fixed or designed in magnitude along a direction,
   the gap's minimum over the whole space is found exactly: linear least squares in the
   magnetizations, variable projection over the field magnitudes
   (:func:`least_squares_proposal`). A target that some design of the space holds in
   equilibrium (a planted target, a shape measured on a real beam) is so recovered exactly,
   unless a segment is a single element: then the target fixes only its torque, not its
   magnetization's component along the field.
   It is solved right after the warm start, and the first local run starts from it where it
   beats x0 (or, without x0, is trusted as below).
1. *Proposals.* Where the magnetization is a set of values along one direction and the fields
   are fixed (Table 2), the gap is a least-squares form in the segments' values, and the
   ``candidates`` designs of smallest gap are found exactly among all |levels|^segments of
   them (a depth-first lattice search, Schnorr-Euchner order, pruned by the k-th best). In every
   other domain L-BFGS-B minimises the gap over the task's continuous relaxation from
   ``starts`` random points, and the distinct minima are the proposals, snapped to the levels.
2. *Judging.* The proposals are solved (one forward solve each, in parallel batches), best gap
   first, with at most ``share`` of the budget.
3. *Refining.* From the best solved proposals the gradient agent's local search runs on true
   solves (:mod:`hmenv.agents.gradient`): the level search from a set-valued proposal, and from a
   continuous one the descent in the relaxation, the snap, the polish and the level search.
   Only a proposal whose solved error is within ``trust`` times the least error the gap
   predicts for any proposal is refined: further off, the ramp has reached another equilibrium
   than the one the gap saw, and a local search from there is wasted. Budget left then goes to
   multi-start L-BFGS-B from random points.
4. *Field-aligned starts*, where no proposal of the gap is trusted and every field is fixed:
   every segment magnetized at the domain's largest |M|, at a small angle (``offsets``) from
   the field as the segment lies in the target shape, turned to either side. In the target
   shape such a design is near its magnetic minimum: every segment nearly along the field,
   which stiffens the beam against leaving the plane, with a small couple of one sense on
   each. The local descent from there finds the few segments that must turn across the field
   to hold the curvature (on Table 3 the two at the tip), where a search from random designs
   keeps meeting designs the ramp does not take into the target, or that leave the plane. The
   starts are solved, and the gradient agent's local run descends from the ``refined`` best
   of them. Budget left then goes to the memetic agent's search
   (:func:`hmenv.agents.gradient.memetic_search`), as it does at once on a task without a gap.

The gap knows neither the ramp nor stability in 3-D: a design may hold the target as an
equilibrium the ramp from the straight beam does not reach, and the solves rank the proposals
for that. On Table 3 (a semicircle against the field) the minima of the gap are such designs
(solved, 50 to 700 times the least error predicted), and the field-aligned starts find its
best designs instead. Only the cantilevers in the x-z plane with the whole-node comparison
have a gap; on other tasks the agent is the memetic agent. Gap evaluations are not charged to
the budget (a proposal phase costs about a second of wall time, which the history records).
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from scipy.optimize import minimize

from hmenv.design import Design
from hmenv.objective import WHOLE, total_error
from hmenv.physics.gap import IN_PLANE, EquilibriumGap, chord_rotations
from hmenv.robust import RobustTask
from hmenv.spaces import Discrete, FieldAlong, FixedField, Hybrid, Polar, bin_centre
from hmenv.tasks import Task

from .base import Callback, GradientTask, RunResult, setting
from .gradient import (
    GRADIENT_COST,
    Memetic,
    _descend,
    _distinct_best,
    _Exhausted,
    _level_search,
    _Oracle,
    memetic_search,
    start_run,
)


def best_lattice_points(a: np.ndarray, basis: np.ndarray, levels: np.ndarray, k: int):
    """The ``k`` vectors v in levels^s of smallest |a - basis v|^2, with those values, best first.

    ``a`` (p,), ``basis`` (p, s), ``levels`` (l,): exact (a depth-first search over the
    coordinates in the triangular form of a QR factorisation of ``basis``, trying each
    coordinate's values nearest first and pruning by the k-th best found). Returns (values
    (m,), vectors (m, s)), m = min(k, l^s).
    """
    q, r = np.linalg.qr(basis)
    y = q.T @ a
    base = float(a @ a - y @ y)  # the part of |a|^2 outside the basis' span
    s = r.shape[1]
    kept: list[tuple[float, int, np.ndarray]] = []  # a max-heap on the value: (-value, n, v)
    v = np.zeros(s)
    count = 0

    def bound() -> float:
        return -kept[0][0] if len(kept) == k else math.inf

    def visit(i: int, partial: float) -> None:
        nonlocal count
        if i < 0:
            count += 1
            heapq.heappush(kept, (-partial, count, v.copy()))
            if len(kept) > k:
                heapq.heappop(kept)
            return
        centre = y[i] - r[i, i + 1 :] @ v[i + 1 :]
        costs = (centre - r[i, i] * levels) ** 2
        for j in np.argsort(costs, kind="stable"):
            if partial + costs[j] >= bound():
                break
            v[i] = levels[j]
            visit(i - 1, partial + costs[j])

    visit(s - 1, 0.0)
    best = sorted(kept, key=lambda item: (-item[0], item[1]))
    values = np.array([base - neg for neg, _, _ in best])
    return values, np.array([vec for _, _, vec in best]).reshape(len(best), s)


def equilibrium_gap(task: Task) -> EquilibriumGap | None:
    """The task's gap, or None where it has none: not a planar cantilever compared node by
    node, or a design space with magnetizations or fields out of the x-z plane (checked on
    random designs of it)."""
    if task.comparison != WHOLE:
        return None
    mag, fields, _ = task.space.decode_arrays(
        np.random.default_rng(0).uniform(-1, 1, (8, task.dimension))
    )
    if np.abs(mag[..., 1]).max() > 0.0 or np.abs(fields[..., 1]).max() > 0.0:
        return None
    try:
        return EquilibriumGap(task.structure, task.targets)
    except ValueError:
        return None


def _lattice_proposals(task: Any, gap: EquilibriumGap, count: int) -> np.ndarray | None:
    """(m, d) designs of the task's own space of smallest gap, exactly, where the domain is a
    set of values along one direction with every field fixed; None otherwise."""
    space = task.space
    domain = space.magnetization
    if not isinstance(domain, Discrete) or not all(isinstance(f, FixedField) for f in space.fields):
        return None
    direction = np.asarray(domain.direction, float)
    n_el = space.n_elements
    directions = np.broadcast_to(direction, (n_el, 3))
    if space.rotations is not None:
        directions = np.einsum("eij,j->ei", np.asarray(space.rotations), direction)
    if np.abs(directions[:, 1]).max() > 0.0:
        return None
    fields = np.array([f.field for f in space.fields])
    a, jac = gap.linear_form(fields)
    basis = _segment_basis(space, jac, directions[:, IN_PLANE, None])[..., 0]
    levels = np.asarray(domain.values, float)
    _, values = best_lattice_points(a, basis, levels, count)
    index = np.abs(values[..., None] - levels).argmin(axis=-1)
    return bin_centre(index, len(levels))


def _segment_basis(space: Any, jac: np.ndarray, maps: np.ndarray) -> np.ndarray:
    """(p, n_seg, k): the gap's linear form ``jac`` (p, n_el, 2) in each segment's k
    coordinates, ``maps`` (n_el, 2, k) taking them to the element's in-plane M (inert elements
    left out)."""
    segment = space.element_segment()
    basis = np.zeros((jac.shape[0], space.n_segments, maps.shape[2]))
    for e in np.flatnonzero(segment >= 0):
        basis[:, segment[e]] += jac[:, e] @ maps[e]
    return basis


def least_squares_proposal(
    task: Any, gap: EquilibriumGap, fields: np.ndarray | None = None
) -> np.ndarray | None:
    """(d,) the design of ``task``'s own space nearest the gap's least-squares minimum; None
    where the space has coordinates this does not cover (a domain other than Hybrid or Polar,
    a graded shear modulus, a field other than fixed or along one direction).

    At fixed fields the gap is linear in each segment's in-plane magnetization, a linear
    least-squares problem solved exactly. The magnitudes of the fields along their directions
    enter bilinearly: they are found by variable projection, L-BFGS-B over the magnitudes alone
    on the log of the least-squares residual and its exact gradient, from ``fields`` (n_steps,
    3) T (a warm start's) and from a quarter and three quarters along each bound. Where every
    field is designed the gap fixes only the product of M and B, and the scale (of either sign)
    is taken that puts the segments' |M| nearest the domain's levels (or within its bound). A
    target that a design of the space holds in equilibrium is so recovered exactly, unless a
    segment is a single element (then its magnetization's component along the field is free).
    A magnetization beyond the domain's largest |M| is shortened to it.
    """
    space = task.space
    specs = space.fields
    if (
        not isinstance(space.magnetization, Hybrid | Polar)
        or space.graded
        or not all(isinstance(f, FixedField | FieldAlong) for f in specs)
    ):
        return None
    directions = np.array([f.field if isinstance(f, FixedField) else f.direction for f in specs])
    free = np.array([isinstance(f, FieldAlong) for f in specs])
    a, jac = gap.linear_form(directions)  # the free steps' rows at a unit field
    n_seg, segment = space.n_segments, space.element_segment()
    turn = np.broadcast_to(np.eye(3), (space.n_elements, 3, 3))
    if space.rotations is not None:
        turn = np.asarray(space.rotations, float)
    in_plane = turn[:, IN_PLANE][:, :, IN_PLANE]  # (n_el, 2, 2): segment's M_xz -> element's
    basis = _segment_basis(space, jac, in_plane).reshape(gap.n_steps, -1, 2 * n_seg)  # by step
    a = a.reshape(gap.n_steps, -1)

    def fit(beta: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        scaled = np.where(free, beta, 1.0)[:, None, None] * basis
        m, *_ = np.linalg.lstsq(scaled.reshape(a.size, -1), a.ravel(), rcond=None)
        residual = a - scaled @ m
        return float((residual**2).sum()), m, residual

    low = np.array([f.low if isinstance(f, FieldAlong) else 1.0 for f in specs])
    high = np.array([f.high if isinstance(f, FieldAlong) else 1.0 for f in specs])
    unit = np.maximum(np.abs(low), np.abs(high))  # t = beta / unit, of order 1
    tiny = 1e-300

    def projected(t: np.ndarray) -> tuple[float, np.ndarray]:
        """log of the residual (its minimum is many decades deep, and narrow) and its gradient
        in t, by variable projection."""
        value, m, residual = fit(np.where(free, t * unit, 1.0))
        grad = -2.0 * np.einsum("kp,kp->k", residual, basis @ m) * unit
        return np.log(value + tiny), np.where(free, grad, 0.0) / (value + tiny)

    beta = np.ones(len(specs))
    if free.any():
        # a quarter and three quarters of the way along each free bound (not 0, where a step's
        # rows vanish), and the warm start's
        index = np.flatnonzero(free)
        corners = (
            itertools.product((0.25, 0.75), repeat=index.size)
            if index.size <= 3
            else [(0.25,) * index.size, (0.75,) * index.size]
        )
        starts = []
        for q in corners:
            start = np.ones(len(specs))
            start[index] = low[index] + np.array(q) * (high[index] - low[index])
            starts.append(start)
        if fields is not None:
            starts.insert(0, np.clip(np.einsum("kc,kc->k", fields, directions), low, high))
        found = [
            minimize(projected, x / unit, jac=True, method="L-BFGS-B",
                     bounds=list(zip(low / unit, high / unit, strict=True)))
            for x in starts
        ]  # fmt: skip
        beta = min(found, key=lambda r: r.fun).x * unit
    _, m, _ = fit(beta)
    seg_m = m.reshape(n_seg, 2)
    if free.all():
        scale = _magnitude_scale(space.magnetization, np.hypot(*seg_m.T), beta, low, high)
        seg_m, beta = seg_m / scale, beta * scale
    if not np.isfinite(seg_m).all():
        return None
    # within the domain's largest |M| (for a target no design holds, the minimum can be anywhere)
    magnitude = np.hypot(*seg_m.T)
    largest = space.magnetization.max_magnitude
    seg_m *= (np.minimum(magnitude, largest) / np.maximum(magnitude, tiny))[:, None]
    seg_m3 = np.zeros((n_seg, 3))
    seg_m3[:, IN_PLANE] = seg_m
    magnetization = np.zeros((space.n_elements, 3))
    inside = segment >= 0
    magnetization[inside] = np.einsum("eij,ej->ei", turn[inside], seg_m3[segment[inside]])
    designed = np.where(free, beta, 1.0)[:, None] * directions
    return space.encode(Design(magnetization=magnetization, fields=designed))


def _magnitude_scale(
    domain: Hybrid | Polar, magnitudes: np.ndarray, beta: np.ndarray, low, high
) -> float:
    """The factor c (of either sign: a field and a magnetization both reversed give the same
    torques) that takes (M, B) to (M / c, c B) so that the segments' ``magnitudes`` (n_seg,) A/m
    lie nearest the Hybrid domain's levels, or within the Polar domain's bound, with every field
    magnitude c ``beta`` (n_steps,) T within [``low``, ``high``]; the one nearest 1 among
    equals."""
    lo, hi = -np.inf, np.inf
    for b, bottom, top in zip(beta, low, high, strict=True):
        if b != 0.0:
            ends = sorted((bottom / b, top / b))
            lo, hi = max(lo, ends[0]), min(hi, ends[1])
    if isinstance(domain, Polar):
        ratios = [1.0, magnitudes.max(initial=0.0) / domain.high]
    else:
        levels = np.asarray(domain.magnitudes, float)
        ratios = [1.0, *(m / v for m in magnitudes for v in levels if m > 0.0 and v > 0.0)]
    candidates = np.clip(np.concatenate([ratios, np.negative(ratios)]), lo, hi)
    candidates = candidates[np.abs(candidates) > 1e-12]
    if candidates.size == 0:
        return 1.0
    scaled = magnitudes[None, :] / np.abs(candidates)[:, None]
    if isinstance(domain, Polar):
        misfit = np.maximum(scaled - domain.high, 0.0)
    else:
        misfit = np.abs(scaled[..., None] - levels).min(-1)
    order = np.lexsort((np.abs(np.log(np.abs(candidates))), (misfit**2).sum(axis=1)))
    return float(candidates[order[0]])


def _relaxed_proposals(
    task: Any, gap: EquilibriumGap, starts: int, rng: np.random.Generator
) -> list[np.ndarray]:
    """Distinct minima (d,) of the gap over the task's relaxation, best first, from ``starts``
    random points (L-BFGS-B on its exact gradient, chained through the relaxed decode)."""
    space = task.relaxed().space

    def fun(u):
        mag, fields, shear = space.decode_arrays(u[None])
        g = None if shear is None else shear[0]
        value, d_m, d_b, d_g = gap.value_and_grad(mag[0], fields[0], g)
        return value, space.decode_vjp(u, d_m, d_b, d_g if g is not None else None)

    found = []
    for _ in range(starts):
        res = minimize(fun, rng.uniform(-1.0, 1.0, task.dimension), jac=True, method="L-BFGS-B",
                       bounds=[(-1.0, 1.0)] * task.dimension)  # fmt: skip
        found.append((float(res.fun), res.x))
    return _distinct_best(found, starts)


def aligned_proposals(task: Any, offsets: tuple[float, ...]) -> np.ndarray | None:
    """(m, d) designs of the task's relaxation, m = 2 len(offsets) per field step: every
    segment magnetized at the domain's largest |M|, turned by each of ``offsets`` (degrees)
    to either side of the step's field, as the segment lies in the step's target shape (its
    chord's angle against the reference chord, in the x-z plane). None where a field is a
    design coordinate (no field to align with)."""
    space = task.space
    if not all(isinstance(f, FixedField) for f in space.fields):
        return None
    fields = np.array([f.field for f in space.fields], float)
    magnitude = space.magnetization.max_magnitude
    relaxed = task.relaxed().space
    reference = np.diff(task.structure.nodes, axis=0)
    designs = []
    for target, field in zip(task.targets, fields, strict=True):
        turned = -chord_rotations(reference, np.diff(target, axis=0))  # rad, x towards +z
        for offset in np.radians(np.concatenate([offsets, np.negative(offsets)])):
            angle = np.arctan2(field[2], field[0]) + offset - turned  # in the reference frame
            m = np.zeros((space.n_elements, 3))
            m[:, 0], m[:, 2] = magnitude * np.cos(angle), magnitude * np.sin(angle)
            designs.append(relaxed.encode(Design(magnetization=m, fields=fields)))
    return np.array(designs)


def _snapped(task: Any, relaxed: Any) -> np.ndarray:
    """(m, d) designs of the task's own space nearest the designs ``relaxed`` (m, d) of its
    relaxation (each set coordinate snapped to its nearest level)."""
    space = task.relaxed().space
    return np.array([task.space.encode(space.decode(x)) for x in relaxed])


@dataclass(frozen=True, kw_only=True)
class InverseStatics(Memetic):
    """Designs proposed by the equilibrium gap, judged and refined on true solves
    (``agents.make("inverse")``; module docstring).

    Its memetic part is a :class:`hmenv.agents.Memetic`: the settings ``global_share``,
    ``polished`` (the memetic search where no proposal is trusted or the task has no gap),
    ``iterations``, ``polish_iterations``, ``level_moves`` and ``level_batch`` (every local
    run) are that agent's, with its defaults and checks. Warm start: ``x0`` is scored (one
    solve), then the least-squares proposal (one more, where the space has one), and the
    first local run descends from the better of them, its levels held; the proposals then
    have the budget left.

    Args (besides :class:`~hmenv.agents.Memetic`'s):
        candidates: designs the gap proposes in a set-valued domain with fixed fields (the
            exact best of the lattice); None: as many as ``share`` of the budget pays for.
        starts: L-BFGS-B runs on the gap in every other domain (their distinct minima are the
            proposals); at most as many as ``share`` of the budget pays for.
        share: fraction of the budget the proposals may take, in (0, 1].
        refined: how many of the best solved proposals the local search starts from.
        trust: a proposal is refined only if its solved error is at most this many times the
            least error the gap predicts for any proposal (else the ramp reached another
            equilibrium than the one the gap saw).
        offsets: angles (degrees, each in (0, 90)) of the field-aligned starts from the
            field, on either side.
    """

    candidates: int | None = setting(None, low=1, high=10**6, per_budget=True)
    starts: int = setting(16, low=1, high=10**4, per_budget=True)
    share: float = setting(0.6, low=0.0, high=1.0, open_low=True)
    refined: int = setting(4, low=1, high=10**4, per_budget=True)
    trust: float = setting(10.0, low=1.0, high=1e6)
    offsets: tuple[float, ...] = setting(
        (5.0, 10.0, 20.0, 30.0, 45.0), low=0.0, high=90.0, open_low=True
    )

    name: ClassVar[str] = "inverse"

    def __post_init__(self):
        super().__post_init__()
        if max(self.offsets) >= 90.0:
            raise ValueError(f"offsets: expected angles in (0, 90) degrees, got {self.offsets!r}")

    def run(
        self,
        task: GradientTask,
        budget: int | None = None,
        seed: int = 0,
        callback: Callback | None = None,
        force: bool = False,
    ) -> RunResult:
        """Minimise ``task``'s error with at most ``budget`` solves (gradients cost 2); the gap
        needs a :class:`hmenv.tasks.Task` (its structure and targets), or a
        :class:`hmenv.robust.RobustTask` (the proposals are those of the task it wraps, judged
        on the robust error): on any other task this is the memetic agent."""
        oracle = start_run(self, task, budget, seed, callback, GRADIENT_COST + 1, force)
        rng = np.random.default_rng(seed)
        base = task.task if isinstance(task, RobustTask) else task
        gap = equilibrium_gap(base) if isinstance(base, Task) else None
        try:
            self._first_runs(oracle, base, gap)
            if gap is None or not self._from_proposals(oracle, base, gap, rng):
                if gap is not None:
                    self._from_aligned(oracle, base)
                memetic_search(oracle, self, seed)
            while True:
                _descend(oracle, rng.uniform(-1.0, 1.0, task.dimension), self)
        except _Exhausted:
            pass
        return oracle.result(self, seed, oracle.task)

    def _first_runs(self, oracle: _Oracle, task: Any, gap: EquilibriumGap | None) -> None:
        """Score the warm start x0 and the gap's least-squares proposal (one solve each, where
        there are), and make the first local run's start the better of them: the proposal
        with its levels held, if it beats x0 or, without x0, is trusted (:meth:`_trusted`);
        otherwise x0, with its levels held too (a warm start is taken to be near: on the 3-D
        planted swimmer targets, from the designer's proposals, 4.12 % against 4.44 % for a
        descent in the relaxation)."""
        x0 = None if self.x0 is None else np.array(self.x0)
        x0_error = math.inf if x0 is None else oracle.value(oracle.task, x0)
        fields = None if x0 is None else task.space.decode(x0).fields
        proposal = None if gap is None else least_squares_proposal(task, gap, fields)
        if proposal is not None:
            error = oracle.value(oracle.task, proposal)
            if error < x0_error and (
                x0 is not None or self._trusted(task, gap, proposal[None], np.array([error])).size
            ):
                _descend(oracle, proposal, self, relax=False)
                return
        if x0 is not None:
            _descend(oracle, x0, self, relax=False)

    def _from_proposals(self, oracle: _Oracle, task: Any, gap: EquilibriumGap, rng) -> bool:
        """Solve the gap's proposals of ``task`` (the oracle's, or the one it wraps) and refine
        the trusted ones; False if none was."""
        allowed = max(1, int(self.share * oracle.budget))
        count = allowed if self.candidates is None else min(self.candidates, allowed)
        lattice = _lattice_proposals(task, gap, count)
        if lattice is not None and oracle.levels is not None:  # a set-valued domain has levels
            errors = oracle.values(oracle.task, lattice)
            trusted = self._trusted(task, gap, lattice, errors)
            for i in trusted:
                _level_search(oracle, oracle.levels, lattice[i], float(errors[i]), self)
            return trusted.size > 0
        # each start may become a solve: no more of them than the proposals' share pays for
        relaxed = _relaxed_proposals(task, gap, min(self.starts, allowed), rng)[:allowed]
        snapped = _snapped(task, relaxed)
        errors = oracle.values(oracle.task, snapped)
        trusted = self._trusted(task, gap, snapped, errors)
        for i in trusted:
            _descend(oracle, relaxed[i], self)
        return trusted.size > 0

    def _from_aligned(self, oracle: _Oracle, task: Any) -> None:
        """Solve the field-aligned starts of ``task`` (the oracle's, or the one it wraps) and
        descend from the ``refined`` best of them."""
        relaxed = aligned_proposals(task, self.offsets)
        if relaxed is None:
            return
        snapped = _snapped(task, relaxed)
        errors = oracle.values(oracle.task, snapped)
        for i in np.argsort(errors, kind="stable")[: self.refined]:
            _descend(oracle, relaxed[i], self)

    def _trusted(self, task, gap, X, errors) -> np.ndarray:
        """Indices of the ``refined`` best solved proposals X (n, d) whose solved ``errors``
        are within ``trust`` times the least error the gap predicts for any of them, best
        first."""
        predicted = min(
            float(total_error(gap.predicted_nodes(d.magnetization, d.fields, d.shear_modulus),
                              task.targets))
            for d in task.space.decode_batch(X[: len(errors)])
        )  # fmt: skip
        order = np.argsort(errors, kind="stable")[: self.refined]
        return order[errors[order] <= self.trust * predicted]
