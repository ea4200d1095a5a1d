"""Gradient agents on the exact adjoint: multi-start L-BFGS-B, and CMA-ES polished by it.

Both need ``task.value_and_grad(X) -> (errors (n,), gradients (n, d))`` and ``task.relaxed()``
(a :class:`~hmenv.agents.base.GradientTask`; :class:`hmenv.tasks.Task` is one). The budget
counts a forward solve as 1 and a value-and-gradient as 2 (a solve plus the adjoint's
back-substitutions, measured at about 1.1 to 1.5 solves by ``experiments/bench_adjoint.py``),
and is never exceeded.

Set coordinates (|M| levels, discrete M) have no derivative. A local run moves them in the
task's continuous relaxation (|M| continuous in [0, max], discrete M between its extreme
values), then snaps them to the nearest levels and polishes the continuous coordinates (angles,
fields) again with the levels held. Only designs of the task's own space are scored.

Snapping lands where the relaxed optimum was, not at the best design of the levels (on Table 2
a relaxed optimum of 0.1 % snaps to 1-11 %), so a local run ends with a *level search*. Its
neighbours move one set coordinate to any other of its levels, or two at once: a single level
changes the magnetic couple of every segment between it and the clamp, so the good moves
are often pairs that shift magnetization along the beam. The relaxed gradient ranks them by
the error a first-order model predicts, |error + gradient·Δ| (a lower bound where the error is
one norm of a residual linear in the design); the ``level_moves`` best ranked are tried a few
at a time (one parallel batch of ``level_batch``), the best of the first batch that lowers the
error is kept, the continuous coordinates are polished again, and so on until none of them
lowers the error. Ranking by the predicted change itself does worse: the moves it puts first
overshoot, and the improving ones sit where the model predicts little change.

Why L-BFGS-B and not Adam: the error is smooth and deterministic between the rare jumps, so a
quasi-Newton model of its curvature converges in tens of gradients where a first-order method
with a step size needs hundreds; L-BFGS-B also keeps the box [-1, 1]^d exactly (a projected
method), with no step size to tune per task.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from scipy.optimize import minimize

from hmenv.spaces import bin_centre, bin_index

from .base import Agent, Callback, GradientTask, RunResult, RunTrace, check_int, setting

#: Budget charged for one value-and-gradient, in forward solves.
GRADIENT_COST = 2


class _Exhausted(Exception):
    """The budget cannot pay for the next evaluation."""


class _Undefined(Exception):
    """The gradient is undefined here (a jump or an unconverged step): end the local run."""


class _Oracle(RunTrace):
    """The evaluations of one run, on its books: each is charged first (_Exhausted when the
    budget cannot pay for it or the callback stopped the run), then recorded. The callback's
    state is the oracle (``solves``: what it charged).

    Until a design of the task's own space is scored, one solve of the budget is kept back
    from the relaxation's evaluations; :meth:`result` spends it on the best relaxed design,
    snapped to the levels, if the run scored none (a budget too small for a whole local run).
    """

    def __init__(self, task: GradientTask, budget: int, callback: Callback | None):
        super().__init__(budget, callback)
        self.task = task
        self.levels = _Levels(task) if _has_levels(task) else None
        self.relaxed_error, self.relaxed_x = math.inf, None

    def _room(self, task: GradientTask) -> int:
        """Solves ``task``'s evaluations may still charge."""
        kept = 1 if task is not self.task and self.best_x is None else 0
        return self.budget - self.used - kept

    def _charge(self, task: GradientTask, cost: int) -> None:
        if self.stopped or cost > self._room(task):
            raise _Exhausted
        self.charge(cost)

    def _record(self, task: GradientTask, X: np.ndarray, errors: np.ndarray) -> None:
        if task is not self.task and errors.min() < self.relaxed_error:
            self.relaxed_error, self.relaxed_x = float(errors.min()), X[np.argmin(errors)].copy()
        self.record(X, errors, self, scored=task is self.task)

    def value(self, task: GradientTask, x: np.ndarray) -> float:
        return float(self.values(task, x[None])[0])

    def values(self, task: GradientTask, X: np.ndarray) -> np.ndarray:
        """Errors of the designs X (n, d), one batch; only the first rows the budget pays for
        are evaluated (at least one, or _Exhausted)."""
        n = min(X.shape[0], self._room(task))
        self._charge(task, max(n, 1))
        errors = np.asarray(task.evaluate(X[:n]), float)
        self._record(task, X[:n], errors)
        return errors

    def value_and_grad(self, task: GradientTask, x: np.ndarray) -> tuple[float, np.ndarray]:
        self._charge(task, GRADIENT_COST)
        errors, grads = task.value_and_grad(x[None])
        self._record(task, x[None], np.asarray(errors[:1], float))
        if not np.isfinite(grads).all():
            raise _Undefined
        return float(errors[0]), grads[0]

    def relaxed_start(self, x: np.ndarray) -> np.ndarray:
        """A design x (d,) of the task's own space as the start of a relaxed local run (the
        same design in the relaxation; x itself where the task has no set coordinates)."""
        return x if self.levels is None else self.levels.to_relaxed(x)

    def result(self, *args: Any, **kwargs: Any) -> RunResult:
        if self.best_x is None and self.levels is not None and self.relaxed_x is not None:
            x = self.levels.snap(self.relaxed_x)[None]  # on the solve kept back for it
            self.charge(1)
            self.record(x, np.asarray(self.task.evaluate(x), float), self)
        return super().result(*args, **kwargs)


def _local(
    oracle: _Oracle,
    task: GradientTask,
    x0: np.ndarray,
    fixed: np.ndarray,
    iterations: int,
    error0: float = math.inf,
) -> tuple[np.ndarray, float]:
    """L-BFGS-B from ``x0`` (of error ``error0``, if known) on ``task`` with the coordinates
    ``fixed`` (bool (d,)) held.

    Returns the best point it evaluated and its error, or (x0, error0) when it took no better
    step.
    """
    best = {"x": x0.copy(), "error": error0}

    def fun(x):
        error, grad = oracle.value_and_grad(task, x)
        if error < best["error"]:
            best["x"], best["error"] = x.copy(), error
        return error, np.where(fixed, 0.0, grad)

    bounds = [(v, v) if hold else (-1.0, 1.0) for v, hold in zip(x0, fixed, strict=True)]
    try:
        minimize(fun, x0, jac=True, method="L-BFGS-B", bounds=bounds,
                 options={"maxiter": iterations})  # fmt: skip
    except _Undefined:
        pass
    return best["x"], best["error"]


class _Levels:
    """The set coordinates of a task and their levels in its relaxation.

    ``relaxed_value[i, j]`` is the relaxed coordinate i at level j of set coordinate i (NaN
    past its levels). It assumes what every domain of :mod:`hmenv.spaces` does: the
    relaxation keeps the layout, and relaxes a set coordinate into the coordinate at the same
    index, whose value depends on that level alone.
    """

    def __init__(self, task: GradientTask):
        self.space = task.space
        self.relaxed = task.relaxed()
        self.counts = np.asarray(task.space.levels)
        self.index = np.flatnonzero(self.counts > 0)
        counts = self.counts[self.index]
        self.relaxed_value = np.full((task.dimension, int(counts.max(initial=0))), np.nan)
        for j in range(self.relaxed_value.shape[1]):
            u = np.zeros(task.dimension)
            u[self.index] = bin_centre(np.minimum(j, counts - 1), counts)
            v = self.relaxed.space.encode(task.space.decode(u))[self.index]
            self.relaxed_value[self.index, j] = np.where(j < counts, v, np.nan)

    def snap(self, x: np.ndarray) -> np.ndarray:
        """x (d,) of the relaxation as the nearest design of the task's own space (each set
        coordinate at its nearest level)."""
        return self.space.encode(self.relaxed.space.decode(x))

    def level(self, x: np.ndarray) -> np.ndarray:
        """Level of each set coordinate of x (d,)."""
        return bin_index(x[self.index], self.counts[self.index])

    def to_relaxed(self, x: np.ndarray) -> np.ndarray:
        """x (d,) of the task's space as a point of its relaxation (the same design)."""
        u = x.copy()
        u[self.index] = self.relaxed_value[self.index, self.level(x)]
        return u

    def moves(self, x: np.ndarray, error: float, gradient: np.ndarray, limit: int) -> np.ndarray:
        """The ``limit`` most promising designs next to x (d,) of ``error``, (m, d), best first.

        The neighbours: one set coordinate at any other of its levels, or two at any others.
        ``gradient`` (d,) is the relaxed one at x; a move Δ (in the relaxation) is ranked by
        |error + gradient·Δ|, a lower bound of the error after it where the error is one norm
        of a residual linear in the design (the triangle inequality): a move the first-order
        model sends far below zero overshoots as surely as one it sends up.
        """
        current = self.level(x)
        values = self.relaxed_value[self.index]  # (s, k) NaN past a coordinate's levels
        at = np.arange(current.size)
        change = gradient[self.index, None] * (values - values[at, current][:, None])
        change[at, current] = np.nan  # a move changes every coordinate it names
        a, b = np.triu_indices(current.size, 1)
        pair = change[a, :, None] + change[b, None, :]  # (pairs, k, k)
        key = np.abs(error + np.concatenate([change.ravel(), pair.ravel()]))
        best = np.argsort(np.where(np.isnan(key), np.inf, key), kind="stable")
        best = best[np.isfinite(key[best])][:limit]
        k = values.shape[1]
        rows = np.repeat(x[None], best.size, axis=0)
        for row, m in zip(rows, best, strict=True):
            if m < change.size:  # one coordinate
                moved = [divmod(int(m), k)]
            else:
                p, ja, jb = np.unravel_index(m - change.size, pair.shape)
                moved = [(a[p], ja), (b[p], jb)]
            for c, j in moved:
                i = self.index[c]
                row[i] = bin_centre(j, int(self.counts[i]))
        return rows


def _level_search(
    oracle: _Oracle, levels: _Levels, x: np.ndarray, error: float, agent: LBFGS | Memetic
) -> None:
    """From the design x (d,) of ``error``: the level search of the module docstring, with the
    ``agent``'s ``level_moves`` moves per round, ``level_batch`` per evaluation, and
    ``polish_iterations`` L-BFGS-B iterations after each kept move."""
    task = oracle.task
    continuous = np.asarray(task.space.levels) == 0
    while True:
        try:
            _, gradient = oracle.value_and_grad(levels.relaxed, levels.to_relaxed(x))
        except _Undefined:
            gradient = np.zeros(task.dimension)  # no ranking: the moves in plain order
        moves = levels.moves(x, error, gradient, agent.level_moves)
        for start in range(0, moves.shape[0], agent.level_batch):
            chunk = moves[start : start + agent.level_batch]
            errors = oracle.values(task, chunk)
            k = int(np.argmin(errors))
            if errors[k] < error:
                x, error = chunk[k], float(errors[k])
                break
        else:
            return  # none of the most promising moves lowers the error
        if continuous.any():
            x, error = _local(oracle, task, x, ~continuous, agent.polish_iterations, error)


def _descend(oracle: _Oracle, x0: np.ndarray, agent: LBFGS | Memetic, relax: bool = True) -> None:
    """One local run from ``x0``, with the ``agent``'s iterations (:class:`LBFGS` fields).

    Where the task has set coordinates and ``relax``: descend in the relaxed space, snap to the
    levels, score, polish the continuous coordinates and search the levels; otherwise descend
    in the task's own space with the set coordinates held at x0's levels.
    """
    task, levels = oracle.task, oracle.levels
    held = np.asarray(task.space.levels) > 0
    if levels is None or not relax:
        _local(oracle, task, x0, held, agent.iterations)
        return
    x, _ = _local(oracle, levels.relaxed, x0, np.zeros_like(held), agent.iterations)
    snapped = levels.snap(x)
    error = oracle.value(task, snapped)
    if not held.all():  # polish the continuous coordinates with the levels held
        snapped, error = _local(oracle, task, snapped, held, agent.polish_iterations, error)
    _level_search(oracle, levels, snapped, error, agent)


def _warm_start(oracle: _Oracle, agent: LBFGS | Memetic, relax: bool = True) -> None:
    """Where the ``agent`` has a warm start x0: score it (one solve), then make it the first
    local run's start (:func:`_descend`, in the relaxation if ``relax``)."""
    if agent.x0 is None:
        return
    x = np.array(agent.x0)
    oracle.value(oracle.task, x)
    _descend(oracle, oracle.relaxed_start(x) if relax else x, agent, relax)


def start_run(
    agent: Agent[Any],
    task: GradientTask,
    budget: int | None,
    seed: int,
    callback,
    least: int,
    force: bool = False,
) -> _Oracle:
    """The oracle of ``agent``'s run of ``budget`` solves (None: the task's), at least
    ``least``; checks the budget, the seed and the settings for the run (``force``: see
    :meth:`Agent.check_run`)."""
    budget = task.budget if budget is None else budget
    check_int("budget", budget, least)
    check_int("seed", seed, 0)
    agent.check_run(int(task.dimension), budget, force)
    return _Oracle(task, budget, callback)


@dataclass(frozen=True, kw_only=True)
class LocalSettings:
    """The settings of every local run of the gradient agents (see :class:`LBFGS`)."""

    iterations: int = setting(30, low=1, high=10**4)
    polish_iterations: int = setting(30, low=1, high=10**4)
    level_moves: int = setting(16, low=1, high=10**5)
    level_batch: int = setting(4, low=1, high=10**4, per_budget=True)


@dataclass(frozen=True, kw_only=True)
class LBFGS(LocalSettings, Agent[GradientTask]):
    """Multi-start L-BFGS-B on the exact adjoint gradient (``agents.make("lbfgs")``).

    Each start is uniform in the (relaxed) box; see the module docstring for set coordinates.
    Warm start: ``x0`` is scored (one solve), then the first start (in the relaxation, the
    same design); the later starts are uniform.

    Args:
        iterations: L-BFGS-B iterations per local run.
        polish_iterations: iterations of the polish after snapping to the levels, and after
            each move the level search keeps.
        level_moves: moves the level search tries per round at most, best ranked first.
        level_batch: moves evaluated together (one parallel batch) in the level search.
        relax: move set coordinates in the relaxation and snap them (True), or hold each
            start's random levels and descend in the continuous coordinates alone (False).
    """

    relax: bool = setting(True)

    name: ClassVar[str] = "lbfgs"
    uses_gradient: ClassVar[bool] = True

    def run(
        self,
        task: GradientTask,
        budget: int | None = None,
        seed: int = 0,
        callback: Callback | None = None,
        force: bool = False,
    ) -> RunResult:
        """Minimise ``task``'s error with at most ``budget`` solves (gradients cost 2)."""
        oracle = start_run(self, task, budget, seed, callback, GRADIENT_COST + 1, force)
        rng = np.random.default_rng(seed)
        try:
            _warm_start(oracle, self, self.relax)
            while True:
                _descend(oracle, rng.uniform(-1.0, 1.0, task.dimension), self, self.relax)
        except _Exhausted:
            pass
        return oracle.result(self, seed, oracle.task)


@dataclass(frozen=True, kw_only=True)
class Memetic(LocalSettings, Agent[GradientTask]):
    """CMA-ES over the whole box, its best designs polished by L-BFGS-B
    (``agents.make("memetic")``).

    CMA-ES (:class:`hmenv.agents.CMAES`, default settings) spends ``global_share`` of the budget;
    the ``polished`` best distinct designs it met are then each descended in the relaxed space,
    snapped to the levels and polished (module docstring), best first, while the budget lasts;
    any budget left goes to multi-start L-BFGS-B. Warm start: ``x0`` is scored (one solve) and
    descended from first, as :class:`LBFGS`'s first start; the global search then has the
    budget left.

    Args:
        global_share: fraction of the budget for the global search, in (0, 0.99].
        polished: how many of its best designs to polish.
        iterations, polish_iterations, level_moves, level_batch: as in :class:`LBFGS`.
    """

    global_share: float = setting(0.4, low=0.0, high=0.99, open_low=True)
    polished: int = setting(4, low=1, high=10**4, per_budget=True)

    name: ClassVar[str] = "memetic"
    uses_gradient: ClassVar[bool] = True

    def run(
        self,
        task: GradientTask,
        budget: int | None = None,
        seed: int = 0,
        callback: Callback | None = None,
        force: bool = False,
    ) -> RunResult:
        """Minimise ``task``'s error with at most ``budget`` solves (gradients cost 2)."""
        oracle = start_run(self, task, budget, seed, callback, GRADIENT_COST + 2, force)
        try:
            _warm_start(oracle, self)
            memetic_search(oracle, self, seed)
        except _Exhausted:
            pass
        return oracle.result(self, seed, oracle.task)


def memetic_search(oracle: _Oracle, agent: Memetic, seed: int) -> None:
    """:class:`Memetic`'s search on the budget ``oracle`` has left, with the ``agent``'s
    ``global_share``, ``polished`` and local-run settings; ends by raising _Exhausted."""
    from .cmaes import CMAES

    task = oracle.task
    seen: list[tuple[float, np.ndarray]] = []

    def keep(_, X, errors, state):
        seen.extend((float(e), x.copy()) for x, e in zip(X, errors, strict=True))
        oracle.charge(X.shape[0])
        oracle.record(X, np.asarray(errors, float), oracle)
        return oracle.stopped

    left = oracle.budget - oracle.used
    CMAES().run(task, budget=max(1, int(agent.global_share * left)), seed=seed, callback=keep)
    rng = np.random.default_rng(seed)
    for x in _distinct_best(seen, agent.polished):
        _descend(oracle, oracle.relaxed_start(x), agent)
    while True:
        _descend(oracle, rng.uniform(-1.0, 1.0, task.dimension), agent)


def _has_levels(task: GradientTask) -> bool:
    return bool((np.asarray(task.space.levels) > 0).any())


def _distinct_best(seen: list[tuple[float, np.ndarray]], k: int) -> list[np.ndarray]:
    """The ``k`` best designs of ``seen``, each at least 0.05 (in u, max norm) from the others."""
    picked: list[np.ndarray] = []
    for _, x in sorted(seen, key=lambda item: item[0]):
        if all(np.abs(x - p).max() > 0.05 for p in picked):
            picked.append(x)
        if len(picked) == k:
            break
    return picked
