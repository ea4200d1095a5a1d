"""The paper's particle swarm optimisation (Appendix B.2, Eq. 31-32), global-best topology."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .base import Agent, AgentTask, Search, check_float, setting, uniform


def inertia(k: int, n_updates: int, w_max: float = 0.9, w_min: float = 0.4) -> float:
    """ω of velocity update k = 0 .. n_updates - 1, falling linearly (Eq. 32).

    Eq. 32 with t = k and T_max = n_updates - 1: the first update uses exactly ``w_max``, the
    last exactly ``w_min`` (``w_max`` throughout if there is at most one update).
    """
    if n_updates <= 1:
        return w_max
    return w_max - (w_max - w_min) * k / (n_updates - 1)


def pso_step(
    X: np.ndarray,
    V: np.ndarray,
    pbest: np.ndarray,
    gbest: np.ndarray,
    w: float,
    c1: float,
    c2: float,
    v_max: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """One move of the swarm: returns the new positions and velocities, each (n, d).

    ``V' = w V + c1 r1 (pbest - X) + c2 r2 (gbest - X)`` with r1, r2 uniform in [0, 1] drawn
    per particle and per coordinate, each component of V' clamped to [-v_max, v_max], then
    ``X' = X + V'`` (Eq. 31 with the new velocity V^{t+1}; the printed ``X + V^t`` would
    ignore the attraction for one step). Boundary: X' is clipped to [-1, 1] and the velocity
    component of every clipped coordinate is set to 0 (an absorbing wall).
    """
    r1, r2 = rng.random(X.shape), rng.random(X.shape)
    V = w * V + c1 * r1 * (pbest - X) + c2 * r2 * (gbest - X)
    V = np.clip(V, -v_max, v_max)
    X = X + V
    outside = np.abs(X) > 1.0
    V[outside] = 0.0
    return np.clip(X, -1.0, 1.0), V


@dataclass(frozen=True, kw_only=True)
class PSO(Agent[AgentTask]):
    """Particle swarm optimisation of paper Appendix B.2 (defaults: the paper's settings).

    Positions are the task's design vectors in [-1, 1]^d (discrete coordinates decode by
    binning). Iteration 0 evaluates ``particles`` uniform positions with velocities uniform in
    [-v_max, v_max]; every later iteration makes one :func:`pso_step` and evaluates the swarm.
    The run has T = ceil(budget / particles) iterations (5000 / 100 = 50) and so T - 1
    velocity updates, whose ω follows :func:`inertia`. A particle's best and the global best
    are updated after each evaluation.

    Warm start: ``x0`` is particle 0's first position (its velocity and the others as usual).

    Args:
        particles: swarm size (paper: 100).
        c1, c2: individual and social learning factors (paper: 2, 2).
        w_max, w_min: inertia weight at the first and the last update (paper: 0.9, 0.4).
        v_max: velocity clamp per coordinate, in [-1, 1] units (> 0; default 0.2 of the range
            2, i.e. 0.4).
    """

    name = "pso"
    particles: int = setting(100, low=1, high=10**6, per_budget=True)
    c1: float = setting(2.0, low=0.0, high=10.0)
    c2: float = setting(2.0, low=0.0, high=10.0)
    w_max: float = setting(0.9, low=0.0, high=2.0)
    w_min: float = setting(0.4, low=0.0, high=2.0)
    v_max: float = setting(0.4, low=1e-9, high=2.0)

    def __post_init__(self):
        super().__post_init__()
        check_float("w_min", self.w_min, 0.0, self.w_max)

    def search(
        self, dimension: int, levels: np.ndarray, budget: int, rng: np.random.Generator
    ) -> PSOSearch:
        return PSOSearch(self, dimension, budget, rng)


class PSOSearch(Search):
    """Attributes: ``X``, ``V`` (n, d) positions and velocities; ``pbest`` (n, d) and
    ``pbest_error`` (n,); ``gbest`` (d,) and ``gbest_error``; ``k`` velocity updates made;
    ``n_updates`` the run's total; ``w`` the last ω used."""

    def __init__(self, agent: PSO, dimension: int, budget: int, rng: np.random.Generator):
        self.agent, self.rng = agent, rng
        n = agent.particles
        self.X = agent.warm_first(uniform(rng, n, dimension))
        self.V = agent.v_max * uniform(rng, n, dimension)
        self.pbest, self.pbest_error = self.X.copy(), np.full(n, np.inf)
        self.gbest, self.gbest_error = self.X[0].copy(), np.inf
        self.n_updates = math.ceil(budget / n) - 1
        self.k, self.w, self.told = 0, agent.w_max, False

    def ask(self) -> np.ndarray:
        a = self.agent
        if self.told:
            self.w = inertia(self.k, self.n_updates, a.w_max, a.w_min)
            self.X, self.V = pso_step(
                self.X, self.V, self.pbest, self.gbest, self.w, a.c1, a.c2, a.v_max, self.rng
            )
            self.k += 1
        return self.X

    def tell(self, X: np.ndarray, errors: np.ndarray) -> None:
        m = len(errors)
        better = errors < self.pbest_error[:m]
        self.pbest[:m][better] = X[better]
        self.pbest_error[:m][better] = errors[better]
        i = int(np.argmin(self.pbest_error))
        if self.pbest_error[i] < self.gbest_error:
            self.gbest, self.gbest_error = self.pbest[i].copy(), float(self.pbest_error[i])
        self.told = True
