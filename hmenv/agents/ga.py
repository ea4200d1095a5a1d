"""The paper's genetic algorithm (Appendix B.1): roulette selection, single-point crossover,
per-gene mutation, on real-coded genes in [-1, 1]."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import Agent, AgentTask, Search, reflect, setting, uniform

FITNESS = ("inverse", "linear")


def fitness(errors: np.ndarray, transform: str = "inverse", eps: float = 1e-3) -> np.ndarray:
    """(n,) roulette weights > 0 from errors (n,) >= 0; lower error, higher weight.

    ``"inverse"``: ``1 / (error + eps)``. ``"linear"``: ``max(error) - error + eps``, a
    linear scaling that gives the worst individual ``eps``.
    """
    e = np.asarray(errors, float)
    if transform == "inverse":
        return 1.0 / (e + eps)
    return e.max() - e + eps


def roulette(weights: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n,) indices drawn with replacement, index i with probability w_i / sum(w)."""
    cumulative = np.cumsum(weights)
    picks = np.searchsorted(cumulative, rng.random(n) * cumulative[-1], side="right")
    return np.minimum(picks, len(weights) - 1)


def single_point_crossover(parents: np.ndarray, pc: float, rng: np.random.Generator) -> np.ndarray:
    """Children (n, d) of parents (n, d) paired as rows (0, 1), (2, 3), ...

    Each pair crosses with probability ``pc``: one cut c uniform in 1..d-1, the children take
    genes [:c] from one parent and [c:] from the other. Pairs that do not cross, and an odd
    last row, are copied.
    """
    children = parents.copy()
    n, d = parents.shape
    if d < 2:
        return children
    for i in range(0, n - 1, 2):
        if rng.random() < pc:
            c = int(rng.integers(1, d))
            children[i, c:], children[i + 1, c:] = parents[i + 1, c:], parents[i, c:]
    return children


def mutate(
    X: np.ndarray, pm: float, rng: np.random.Generator, scale: float | None = None
) -> np.ndarray:
    """A copy of X (n, d) whose genes each mutate independently with probability ``pm``.

    ``scale`` None: the gene is redrawn uniformly from [-1, 1] (the real-coded analogue of a
    bit flip). A number: Gaussian step of that standard deviation, reflected into [-1, 1].
    """
    hit = rng.random(X.shape) < pm
    out = X.copy()
    if scale is None:
        out[hit] = rng.uniform(-1.0, 1.0, size=int(hit.sum()))
    else:
        out[hit] = reflect(out[hit] + scale * rng.standard_normal(int(hit.sum())))
    return out


@dataclass(frozen=True, kw_only=True)
class GA(Agent[AgentTask]):
    """Genetic algorithm of paper Appendix B.1 (defaults: the paper's settings).

    Genes are real numbers in [-1, 1], one per coordinate of the task's design vector; a
    discrete coordinate decodes by binning (k equal bins of [-1, 1], ``task.space.levels``).
    Generation 0 is ``population`` uniform draws. Each next generation keeps the ``elite``
    best individuals unchanged (not evaluated again) and fills the rest with children:
    roulette selection of parents on :func:`fitness`, pairing in draw order,
    :func:`single_point_crossover` with probability ``pc`` per pair, then :func:`mutate` with
    probability ``pm`` per gene. So a budget of 5000 with the defaults is generation 0 (100)
    plus 51 generations of 95 children and a last one of 55. The paper names no elitism;
    its "selection ... directly carries excellent individuals to the next generation" reads
    as elitism, and 5 (5 %) did best of 1, 2, 5, 10 and 20 on table3.

    Warm start: ``x0`` is the first individual of generation 0 (the others uniform).

    Args:
        population: individuals per generation (paper: 100).
        pc: crossover probability per pair (paper: 0.8).
        pm: mutation probability per gene (paper: 0.01).
        elite: best individuals carried over unchanged, 0 to population - 1.
        fitness: ``"inverse"`` (default), weight 1 / (error + eps), or ``"linear"``,
            max - error + eps (weaker pressure; worse on table3 in a 3-seed check).
        eps: the fitness offset (error units, > 0).
        mutation_scale: None: a mutated gene is redrawn uniformly; a number > 0: the standard
            deviation of a Gaussian step instead.
    """

    name = "ga"
    population: int = setting(100, low=2, high=10**6, per_budget=True)
    pc: float = setting(0.8, low=0.0, high=1.0)
    pm: float = setting(0.01, low=0.0, high=1.0)
    elite: int = setting(5, low=0, high=10**6)
    fitness: str = setting("inverse", choices=FITNESS)
    eps: float = setting(1e-3, low=1e-12, high=1e3)
    mutation_scale: float | None = setting(None, low=1e-9, high=10.0)

    def __post_init__(self):
        super().__post_init__()
        if self.elite >= self.population:
            raise ValueError(f"elite: expected < population = {self.population}, got {self.elite}")

    def search(
        self, dimension: int, levels: np.ndarray, budget: int, rng: np.random.Generator
    ) -> GASearch:
        return GASearch(self, dimension, rng)


class GASearch(Search):
    """Attributes: ``population`` (n, d) and ``errors`` (n,), the last generation including
    its elites (None before generation 0 is told)."""

    def __init__(self, agent: GA, dimension: int, rng: np.random.Generator):
        self.agent, self.dimension, self.rng = agent, dimension, rng
        self.population = self.errors = None

    def ask(self) -> np.ndarray:
        a = self.agent
        if self.population is None:
            return a.warm_first(uniform(self.rng, a.population, self.dimension))
        weights = fitness(self.errors, a.fitness, a.eps)
        parents = self.population[roulette(weights, a.population - a.elite, self.rng)]
        children = single_point_crossover(parents, a.pc, self.rng)
        return mutate(children, a.pm, self.rng, a.mutation_scale)

    def tell(self, X: np.ndarray, errors: np.ndarray) -> None:
        if self.population is None:
            self.population, self.errors = X.copy(), errors.copy()
            return
        keep = np.argsort(self.errors, kind="stable")[: self.agent.elite]
        self.population = np.concatenate([self.population[keep], X])
        self.errors = np.concatenate([self.errors[keep], errors])
