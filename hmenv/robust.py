"""Robust design: the expected error of a beam made with random angle errors on every segment.

:class:`RobustTask` wraps a :class:`~hmenv.tasks.Task` (makeable or not) for the agents: its
error is the mean, over a fixed sample of ``draws`` angle-error vectors drawn once from
N(0, σ²) independently per segment (common random numbers: every design meets the same draws),
of the task's error with those errors (:attr:`hmenv.tasks.Task.angle_errors`: each segment's
magnetization, as made, turned by its error). Its gradient is the mean of the draws' exact
gradients. An evaluation costs ``draws`` solves; the agents' budget counts evaluations.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .spaces import DesignSpace
from .tasks import Task, check_count
from .validation import bounded

#: Largest sample of angle errors.
MAX_DRAWS = 10_000


@dataclass(frozen=True, eq=False)
class RobustTask:
    """``task`` scored by its mean error under angle errors N(0, ``sigma``²) (rad) on every
    segment, ``draws`` of them drawn once with ``numpy.random.default_rng(seed)``.

    Attributes (besides the arguments): ``copies``, the task once per draw with that draw's
    ``angle_errors``. Raises ValueError naming the argument (``sigma`` in
    ``RANGES["angle_error"]``, ``draws`` in 1..:data:`MAX_DRAWS`).
    """

    task: Task
    sigma: float
    draws: int = 16
    seed: int = 0
    copies: tuple[Task, ...] = dataclasses.field(init=False, repr=False)

    def __post_init__(self):
        if not isinstance(self.task, Task):
            raise ValueError(f"task: expected a Task, got {self.task!r}")
        sigma = bounded("sigma", self.sigma, "angle_error")
        draws = check_count("draws", self.draws, MAX_DRAWS)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed: expected an int >= 0, got {self.seed!r}")
        errors = sigma * np.random.default_rng(self.seed).standard_normal(
            (draws, self.task.space.n_segments)
        )
        copies = tuple(dataclasses.replace(self.task, angle_errors=tuple(e)) for e in errors)
        object.__setattr__(self, "sigma", sigma)
        object.__setattr__(self, "draws", draws)
        object.__setattr__(self, "copies", copies)

    @property
    def space(self) -> DesignSpace:
        return self.task.space

    @property
    def dimension(self) -> int:
        return self.task.dimension

    @property
    def budget(self) -> int:
        return self.task.budget

    def errors(self, X: npt.ArrayLike) -> np.ndarray:
        """(n, draws) the task's error of each design vector of X (n, d) under each draw."""
        return np.stack([copy.evaluate(X) for copy in self.copies], axis=1)

    def evaluate(self, X: npt.ArrayLike) -> np.ndarray:
        """(n,) the mean error over the draws."""
        return self.errors(X).mean(axis=1)

    def statistics(self, X: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(mean (n,), 90th percentile (n,)) of the error over the draws."""
        errors = self.errors(X)
        return errors.mean(axis=1), np.percentile(errors, 90, axis=1)

    def value_and_grad(self, X: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """The mean error (n,) and its exact gradient (n, d): the means of the draws'
        (a row NaN where a draw's gradient is undefined)."""
        parts = [copy.value_and_grad(X) for copy in self.copies]
        return np.mean([e for e, _ in parts], axis=0), np.mean([g for _, g in parts], axis=0)

    def relaxed(self) -> RobustTask:
        """The same robust objective on the task's relaxation (the same draws)."""
        return dataclasses.replace(self, task=self.task.relaxed())
