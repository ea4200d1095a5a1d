"""Gradient agents on the exact adjoint: multi-start L-BFGS-B, and CMA-ES polished by it.

Both need ``task.value_and_grad(X) -> (errors (n,), gradients (n, d))`` and ``task.relaxed()``
(:class:`hmenv.tasks.Task` has them). The budget counts a forward solve as 1 and a
value-and-gradient as 2 (a solve plus the adjoint's back-substitutions, measured at about 1.1
to 1.5 solves by ``experiments/bench_adjoint.py``), and is never exceeded.

Set coordinates (|M| levels, discrete M) have no derivative. A local run moves them in the
task's continuous relaxation (|M| continuous in [0, max], discrete M between its extreme
values), then snaps them to the nearest levels and polishes the continuous coordinates (angles,
fields) again with the levels held. Only designs of the task's own space are scored.

Why L-BFGS-B and not Adam: the error is smooth and deterministic between the rare jumps, so a
quasi-Newton model of its curvature converges in tens of gradients where a first-order method
with a step size needs hundreds; L-BFGS-B also keeps the box [-1, 1]^d exactly (a projected
method), with no step size to tune per task.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, ClassVar, cast

import numpy as np
from scipy.optimize import minimize

from .base import Agent, Callback, History, RunResult, check_float, check_int

#: Budget charged for one value-and-gradient, in forward solves.
GRADIENT_COST = 2


class _Exhausted(Exception):
    """The budget cannot pay for the next evaluation."""


class _Undefined(Exception):
    """The gradient is undefined here (a jump or an unconverged step): end the local run."""


class _Oracle:
    """Evaluations of one run: charges the budget, keeps the best design and the history."""

    def __init__(self, task: Any, budget: int, callback: Callback | None):
        self.task, self.budget, self.callback = task, budget, callback
        self.used = 0
        self.best_error, self.best_x = math.inf, None
        self.rows: list[tuple[int, float, float, float]] = []
        self.start = time.perf_counter()
        self.stopped = False

    def _charge(self, cost: int) -> None:
        if self.stopped or self.used + cost > self.budget:
            raise _Exhausted
        self.used += cost

    @property
    def solves(self) -> int:
        """Forward solves charged so far (the callbacks' count: ``hmenv.callbacks``)."""
        return self.used

    def record(self, X: np.ndarray, errors: np.ndarray, scored: bool) -> None:
        """Keep the best of a batch of designs X (n, d) with ``errors`` (n,), already charged;
        ``scored``: they are of the task's own space (not of its relaxation)."""
        i = int(np.argmin(errors))
        if scored and errors[i] < self.best_error:
            self.best_error, self.best_x = float(errors[i]), X[i].copy()
        best = self.best_error
        if not math.isfinite(best):
            return  # the history starts at the first design of the task's own space
        wall = time.perf_counter() - self.start
        self.rows.append((self.used, best, float(np.mean(errors)), wall))
        state = cast(Any, self)  # the run's state, where the search agents pass their Search
        if self.callback is not None and self.callback(len(self.rows) - 1, X, errors, state):
            self.stopped = True

    def value(self, task: Any, x: np.ndarray) -> float:
        self._charge(1)
        error = float(task.evaluate(x[None])[0])
        self.record(x[None], np.array([error]), scored=task is self.task)
        return error

    def value_and_grad(self, task: Any, x: np.ndarray) -> tuple[float, np.ndarray]:
        self._charge(GRADIENT_COST)
        errors, grads = task.value_and_grad(x[None])
        self.record(x[None], errors[:1], scored=task is self.task)
        if not np.isfinite(grads).all():
            raise _Undefined
        return float(errors[0]), grads[0]


def _local(oracle: _Oracle, task: Any, x0: np.ndarray, fixed: np.ndarray, iterations: int):
    """L-BFGS-B from ``x0`` on ``task`` with the coordinates ``fixed`` (bool (d,)) held.

    Returns the best point it evaluated, or x0 when it could not take a step.
    """
    best = {"x": x0.copy(), "error": math.inf}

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
    return best["x"]


def _descend(
    oracle: _Oracle, x0: np.ndarray, iterations: int, polish: int, relax: bool = True
) -> None:
    """One local run from ``x0``: where the task has set coordinates and ``relax``, descend in
    the relaxed space, snap to the levels, score and polish the continuous coordinates;
    otherwise descend in the task's own space with the set coordinates held at x0's levels."""
    task = oracle.task
    levels = np.asarray(task.space.levels) > 0
    if not levels.any() or not relax:
        _local(oracle, task, x0, levels, iterations)
        return
    relaxed = task.relaxed()
    x = _local(oracle, relaxed, x0, np.zeros_like(levels), iterations)
    snapped = task.space.encode(relaxed.space.decode(x))
    oracle.value(task, snapped)
    _local(oracle, task, snapped, levels, polish)


def _result(agent: Agent, seed: int, oracle: _Oracle) -> RunResult:
    if oracle.best_x is None:
        raise RuntimeError(f"{agent.name}: the budget paid for no scored design")
    n, best, mean, wall = (np.array(c) for c in zip(*oracle.rows, strict=True))
    return RunResult(
        agent.name, seed, agent.settings, oracle.best_error, oracle.best_x,
        oracle.task.space.decode(oracle.best_x), oracle.used,
        History(n.astype(np.int64), best, mean, wall), float(wall[-1]),
    )  # fmt: skip


@dataclass(frozen=True, kw_only=True)
class LBFGS(Agent):
    """Multi-start L-BFGS-B on the exact adjoint gradient (``agents.make("lbfgs")``).

    Each start is uniform in the (relaxed) box; see the module docstring for set coordinates.

    Args:
        iterations: L-BFGS-B iterations per local run.
        polish_iterations: iterations of the polish after snapping to the levels.
        relax: move set coordinates in the relaxation and snap them (True), or hold each
            start's random levels and descend in the continuous coordinates alone (False).
    """

    iterations: int = 30
    polish_iterations: int = 30
    relax: bool = True

    name: ClassVar[str] = "lbfgs"

    def __post_init__(self):
        check_int("iterations", self.iterations, 1)
        check_int("polish_iterations", self.polish_iterations, 1)
        if not isinstance(self.relax, bool):
            raise ValueError(f"relax: expected a bool, got {self.relax!r}")

    def run(
        self, task: Any, budget: int | None = None, seed: int = 0, callback: Callback | None = None
    ) -> RunResult:
        """Minimise ``task``'s error with at most ``budget`` solves (gradients cost 2)."""
        budget = task.budget if budget is None else budget
        check_int("budget", budget, GRADIENT_COST + 1)
        check_int("seed", seed, 0)
        rng = np.random.default_rng(seed)
        oracle = _Oracle(task, budget, callback)
        try:
            while True:
                _descend(oracle, rng.uniform(-1.0, 1.0, task.dimension), self.iterations,
                         self.polish_iterations, self.relax)  # fmt: skip
        except _Exhausted:
            pass
        return _result(self, seed, oracle)


@dataclass(frozen=True, kw_only=True)
class Memetic(Agent):
    """CMA-ES over the whole box, its best designs polished by L-BFGS-B
    (``agents.make("memetic")``).

    CMA-ES (:class:`agents.CMAES`, default settings) spends ``global_share`` of the budget;
    the ``polished`` best distinct designs it met are then each descended in the relaxed space,
    snapped to the levels and polished (module docstring), best first, while the budget lasts;
    any budget left goes to multi-start L-BFGS-B.

    Args:
        global_share: fraction of the budget for the global search, in (0, 0.99].
        polished: how many of its best designs to polish.
        iterations, polish_iterations: as in :class:`LBFGS`.
    """

    global_share: float = 0.4
    polished: int = 4
    iterations: int = 30
    polish_iterations: int = 30

    name: ClassVar[str] = "memetic"

    def __post_init__(self):
        check_float("global_share", self.global_share, 0.0, 0.99, open_low=True)
        check_int("polished", self.polished, 1)
        check_int("iterations", self.iterations, 1)
        check_int("polish_iterations", self.polish_iterations, 1)

    def run(
        self, task: Any, budget: int | None = None, seed: int = 0, callback: Callback | None = None
    ) -> RunResult:
        """Minimise ``task``'s error with at most ``budget`` solves (gradients cost 2)."""
        from .cmaes import CMAES

        budget = task.budget if budget is None else budget
        check_int("budget", budget, GRADIENT_COST + 2)
        check_int("seed", seed, 0)
        oracle = _Oracle(task, budget, callback)
        seen: list[tuple[float, np.ndarray]] = []

        def keep(_, X, errors, state):
            seen.extend((float(e), x.copy()) for x, e in zip(X, errors, strict=True))
            oracle.used += X.shape[0]
            oracle.record(X, np.asarray(errors, float), scored=True)
            return oracle.stopped

        CMAES().run(task, budget=max(1, int(self.global_share * budget)), seed=seed, callback=keep)
        rng = np.random.default_rng(seed)
        starts = _distinct_best(seen, self.polished)
        try:
            for x in starts:
                x0 = task.relaxed().space.encode(task.space.decode(x)) if _has_levels(task) else x
                _descend(oracle, x0, self.iterations, self.polish_iterations)
            while True:
                _descend(oracle, rng.uniform(-1.0, 1.0, task.dimension), self.iterations,
                         self.polish_iterations)  # fmt: skip
        except _Exhausted:
            pass
        return _result(self, seed, oracle)


def _has_levels(task: Any) -> bool:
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
