"""Uniform random search: the floor every agent should beat."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import Agent, AgentTask, Search, setting, uniform


@dataclass(frozen=True, kw_only=True)
class RandomSearch(Agent[AgentTask]):
    """Uniform draws from [-1, 1]^d, ``batch`` per generation (one batch evaluation each).

    Warm start: ``x0`` is the first candidate of the first generation (the rest uniform).

    Args:
        batch: candidates per generation (>= 1).
    """

    name = "random"
    batch: int = setting(100, low=1, high=10**6, per_budget=True)

    def search(
        self, dimension: int, levels: np.ndarray, budget: int, rng: np.random.Generator
    ) -> RandomSearchState:
        return RandomSearchState(self, dimension, rng)


class RandomSearchState(Search):
    """No state beyond the Generator (and whether the first generation was asked)."""

    def __init__(self, agent: RandomSearch, dimension: int, rng: np.random.Generator):
        self.agent, self.dimension, self.rng = agent, dimension, rng
        self.first = True

    def ask(self) -> np.ndarray:
        X = uniform(self.rng, self.agent.batch, self.dimension)
        if self.first:
            self.first = False
            return self.agent.warm_first(X)
        return X

    def tell(self, X: np.ndarray, errors: np.ndarray) -> None:
        pass
