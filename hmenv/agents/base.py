"""The ask/tell interface every agent shares, its one run loop, and the run's result.

An :class:`Agent` holds hyperparameters only. :meth:`Agent.run` makes a fresh :class:`Search`
(the per-run state) from one ``np.random.Generator(seed)`` and drives it::

    X = search.ask()              # (n, d) candidates in [-1, 1]^d, n >= 1; (0, d) when finished
    errors = task.evaluate(X)     # (n,) one batch call: one parallel simulate_batch
    search.tell(X, errors)

The budget counts forward solves (rows of X). The loop never exceeds it: the rows of the last
generation past the budget are dropped before evaluation and ``tell`` receives the shorter
batch. The task is anything with ``evaluate(X) -> (n,)``, ``dimension``, ``budget``,
``space.levels`` ((d,) int, k for a coordinate that decodes to one of k values, 0 if continuous)
and ``space.decode(x) -> Design``; :class:`hmenv.tasks.Task` is one.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

if TYPE_CHECKING:
    from hmenv.tasks import Task

log = logging.getLogger(__name__)

#: callback(generation_index, X (n, d), errors (n,), state: the Search) -> True to stop early.
#: Each row of X is one forward solve, unless ``state`` has an int attribute ``solves``: the
#: solves used so far (:func:`hmenv.callbacks.solves_after` reads it).
Callback = Callable[[int, np.ndarray, np.ndarray, "Search"], Any]


class Search:
    """One run's state: ``ask`` proposes candidates, ``tell`` takes their errors.

    Subclasses draw every random number from the Generator they are made with.
    """

    def ask(self) -> np.ndarray:
        """(n, d) candidates in [-1, 1]^d; an empty (0, d) array ends the run."""
        raise NotImplementedError

    def tell(self, X: np.ndarray, errors: np.ndarray) -> None:
        """Errors (m,) of the first m <= n rows of the last ``ask`` (fewer at the budget)."""
        raise NotImplementedError

    def close(self) -> None:
        """Release resources (threads); called once when the run ends."""


@dataclass(frozen=True)
class History:
    """Per generation (per iteration for SA), G rows.

    Attributes:
        n_evaluations: (G,) int, forward solves so far.
        best_error: (G,) best error so far (non-increasing).
        mean_error: (G,) mean error of the generation's evaluated candidates.
        wall_time: (G,) s since the run started.
    """

    n_evaluations: np.ndarray
    best_error: np.ndarray
    mean_error: np.ndarray
    wall_time: np.ndarray

    def evaluations_to(self, error: float) -> int | None:
        """Forward solves until the best error first reached ``error``, or None if never."""
        hit = np.flatnonzero(self.best_error <= error)
        return int(self.n_evaluations[hit[0]]) if hit.size else None

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name).tolist() for f in dataclasses.fields(self)}


@dataclass(frozen=True)
class RunResult:
    """What :meth:`Agent.run` returns.

    Attributes:
        name: the agent's registry name.
        seed: the run's seed.
        settings: the agent's hyperparameters.
        best_error: lowest error found (the task's units; hmenv: a fraction, 0.01 = 1 %).
        best_x: (d,) the design vector in [-1, 1]^d that reached it.
        best_design: ``task.space.decode(best_x)``.
        n_evaluations: forward solves used (<= budget).
        history: per generation, see :class:`History`.
        wall_time: s, the whole run.
    """

    name: str
    seed: int
    settings: dict
    best_error: float
    best_x: np.ndarray
    best_design: Any
    n_evaluations: int
    history: History
    wall_time: float

    def to_dict(self) -> dict:
        """JSON-ready: everything but ``best_design`` (rebuild it from ``best_x``)."""
        return {
            "name": self.name,
            "seed": self.seed,
            "settings": self.settings,
            "best_error": self.best_error,
            "best_x": self.best_x.tolist(),
            "n_evaluations": self.n_evaluations,
            "history": self.history.to_dict(),
            "wall_time": self.wall_time,
        }


class Agent:
    """Base class: subclasses are frozen keyword-only dataclasses of hyperparameters."""

    name: ClassVar[str]

    def search(
        self, dimension: int, levels: np.ndarray, budget: int, rng: np.random.Generator
    ) -> Search:
        """A fresh :class:`Search` for d = ``dimension`` coordinates and ``budget`` solves."""
        raise NotImplementedError

    @property
    def settings(self) -> dict:
        """The hyperparameters as a dict (JSON-ready)."""
        return dataclasses.asdict(self)  # type: ignore[call-overload]  # subclasses are dataclasses

    def run(
        self, task: Task, budget: int | None = None, seed: int = 0, callback: Callback | None = None
    ) -> RunResult:
        """Minimise ``task.evaluate`` with at most ``budget`` forward solves (default
        ``task.budget``), drawing all randomness from ``np.random.Generator(seed)``.

        ``callback(generation_index, X, errors, state)`` runs after each ``tell`` (``state``
        is the :class:`Search`); returning True stops the run.
        """
        budget = task.budget if budget is None else budget
        check_int("budget", budget, 1)
        check_int("seed", seed, 0)
        dim = int(task.dimension)
        levels = np.asarray(task.space.levels, dtype=np.int64)
        search = self.search(dim, levels, budget, np.random.default_rng(seed))
        start = time.perf_counter()
        rows, best_error, best_x, used = [], math.inf, None, 0
        try:
            while used < budget:
                X = np.asarray(search.ask(), dtype=float)
                if X.ndim != 2 or X.shape[1] != dim:
                    raise ValueError(f"ask: expected shape (n, {dim}), got {X.shape}")
                if X.shape[0] == 0:
                    break
                X = X[: budget - used]
                errors = np.asarray(task.evaluate(X), dtype=float)
                if errors.shape != (X.shape[0],) or np.isnan(errors).any():
                    raise ValueError(f"evaluate: expected {X.shape[0]} errors without NaN")
                used += X.shape[0]
                search.tell(X, errors)
                i = int(np.argmin(errors))
                if best_x is None or errors[i] < best_error:
                    best_error, best_x = float(errors[i]), X[i].copy()
                rows.append((used, best_error, float(errors.mean()), time.perf_counter() - start))
                if callback is not None and callback(len(rows) - 1, X, errors, search):
                    break
        finally:
            search.close()
        if best_x is None:
            raise RuntimeError(f"{self.name}: the search proposed no candidate")
        n, best, mean, wall = (np.array(c) for c in zip(*rows, strict=True))
        history = History(n.astype(np.int64), best, mean, wall)
        log.debug("%s seed %d: best %.4g after %d solves", self.name, seed, best_error, used)
        return RunResult(
            self.name,
            seed,
            self.settings,
            best_error,
            best_x,
            task.space.decode(best_x),
            used,
            history,
            float(wall[-1]),
        )


# --- validation and shared pieces -----------------------------------------------------------


def check_int(name: str, value: Any, low: int) -> None:
    """ValueError naming ``name`` unless ``value`` is an int >= ``low``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise ValueError(f"{name}: expected an int >= {low}, got {value!r}")


def check_float(
    name: str, value: Any, low: float, high: float = math.inf, open_low: bool = False
) -> None:
    """ValueError naming ``name`` unless ``value`` is a real in [low, high] ((low, high] if
    ``open_low``)."""
    ok = isinstance(value, int | float | np.floating | np.integer) and not isinstance(value, bool)
    if ok:
        ok = (value > low if open_low else value >= low) and value <= high
    if not ok:
        interval = f"{'(' if open_low else '['}{low}, {high}]"
        raise ValueError(f"{name}: expected a number in {interval}, got {value!r}")


def check_choice(name: str, value: Any, choices: Sequence[Any]) -> None:
    """ValueError naming ``name`` unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise ValueError(f"{name}: expected one of {choices}, got {value!r}")


def uniform(rng: np.random.Generator, n: int, dimension: int) -> np.ndarray:
    """(n, d) points drawn uniformly from [-1, 1]^d."""
    return rng.uniform(-1.0, 1.0, size=(n, dimension))


def reflect(x: np.ndarray) -> np.ndarray:
    """x folded into [-1, 1] by mirror reflection at the bounds (any distance outside)."""
    y = np.mod(np.asarray(x, float) + 1.0, 4.0)
    return np.where(y > 2.0, 4.0 - y, y) - 1.0
