"""The ask/tell interface every agent shares, its one run loop, and the run's result.

An :class:`Agent` holds hyperparameters only. :meth:`Agent.run` makes a fresh :class:`Search`
(the per-run state) from one ``np.random.Generator(seed)`` and drives it::

    X = search.ask()              # (n, d) candidates in [-1, 1]^d, n >= 1; (0, d) when finished
    errors = task.evaluate(X)     # (n,) one batch call: one parallel simulate_batch
    search.tell(X, errors)

The budget counts forward solves (rows of X). The loop never exceeds it: the rows of the last
generation past the budget are dropped before evaluation and ``tell`` receives the shorter
batch. The task is an :class:`AgentTask` (:class:`hmenv.tasks.Task` is one); the gradient
agents need a :class:`GradientTask`. Every agent keeps its run's books in one :class:`RunTrace`.

Every hyperparameter is declared once, as a dataclass field made by :func:`setting`: its type
is the field's annotation and its finite range a :class:`Bounds`. Making an agent checks them
all (:func:`check_settings`: a ValueError naming the setting); :meth:`Agent.check_run` adds
what depends on the run (sizes bounded by the budget, shapes by the dimension) and runs before
any solve.

Every agent takes a warm start, ``x0``: a design vector (d,) in [-1, 1] (the one setting
declared here, on :class:`Agent`; checked for length d by :meth:`Agent.check_run`). The run
evaluates it first, as one solve of its budget, so its best error is never worse than x0's;
each agent's docstring says how x0 then seeds its search (the ask/tell agents through
:meth:`Agent.warm_first`).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import sys
import time
import types
import typing
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Generic, Protocol, TypeVar

import numpy as np
import numpy.typing as npt

from hmenv.validation import check_cost

if TYPE_CHECKING:
    from hmenv.spaces import DesignSpace

log = logging.getLogger(__name__)

#: callback(generation_index, X (n, d), errors (n,), state: the Search) -> True to stop early.
#: Each row of X is one forward solve, unless ``state`` has an int attribute ``solves``: the
#: solves used so far (:func:`hmenv.callbacks.solves_after` reads it).
Callback = Callable[[int, np.ndarray, np.ndarray, "Search"], Any]


class AgentTask(Protocol):
    """What a search agent uses of a task (:class:`hmenv.tasks.Task` is one).

    ``space`` decodes a design vector (``space.decode(x) -> Design``) and marks its set
    coordinates (``space.levels``: (d,) int, k for a coordinate that decodes to one of k
    values, 0 if continuous).
    """

    @property
    def dimension(self) -> int:
        """d, the length of a design vector."""
        ...

    @property
    def budget(self) -> int:
        """Forward solves of a run when the caller gives none."""
        ...

    @property
    def space(self) -> DesignSpace: ...

    def evaluate(self, X: npt.ArrayLike) -> np.ndarray:
        """(n,) errors of the design vectors X (n, d) in [-1, 1], one batch."""
        ...


class GradientTask(AgentTask, Protocol):
    """An :class:`AgentTask` with the exact gradient the gradient agents descend on."""

    def value_and_grad(self, X: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(n,) errors and (n, d) their gradients in u (rows NaN where undefined)."""
        ...

    def relaxed(self) -> GradientTask:
        """The task on its continuous relaxation (every coordinate continuous)."""
        ...


#: The task type an agent takes: what it uses of a task.
TaskT = TypeVar("TaskT", bound=AgentTask, contravariant=True)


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
        settings: the agent's hyperparameters (:attr:`Agent.settings`).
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


class RunTrace:
    """The books of one run, kept the same way by every agent: the forward solves charged
    against the budget, the best design so far, the history rows and the run's callback.

    :meth:`charge` counts solves, :meth:`record` takes each evaluated batch, :meth:`result`
    makes the :class:`RunResult`. Only designs of the task's own space (``scored``) can be the
    best; the history starts at the first of them.

    Attributes:
        budget: forward solves the run may use.
        used: forward solves charged so far (``solves`` too: the count
            :func:`hmenv.callbacks.solves_after` reads).
        best_error, best_x: the best scored design so far (inf and None before the first).
        rows: one (solves, best error, mean error, wall time s) per recorded batch.
        stopped: the callback returned True.
    """

    def __init__(self, budget: int, callback: Callback | None):
        self.budget, self.callback = budget, callback
        self.used = 0
        self.best_error: float = math.inf
        self.best_x: np.ndarray | None = None
        self.rows: list[tuple[int, float, float, float]] = []
        self.stopped = False
        self.start = time.perf_counter()

    @property
    def solves(self) -> int:
        return self.used

    def charge(self, solves: int) -> None:
        """Count ``solves`` more forward solves."""
        self.used += solves

    def record(self, X: np.ndarray, errors: np.ndarray, state: Any, scored: bool = True) -> None:
        """Take the designs X (n, d) with their ``errors`` (n,), already charged: keep the best
        if ``scored``, add a history row, and call the callback with ``state`` (the agent's
        run state), which may set ``stopped``."""
        i = int(np.argmin(errors))
        if scored and (self.best_x is None or errors[i] < self.best_error):
            self.best_error, self.best_x = float(errors[i]), X[i].copy()
        if self.best_x is None:
            return  # the history starts at the first design of the task's own space
        wall = time.perf_counter() - self.start
        self.rows.append((self.used, self.best_error, float(np.mean(errors)), wall))
        if self.callback is not None and self.callback(len(self.rows) - 1, X, errors, state):
            self.stopped = True

    def history(self) -> History:
        n, best, mean, wall = np.array(self.rows, float).reshape(-1, 4).T
        return History(n.astype(np.int64), best, mean, wall)

    def result(
        self,
        agent: Agent[Any],
        seed: int,
        task: AgentTask,
        result_type: type[RunResult] = RunResult,
        **extra: Any,
    ) -> RunResult:
        """The run's :class:`RunResult`, or of its subclass ``result_type`` with the ``extra``
        fields (e.g. :class:`hmenv.agents.rl.RLRunResult`)."""
        if self.best_x is None:
            raise RuntimeError(f"{agent.name}: the run evaluated no design of the task's space")
        history = self.history()
        return result_type(
            agent.name, seed, agent.settings, self.best_error, self.best_x,
            task.space.decode(self.best_x), self.used, history, float(history.wall_time[-1]),
            **extra,
        )  # fmt: skip


# --- hyperparameters ------------------------------------------------------------------------


@dataclass(frozen=True)
class Bounds:
    """The declared range of one hyperparameter (see :func:`setting`).

    A number, and each item of a tuple, lies in [low, high] ((low, high] if ``open_low``);
    ``per_budget``: a size also at most the run's budget (:meth:`Agent.check_run`);
    ``choices``: the allowed strings; ``length``: (least, most) items of a ``tuple[X, ...]``.
    """

    low: float = -math.inf
    high: float = math.inf
    open_low: bool = False
    per_budget: bool = False
    choices: tuple[str, ...] = ()
    length: tuple[int, int] = (1, 64)


def setting(default: Any, **bounds: Any) -> Any:
    """A hyperparameter: a dataclass field of ``default`` declaring its :class:`Bounds`
    (keywords); its type is the field's annotation."""
    return dataclasses.field(default=default, metadata={"bounds": Bounds(**bounds)})


@dataclass(frozen=True, kw_only=True)
class Agent(Generic[TaskT]):
    """Base class: a frozen keyword-only dataclass of hyperparameters, as its subclasses are.

    ``Agent[T]`` runs on tasks of type T: the ask/tell agents on any :class:`AgentTask`, the
    gradient agents on a :class:`GradientTask`, the RL agents on a :class:`hmenv.tasks.Task`.

    Args:
        x0: warm start, a design vector (d,) in [-1, 1], evaluated first (one solve of the
            budget) and then seeding the search as the agent's docstring says; None: a cold
            start.
    """

    name: ClassVar[str]
    #: Whether it calls ``task.value_and_grad`` (so a run needs the adjoint's kernels).
    uses_gradient: ClassVar[bool] = False
    x0: tuple[float, ...] | None = setting(None, low=-1.0, high=1.0, length=(1, 10**5))

    def __post_init__(self) -> None:
        check_settings(self)

    def check_run(self, dimension: int, budget: int, force: bool = False) -> None:
        """ValueError naming the setting unless the settings fit a run of ``budget`` solves
        on d = ``dimension`` coordinates: a size declared ``per_budget`` is at most the
        budget (or its default, if larger), and its size x d x 8 bytes at most
        ``COSTS["search_bytes"]`` (2 GiB) unless ``force``; ``x0`` has d coordinates. Runs
        before any solve."""
        check_int("budget", budget, 1)
        check_int("dimension", dimension, 1)
        if self.x0 is not None and len(self.x0) != dimension:
            raise ValueError(f"x0: expected {dimension} coordinates, got {len(self.x0)}")
        for f in dataclasses.fields(self):
            bounds, value = f.metadata.get("bounds"), getattr(self, f.name)
            if bounds is not None and bounds.per_budget and value is not None:
                default = f.default if isinstance(f.default, int) else 0
                if value > max(budget, default):
                    most = f" or the default ({default})" if default > budget else ""
                    raise ValueError(
                        f"{f.name}: expected at most the budget ({budget}){most}, got {value}"
                    )
                what = f"bytes of memory ({value} points x {dimension} coordinates x 8 B)"
                check_cost(f.name, 8 * value * dimension, "search_bytes", what, force)

    def search(
        self, dimension: int, levels: np.ndarray, budget: int, rng: np.random.Generator
    ) -> Search:
        """A fresh :class:`Search` for d = ``dimension`` coordinates and ``budget`` solves."""
        raise NotImplementedError

    def warm_first(self, X: np.ndarray) -> np.ndarray:
        """The first candidates X (n, d) of a run, drawn as usual, with row 0 the warm start
        ``x0`` (X unchanged without one): so the run evaluates x0 first, whatever the budget
        (a batch past the budget loses its last rows). Replaces the row in place."""
        if self.x0 is not None:
            X[0] = self.x0
        return X

    @property
    def settings(self) -> dict:
        """The hyperparameters as a dict (JSON-ready); ``x0`` is in it only when set, so a
        record shows a warm start, and a cold run's has no entry for it."""
        return {k: v for k, v in dataclasses.asdict(self).items() if k != "x0" or v is not None}

    def run(
        self,
        task: TaskT,
        budget: int | None = None,
        seed: int = 0,
        callback: Callback | None = None,
        force: bool = False,
    ) -> RunResult:
        """Minimise ``task.evaluate`` with at most ``budget`` forward solves (default
        ``task.budget``), drawing all randomness from ``np.random.Generator(seed)``.

        ``callback(generation_index, X, errors, state)`` runs after each ``tell`` (``state``
        is the :class:`Search`); returning True stops the run. ``force``: see
        :meth:`check_run`.
        """
        budget = task.budget if budget is None else budget
        check_int("budget", budget, 1)
        check_int("seed", seed, 0)
        self.check_run(int(task.dimension), budget, force)
        dim = int(task.dimension)
        levels = np.asarray(task.space.levels, dtype=np.int64)
        search = self.search(dim, levels, budget, np.random.default_rng(seed))
        trace = RunTrace(budget, callback)
        try:
            while trace.used < budget and not trace.stopped:
                X = np.asarray(search.ask(), dtype=float)
                if X.ndim != 2 or X.shape[1] != dim:
                    raise ValueError(f"ask: expected shape (n, {dim}), got {X.shape}")
                if X.shape[0] == 0:
                    break
                X = X[: budget - trace.used]
                errors = np.asarray(task.evaluate(X), dtype=float)
                if errors.shape != (X.shape[0],) or np.isnan(errors).any():
                    raise ValueError(f"evaluate: expected {X.shape[0]} errors without NaN")
                trace.charge(X.shape[0])
                search.tell(X, errors)
                trace.record(X, errors, search)
        finally:
            search.close()
        log.debug("%s seed %d: best %.4g after %d solves", self.name, seed, trace.best_error,
                  trace.used)  # fmt: skip
        return trace.result(self, seed, task)


# --- validation and shared pieces -----------------------------------------------------------


def check_int(name: str, value: Any, low: float, high: float = math.inf) -> None:
    """ValueError naming ``name`` unless ``value`` is an int (not a bool) in [low, high]."""
    bad = isinstance(value, bool) or not isinstance(value, int | np.integer)
    if bad or not low <= value <= high:
        least = "" if low == -math.inf else f" >= {low:g}"
        most = "" if high == math.inf else f" and <= {high:g}"
        raise ValueError(f"{name}: expected an int{least}{most}, got {value!r}")


def check_float(
    name: str, value: Any, low: float, high: float = math.inf, open_low: bool = False
) -> None:
    """ValueError naming ``name`` unless ``value`` is a finite real (not a bool, not
    subnormal) in [low, high] ((low, high] if ``open_low``)."""
    ok = isinstance(value, int | float | np.floating | np.integer) and not isinstance(value, bool)
    if ok:
        ok = math.isfinite(value) and not 0 < abs(value) < sys.float_info.min
        ok = ok and (value > low if open_low else value >= low) and value <= high
    if not ok:
        interval = f"{'(' if open_low else '['}{low:g}, {high:g}]"
        raise ValueError(f"{name}: expected a finite number in {interval}, got {value!r}")


def check_choice(name: str, value: Any, choices: Sequence[Any]) -> None:
    """ValueError naming ``name`` unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise ValueError(f"{name}: expected one of {choices}, got {value!r}")


def check_settings(agent: Any) -> None:
    """Check every field of the dataclass ``agent`` against its annotation and
    :class:`Bounds` (:func:`checked`); store the normalised values (lists as tuples). A field
    not made by :func:`setting` (your own agent's) is checked by its type alone, where
    :func:`checked` knows it."""
    hints = typing.get_type_hints(type(agent))
    for f in dataclasses.fields(agent):
        bounds = f.metadata.get("bounds")
        try:
            value = checked(f.name, getattr(agent, f.name), hints[f.name], bounds or Bounds())
        except _Unchecked:
            if bounds is not None:
                raise
            continue
        object.__setattr__(agent, f.name, value)


class _Unchecked(TypeError):
    """A setting of a type :func:`checked` has no check for."""


def checked(name: str, value: Any, hint: Any, bounds: Bounds) -> Any:
    """``value`` as the type ``hint`` (bool, int, float, str, ``X | None``, ``tuple[X, ...]``,
    ``tuple[X, Y]``) within ``bounds``; else ValueError naming ``name``."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = typing.get_args(hint)
        if value is None and type(None) in args:
            return None
        (hint,) = (a for a in args if a is not type(None))
    if typing.get_origin(hint) is tuple:
        return _checked_tuple(name, value, typing.get_args(hint), bounds)
    if hint is bool:
        if not isinstance(value, bool | np.bool_):
            raise ValueError(f"{name}: expected true or false, got {value!r}")
        return bool(value)
    if hint is int:
        check_int(name, value, bounds.low, bounds.high)
        return int(value)
    if hint is float:
        check_float(name, value, bounds.low, bounds.high, bounds.open_low)
        return float(value)
    if hint is str:
        if bounds.choices:
            check_choice(name, value, bounds.choices)
        elif not (isinstance(value, str) and value):
            raise ValueError(f"{name}: expected a non-empty string, got {value!r}")
        return value
    raise _Unchecked(f"{name}: a setting of type {hint} cannot be checked")


def _checked_tuple(name: str, value: Any, items: tuple, bounds: Bounds) -> tuple:
    """``value`` (a list or tuple) as a tuple of ``items`` (``(X, ...)`` or one type each)."""
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray):
        raise ValueError(f"{name}: expected a list, got {value!r}")
    least, most = bounds.length if items[-1] is Ellipsis else (len(items), len(items))
    if not least <= len(value) <= most:
        count = least if least == most else f"{least} to {most}"
        raise ValueError(f"{name}: expected {count} items, got {value!r}")
    types_ = items[:1] * len(value) if items[-1] is Ellipsis else items
    return tuple(
        checked(f"{name}[{i}]", v, t, bounds)
        for i, (v, t) in enumerate(zip(value, types_, strict=True))
    )


def uniform(rng: np.random.Generator, n: int, dimension: int) -> np.ndarray:
    """(n, d) points drawn uniformly from [-1, 1]^d."""
    return rng.uniform(-1.0, 1.0, size=(n, dimension))


def reflect(x: np.ndarray) -> np.ndarray:
    """x folded into [-1, 1] by mirror reflection at the bounds (any distance outside)."""
    y = np.mod(np.asarray(x, float) + 1.0, 4.0)
    return np.where(y > 2.0, 4.0 - y, y) - 1.0
