"""CMA-ES from the ``cma`` package, with box bounds, integer handling and IPOP restarts."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np

from .base import Agent, AgentTask, Search, setting


def _cma():
    """The ``cma`` package, imported on first use: it imports scipy.stats, several seconds that
    a run of any other agent should not pay."""
    import cma

    return cma


def integer_genotype(
    levels: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[int]]:
    """Bounds (lower (d,), upper (d,)), per-coordinate scales (d,) and integer indices.

    A continuous coordinate (level 0) is searched as u in [-1, 1]; a discrete one with k
    levels as its bin index in [0, k - 1], which cma rounds to an integer. Scales are the
    index units per unit of u (k / 2), so ``sigma0`` means the same in every coordinate.
    """
    k = np.asarray(levels, np.int64)
    discrete = k > 0
    lower = np.where(discrete, 0.0, -1.0)
    upper = np.where(discrete, k - 1.0, 1.0)
    scales = np.where(discrete, k / 2.0, 1.0)
    return lower, upper, scales, np.flatnonzero(discrete).tolist()


def to_unit(Y: np.ndarray, levels: np.ndarray) -> np.ndarray:
    """(n, d) cma genotype -> design vectors: bin indices -> their bin centres in [-1, 1]."""
    k = np.asarray(levels, np.int64)
    discrete = k > 0
    index = np.clip(np.rint(Y), 0, np.maximum(k - 1, 0))
    centre = -1.0 + (2.0 * index + 1.0) / np.where(discrete, k, 1)
    return np.where(discrete, centre, np.clip(Y, -1.0, 1.0))


class _PrivateGlobalRandom:
    """cma draws from numpy's global RandomState; this keeps a private one for it.

    ``with state:`` swaps it in and restores the caller's global state afterwards, so a run
    neither disturbs nor depends on other users of ``np.random``.
    """

    def __init__(self, seed: int):
        self.state = np.random.RandomState(seed).get_state()  # noqa: NPY002 (cma's API)

    @contextlib.contextmanager
    def active(self):
        outside = np.random.get_state()  # noqa: NPY002
        np.random.set_state(self.state)  # noqa: NPY002
        try:
            yield
        finally:
            self.state = np.random.get_state()  # noqa: NPY002
            np.random.set_state(outside)  # noqa: NPY002


@dataclass(frozen=True, kw_only=True)
class CMAES(Agent[AgentTask]):
    """CMA-ES (``cma.CMAEvolutionStrategy``) on the design vector, bounded to [-1, 1]^d.

    Discrete coordinates use cma's ``integer_variables``: they are searched as bin indices
    (:func:`integer_genotype`), rounded by cma, and evaluated at their bin centres, so every
    evaluated X has its discrete coordinates exactly on bin centres (:func:`to_unit`).
    Each generation (``popsize`` candidates) is one batch evaluation. When cma's own
    stopping rules fire before the budget is spent, it restarts from a fresh uniform mean
    with the population doubled (IPOP), up to ``restarts`` times. A last generation cut by
    the budget is not told to cma (the run ends there).

    Randomness: the start means come from the run's Generator; cma's sampling uses numpy's
    global RandomState seeded with a number drawn from it, swapped in only while cma runs.

    Args:
        sigma0: initial step size in [-1, 1] units (> 0; default 0.5, a quarter of the range).
        popsize: candidates per generation; None: cma's default 4 + floor(3 ln d).
        restarts: IPOP restarts allowed (>= 0).
        x0: warm start (:class:`~hmenv.agents.base.Agent`): evaluated alone first (its
            discrete coordinates at their bins' centres: the same design), not told to cma,
            whose first mean it is (discrete coordinates start in the bin that holds them);
            None: uniform at random. Restarts are uniform.
    """

    name = "cmaes"
    sigma0: float = setting(0.5, low=1e-12, high=10.0)
    popsize: int | None = setting(None, low=2, high=10**6, per_budget=True)
    restarts: int = setting(9, low=0, high=100)

    def search(
        self, dimension: int, levels: np.ndarray, budget: int, rng: np.random.Generator
    ) -> CMAESearch:
        return CMAESearch(self, dimension, levels, rng)


class CMAESearch(Search):
    """Attributes: ``es`` the current ``cma.CMAEvolutionStrategy``; ``restart`` its index."""

    def __init__(self, agent: CMAES, dimension: int, levels: np.ndarray, rng: np.random.Generator):
        self.agent, self.dimension, self.rng = agent, dimension, rng
        self.levels = np.asarray(levels, np.int64)
        self.random = _PrivateGlobalRandom(int(rng.integers(1, 2**31 - 1)))
        self.restart, self.popsize = 0, agent.popsize
        self._start()

    def _start(self):
        lower, upper, scales, integer = integer_genotype(self.levels)
        warm = self.restart == 0 and self.agent.x0 is not None
        if warm:
            u, k = np.asarray(self.agent.x0), self.levels  # the bin index of a discrete one
            x0 = np.where(k > 0, np.clip(np.floor((u + 1.0) * k / 2.0), 0, upper), u)
        else:
            x0 = lower + (upper - lower) * self.rng.random(self.dimension)
        opts = {
            "bounds": [lower.tolist(), upper.tolist()],
            "CMA_stds": scales.tolist(),
            "integer_variables": integer,
            "seed": np.nan,  # the private global state is seeded already
            "verbose": -9,
        }
        if self.popsize is not None:
            opts["popsize"] = self.popsize
        with self.random.active():
            self.es = _cma().CMAEvolutionStrategy(x0, self.agent.sigma0, opts)
        self.popsize = self.es.popsize
        self._asked = None
        self._warm = x0 if warm else None

    def ask(self) -> np.ndarray:
        if self._warm is not None:  # x0 alone: cma's ask and tell go in pairs
            X, self._warm = to_unit(self._warm[None], self.levels), None
            return X
        if self.es.stop():
            if self.restart == self.agent.restarts:
                return np.empty((0, self.dimension))
            self.restart += 1
            self.popsize = 2 * self.es.popsize
            self._start()
        with self.random.active():
            self._asked = self.es.ask()
        return to_unit(np.array(self._asked), self.levels)

    def tell(self, X: np.ndarray, errors: np.ndarray) -> None:
        if self._asked is None or len(errors) < len(self._asked):  # x0's, or cut by the budget
            return
        with self.random.active():
            self.es.tell(self._asked, errors.tolist())
