"""Differential evolution from scipy, driven by ask/tell through a worker thread."""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import differential_evolution

from .base import Agent, AgentTask, Search, setting, uniform

STRATEGIES = ("best1bin", "rand1bin", "currenttobest1bin", "best2bin", "rand2bin", "randtobest1bin")


class _Stop(Exception):
    """Raised inside the objective to end the optimiser's thread."""


#: objective(X (n, d)) -> errors (n,), as the wrapped optimiser calls it.
Objective = Callable[[np.ndarray], np.ndarray]


class ThreadedSearch(Search):
    """Ask/tell over an optimiser that calls its objective itself (as scipy's do).

    ``minimise(objective)`` runs in a worker thread; each ``objective(X (n, d)) -> (n,)`` call
    becomes one ``ask`` and waits for the matching ``tell``. Rows the budget cut off are
    reported as +inf. ``close`` makes the pending objective call raise, ending the thread. The
    two threads never run at once, so the run stays deterministic.
    """

    def __init__(self, minimise: Callable[[Objective], object], dimension: int):
        self.dimension = dimension
        self._requests: queue.Queue[np.ndarray | None] = queue.Queue()
        self._replies: queue.Queue[np.ndarray | None] = queue.Queue()
        self._error, self._pending = None, 0
        self._thread = threading.Thread(target=self._work, args=(minimise,), daemon=True)
        self._thread.start()

    def _work(self, minimise):
        try:
            minimise(self._objective)
        except _Stop:
            pass
        except Exception as exc:  # handed to the caller by ask
            self._error = exc
        finally:
            self._requests.put(None)

    def _objective(self, X):
        self._requests.put(np.array(X, dtype=float))
        errors = self._replies.get()
        if errors is None:
            raise _Stop
        return errors

    def ask(self) -> np.ndarray:
        X = self._requests.get()
        if X is None:
            self._thread.join()
            if self._error is not None:
                raise self._error
            return np.empty((0, self.dimension))
        self._pending = len(X)
        return X

    def tell(self, X: np.ndarray, errors: np.ndarray) -> None:
        full = np.full(self._pending, np.inf)
        full[: len(errors)] = errors
        self._replies.put(full)

    def close(self) -> None:
        self._replies.put(None)
        self._thread.join()


@dataclass(frozen=True, kw_only=True)
class DE(Agent[AgentTask]):
    """Differential evolution (``scipy.optimize.differential_evolution``) on [-1, 1]^d.

    scipy runs with ``vectorized=True`` (so ``updating="deferred"``): each generation of
    ``population`` trial vectors is one batch evaluation. Discrete coordinates decode by
    binning, as for GA and PSO. The initial population is uniform from the run's Generator,
    which also drives scipy. Convergence tolerances are 0 and polishing is off, so the run
    uses its whole budget; the budget cuts the last generation (see :class:`ThreadedSearch`).

    Warm start: ``x0`` is the first vector of the initial population (the others uniform).

    Args:
        population: vectors per generation (>= 5).
        strategy: scipy's strategy name (default ``"best1bin"``).
        mutation: (low, high) dithering range of the differential weight F, 0 <= low <= high
            < 2; equal ends for a constant F.
        recombination: crossover probability in [0, 1].
    """

    name = "de"
    population: int = setting(50, low=5, high=10**6, per_budget=True)
    strategy: str = setting("best1bin", choices=STRATEGIES)
    mutation: tuple[float, float] = setting((0.5, 1.0), low=0.0, high=2.0)
    recombination: float = setting(0.7, low=0.0, high=1.0)

    def __post_init__(self):
        super().__post_init__()
        low, high = self.mutation
        if not low <= high < 2.0:
            raise ValueError(f"mutation: expected low <= high < 2, got {self.mutation!r}")

    def search(
        self, dimension: int, levels: np.ndarray, budget: int, rng: np.random.Generator
    ) -> ThreadedSearch:
        init = self.warm_first(uniform(rng, self.population, dimension))
        lo, hi = self.mutation

        def minimise(objective):
            first = True

            def fun(x):  # (d, n), scipy's vectorized layout
                # scipy's scaling to its unit box and back may move x0 by an ulp: the first
                # call, of the initial population, evaluates x0 itself
                nonlocal first
                X, first = (self.warm_first(x.T.copy()) if first else x.T), False
                return objective(X)

            differential_evolution(
                fun,
                bounds=[(-1.0, 1.0)] * dimension,
                strategy=self.strategy,
                maxiter=budget,
                init=init,
                tol=0.0,
                atol=0.0,
                mutation=lo if lo == hi else (lo, hi),
                recombination=self.recombination,
                rng=rng,
                polish=False,
                vectorized=True,
                updating="deferred",
            )

        return ThreadedSearch(minimise, dimension)
