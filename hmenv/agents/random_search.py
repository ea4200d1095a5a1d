"""Uniform random search: the floor every agent should beat."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import Agent, AgentTask, Search, setting, uniform


@dataclass(frozen=True, kw_only=True)
class RandomSearch(Agent[AgentTask]):
    """Uniform draws from [-1, 1]^d, ``batch`` per generation (one batch evaluation each).

    Args:
        batch: candidates per generation (>= 1).
    """

    name = "random"
    batch: int = setting(100, low=1, high=10**6, per_budget=True)

    def search(
        self, dimension: int, levels: np.ndarray, budget: int, rng: np.random.Generator
    ) -> RandomSearchState:
        return RandomSearchState(self.batch, dimension, rng)


class RandomSearchState(Search):
    """No state beyond the Generator."""

    def __init__(self, batch: int, dimension: int, rng: np.random.Generator):
        self.batch, self.dimension, self.rng = batch, dimension, rng

    def ask(self) -> np.ndarray:
        return uniform(self.rng, self.batch, self.dimension)

    def tell(self, X: np.ndarray, errors: np.ndarray) -> None:
        pass
