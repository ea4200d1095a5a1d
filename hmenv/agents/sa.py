"""The paper's simulated annealing (Appendix B.3, Eq. 33-35), one candidate per iteration."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .base import Agent, AgentTask, Search, reflect, setting, uniform


def temperature(k: int, t0: float = 200.0, cooling: float = 0.95) -> float:
    """T = cooling^k T0 (Eq. 35), k the index of the Markov chain (outer loop)."""
    return t0 * cooling**k


def metropolis(delta: float, energy: float, rng: np.random.Generator) -> bool:
    """Accept a move whose error changes by ``delta`` at energy scale ``energy`` (> 0, error
    units): always if delta < 0, else with probability exp(-delta / energy) (Eq. 34).
    One uniform draw per call either way, so the random stream does not depend on delta."""
    u = rng.random()
    return delta < 0 or u < math.exp(-delta / energy)


@dataclass(frozen=True, kw_only=True)
class SA(Agent[AgentTask]):
    """Simulated annealing of paper Appendix B.3 (defaults: the paper's settings).

    The state S is a design vector in [-1, 1]^d (discrete coordinates decode by binning),
    starting uniform at random. Chain k (k = 0, 1, ...) runs ``chain_length`` proposals at
    T = :func:`temperature` (k). The paper's T0 = 200 is in units foreign to the normalised
    space and to errors (fractions), so Eq. 33 and 34 take two conversion constants:

    - step (Eq. 33): ``S2 = S1 + r T step_scale``, r uniform in [-1, 1]^d (every coordinate
      moves), folded back into [-1, 1] by reflection at the bounds. With the default
      ``step_scale = 1 / T0`` a coordinate moves at most ±1 (half the range) at T0, and
      ±0.95^k in chain k.
    - Metropolis (Eq. 34): Δf is compared with ``T error_scale / T0``: a move that is worse
      by ``error_scale`` (a fraction of the shape error) is accepted with probability 1/e at
      T0, and the threshold shrinks like T.

    The run spends one forward solve on S0 and one per proposal: 5000 solves are S0 and 4999
    proposals (49 full chains at the paper's settings). It returns the best state ever
    evaluated, not the last one.

    Warm start: the chain starts at S0 = ``x0``.

    Args:
        t0: initial temperature (paper: 200).
        chain_length: proposals per temperature (Markov chain length, paper: 100).
        cooling: factor of Eq. 35 (paper: 0.95), in (0, 1].
        step_scale: normalised step per unit of temperature (> 0; default 1 / 200).
        error_scale: error increase accepted with probability 1/e at T0 (> 0).
    """

    name = "sa"
    t0: float = setting(200.0, low=1e-9, high=1e12)
    chain_length: int = setting(100, low=1, high=10**9)
    cooling: float = setting(0.95, low=1e-6, high=1.0)
    step_scale: float = setting(1.0 / 200.0, low=1e-12, high=1e3)
    error_scale: float = setting(0.01, low=1e-12, high=1e3)

    def search(
        self, dimension: int, levels: np.ndarray, budget: int, rng: np.random.Generator
    ) -> SASearch:
        return SASearch(self, dimension, rng)


class SASearch(Search):
    """Attributes: ``x`` (d,) and ``error`` the current state (None before S0 is told);
    ``k`` the chain index, ``proposals`` made in chain k, ``T`` its temperature,
    ``accepted`` moves accepted over the run."""

    def __init__(self, agent: SA, dimension: int, rng: np.random.Generator):
        self.agent, self.dimension, self.rng = agent, dimension, rng
        self.x: np.ndarray | None = None
        self.error = math.inf  # of x, once the first tell sets it
        self.k, self.proposals, self.accepted = 0, 0, 0
        self.T = agent.t0

    def ask(self) -> np.ndarray:
        if self.x is None:
            return self.agent.warm_first(uniform(self.rng, 1, self.dimension))
        r = self.rng.uniform(-1.0, 1.0, size=self.dimension)
        return reflect(self.x + r * self.T * self.agent.step_scale)[None]

    def tell(self, X: np.ndarray, errors: np.ndarray) -> None:
        a = self.agent
        if self.x is None:
            self.x, self.error = X[0].copy(), float(errors[0])
            return
        energy = self.T * a.error_scale / a.t0
        if metropolis(float(errors[0]) - self.error, energy, self.rng):
            self.x, self.error = X[0].copy(), float(errors[0])
            self.accepted += 1
        self.proposals += 1
        if self.proposals == a.chain_length:
            self.k, self.proposals = self.k + 1, 0
            self.T = temperature(self.k, a.t0, a.cooling)
