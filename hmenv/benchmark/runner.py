"""The sweep: every agent on every task for every seed at a budget, resumable, on a backend.

Each finished run is appended as one JSON line to ``<out>/runs.jsonl`` (:mod:`.store`), so a
sweep killed at any point and started again skips the runs already there: none is lost or
repeated. A run is identified by (agent, task, seed, budget, hyperparameters) and is
deterministic, so the backend that ran it does not change its result. Tasks are the registered
paper tasks (:func:`hmenv.tasks.names`) or a suite's instances (``suite="planted-v1"``,
:mod:`hmenv.suites`); a sweep folder holds one suite (and version) only.

Every record holds, besides :class:`hmenv.agents.RunResult`'s fields and the job's, the best-so-far
``trace`` (``solves``: the solve counts at which the best error fell, from 1;
``best_error``: the best error then), the suite's ``suite`` and ``suite_digest`` (None for
paper tasks) and the task's difficulty ``class`` (the task's name for paper tasks).

Backends: ``local`` runs in this process with one worker and on a process pool otherwise (each
process compiles the numba kernels once, or loads them from numba's cache; one worker is the
default because each evaluation already uses every core). ``ray`` runs the same jobs as Ray
tasks (``address`` of a cluster, else a local Ray of ``workers`` CPUs).
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import json
import multiprocessing
import os
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import atomic
from .. import tasks as _tasks
from ..callbacks import solves_after
from ..folderlock import FolderLock
from ..physics.static import SYMMETRIES
from .report import plot_convergence, summary_markdown
from .store import RunStore, check_suite, job_key, load_suite, suite_digest

#: Threshold of the summary's "solves to reach" column (a fraction: 1 %).
TARGET_ERROR = 0.01
BACKENDS = ("local", "ray")


def _agents():
    from hmenv import agents  # the sibling package, imported when first needed

    return agents


def _check_int(name, value, low) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise ValueError(f"{name}: expected an int >= {low}, got {value!r}")


@dataclass
class Settings:
    """One sweep: every agent on every task for every seed. Invalid values raise ValueError
    naming the field (an agent whose extra is missing raises ImportError)."""

    agents: list[str]
    """Agent names (``agents.names()``)."""
    tasks: list[str]
    """Task names (``hmenv.tasks.names()``) or task files (``FILE.toml``), or with ``suite`` a
    subset of its instances (empty: all of them)."""
    seeds: list[int]
    """Seeds of ``np.random.Generator``; one run per seed."""
    budget: int | None = None
    """Forward solves per run; None: each task's own budget (the paper's 5000)."""
    out: str = "results/bench"
    """Output directory (runs.jsonl, settings.json, summary.md, convergence PNGs)."""
    workers: int = 1
    """Local processes (1 runs in this process); with ``ray`` and no address, the CPUs of the
    local Ray."""
    backend: str = "local"
    """``local`` or ``ray``."""
    address: str | None = None
    """Ray cluster address (``ray`` backend); None starts or joins a local Ray."""
    hyperparameters: dict[str, dict] = field(default_factory=dict)
    """Per agent name, keyword overrides of its defaults."""
    suite: str | None = None
    """A suite of :mod:`hmenv.suites` (its instances are the tasks), or None (paper tasks)."""
    symmetry: str | None = None
    """The tasks' physics (``hmenv.tasks.Task.symmetry``: auto, planar, none), or None for
    each task's own (auto for the paper's tasks)."""

    def __post_init__(self):
        agents = _agents()
        if not self.agents:
            raise ValueError("agents: expected at least one agent")
        for name in self.agents:
            if name not in agents.names():
                raise ValueError(f"agents: unknown agent {name!r}; registered: {agents.names()}")
        if not self.seeds:
            raise ValueError("seeds: expected at least one seed")
        for seed in self.seeds:
            _check_int("seeds", seed, 0)
        if self.budget is not None:
            _check_int("budget", self.budget, 1)
        _check_int("workers", self.workers, 1)
        if self.backend not in BACKENDS:
            raise ValueError(f"backend: expected one of {BACKENDS}, got {self.backend!r}")
        if self.symmetry is not None and self.symmetry not in SYMMETRIES:
            raise ValueError(f"symmetry: expected one of {SYMMETRIES}, got {self.symmetry!r}")
        known = _tasks.names() if self.suite is None else tuple(load_suite(self.suite).tasks)
        if self.suite is None and not self.tasks:
            raise ValueError("tasks: expected at least one task (or a suite)")
        for name in self.tasks:
            if self.suite is None and _tasks.is_task_file(name):
                _tasks.load(name)  # a bad task file is refused before any run
            elif name not in known:
                where = "registered" if self.suite is None else f"in suite {self.suite}"
                raise ValueError(f"tasks: unknown task {name!r}; {where}: {', '.join(known)}")
        hp = self.hyperparameters
        if not isinstance(hp, dict) or not all(isinstance(v, dict) for v in hp.values()):
            raise ValueError("hyperparameters: expected a dict of agent name -> dict")
        if set(hp) - set(self.agents):
            raise ValueError(
                f"hyperparameters: {sorted(set(hp) - set(self.agents))} not among the "
                f"sweep's agents {self.agents}"
            )
        runs = [resolve_task(t, self.suite) for t in self.task_names()]
        for name in self.agents:
            try:  # for every run, before the first: a sweep never stops on a setting
                for t in runs:
                    budget = t.budget if self.budget is None else self.budget
                    agents.make(name, budget=budget, dimension=t.dimension, **hp.get(name, {}))
            except (TypeError, ValueError) as exc:
                raise ValueError(f"hyperparameters: {name}: {exc}") from None

    def task_names(self) -> list[str]:
        """The sweep's tasks: ``tasks``, or every instance of the suite."""
        if self.suite is not None and not self.tasks:
            return list(load_suite(self.suite).tasks)
        return list(self.tasks)

    def jobs(self) -> list[Job]:
        """The sweep's runs, in agent, task, seed order."""
        names = self.task_names()
        budget = self.budget
        budgets = {
            t: resolve_task(t, self.suite).budget if budget is None else budget for t in names
        }
        once = dict.fromkeys  # an agent, task or seed named twice runs once
        return [
            Job(a, t, s, budgets[t], self.hyperparameters.get(a, {}), self.suite, self.symmetry)
            for a in once(self.agents)
            for t in once(names)
            for s in once(self.seeds)
        ]


@dataclass(frozen=True)
class Job:
    """One run: ``agents.make(agent, **hyperparameters).run(task, budget, seed)``."""

    agent: str
    task: str
    seed: int
    budget: int
    hyperparameters: dict = field(default_factory=dict, hash=False)
    suite: str | None = None
    symmetry: str | None = None

    @property
    def key(self) -> str:
        return job_key(
            self.agent, self.task, self.seed, self.budget, self.hyperparameters, self.symmetry
        )


def resolve_task(name: str, suite: str | None = None, symmetry: str | None = None) -> _tasks.Task:
    """The paper task ``name``, or the instance ``name`` of ``suite``, with ``symmetry`` (None:
    the task's own)."""
    task = _tasks.make(name) if suite is None else load_suite(suite).tasks[name]
    return task if symmetry is None else dataclasses.replace(task, symmetry=symmetry)


def task_class(name: str, suite: str | None = None) -> str:
    """The difficulty class of an instance of ``suite``; a paper task is its own class."""
    return name if suite is None else load_suite(suite).classes[name]


class Trace:
    """An agent callback that keeps the best-so-far trace: the solve count (from 1) of every
    candidate that improved on the best error, and that error. Solves are counted as the
    agent charges them (:func:`hmenv.callbacks.solves_after`: a value-and-gradient costs 2), spread
    evenly over a batch's rows. ``improved_rows``: the rows of the last batch that improved."""

    def __init__(self):
        self.solves: list[int] = []
        self.best_error: list[float] = []
        self.improved_rows: list[int] = []
        self._count = 0

    def __call__(self, generation, X, errors, state=None) -> None:
        errors = np.asarray(errors, float)
        total = solves_after(state, self._count, errors.size)
        spent = total - self._count
        best = self.best_error[-1] if self.best_error else np.inf
        self.improved_rows = []
        for i, e in enumerate(errors):
            if e < best:
                best = float(e)
                self.solves.append(self._count + -(-(i + 1) * spent // errors.size))
                self.best_error.append(best)
                self.improved_rows.append(i)
        self._count = total

    def to_dict(self) -> dict:
        return {"solves": self.solves, "best_error": self.best_error}


def run_job(job: Job) -> dict:
    """Run one job; returns its JSON record (module docstring)."""
    task = resolve_task(job.task, job.suite, job.symmetry)
    trace = Trace()
    agent = _agents().make(job.agent, **job.hyperparameters)
    result = agent.run(task, job.budget, job.seed, callback=trace)
    record = result.to_dict()
    record.update(dataclasses.asdict(job))
    record["evaluations_to_1pct"] = result.history.evaluations_to(TARGET_ERROR)
    record["trace"] = trace.to_dict()
    record["suite_digest"] = suite_digest(job.suite)
    record["class"] = task_class(job.task, job.suite)
    return record


# --- backends -------------------------------------------------------------------------------


class Backend:
    """Runs jobs somewhere and yields their records as they finish (any order)."""

    def map_unordered(self, fn: Callable[[Job], dict], jobs: list[Job]) -> Iterator[dict]:
        raise NotImplementedError


def on_one_thread(fn: Callable[[Job], dict], job: Job) -> dict:
    """``fn(job)`` with numba on one thread: for workers that each own one CPU (a process
    pool, Ray tasks), where parallel kernels would oversubscribe the cores."""
    import numba

    numba.set_num_threads(1)
    return fn(job)


def _exit_with_parent(parent_pid: int, period: float = 1.0) -> None:
    """Pool initializer: a watchdog thread that ends this worker once its parent is gone (a
    sweep killed with SIGKILL or SIGTERM leaves no orphan to finish its job unseen)."""

    def watch():
        while os.getppid() == parent_pid:
            time.sleep(period)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


class LocalBackend(Backend):
    """This process for one worker, else a pool of ``workers`` spawned processes (each ends
    when this process does)."""

    def __init__(self, workers: int = 1):
        _check_int("workers", workers, 1)
        self.workers = workers

    def map_unordered(self, fn, jobs):
        if self.workers == 1:
            yield from map(fn, jobs)
            return
        context = multiprocessing.get_context("spawn")
        with cf.ProcessPoolExecutor(
            self.workers,
            mp_context=context,
            initializer=_exit_with_parent,
            initargs=(os.getpid(),),
        ) as pool:
            futures = [pool.submit(on_one_thread, fn, job) for job in jobs]
            try:
                for future in cf.as_completed(futures):
                    yield future.result()
            finally:
                for future in futures:
                    future.cancel()


class RayBackend(Backend):
    """Ray tasks, one per job, on the cluster at ``address``, else on a local Ray of
    ``num_cpus`` CPUs that this backend starts and shuts down again."""

    def __init__(self, address: str | None = None, num_cpus: int | None = None):
        try:
            import ray
        except ImportError:
            raise ImportError("backend: ray is not installed; pip install 'hmenv[dist]'") from None
        self.ray, self.address, self.num_cpus = ray, address, num_cpus

    def map_unordered(self, fn, jobs):
        ray = self.ray
        started = not ray.is_initialized()
        if started:
            local = {"num_cpus": self.num_cpus, "include_dashboard": False}
            ray.init(address=self.address, **({} if self.address else local))
        try:
            remote = ray.remote(num_cpus=1)(on_one_thread)
            pending = [remote.remote(fn, job) for job in jobs]
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                yield ray.get(done[0])
        finally:
            if started:
                ray.shutdown()


def make_backend(settings: Settings) -> Backend:
    if settings.backend == "local":
        return LocalBackend(settings.workers)
    return RayBackend(settings.address, settings.workers)


# --- the sweep ------------------------------------------------------------------------------


def run_sweep(settings: Settings, on_record: Callable[[dict], None] | None = None) -> list[dict]:
    """Run every job of ``settings`` not yet in ``<out>/runs.jsonl`` (holding the folder's
    :class:`hmenv.folderlock.FolderLock`), then write the summary and the convergence figures.
    Returns the sweep's records (agent, task, seed order).

    ``on_record(record)`` is called after each run is stored.
    """
    from tqdm import tqdm

    out = Path(settings.out)
    with FolderLock(out):
        store = RunStore(out / "runs.jsonl")
        check_suite(store.records.values(), settings.suite, store.path)
        atomic.write_text(out / "settings.json", json.dumps(dataclasses.asdict(settings), indent=2))
        jobs = settings.jobs()
        todo = [job for job in jobs if job.key not in store.records]
        backend = make_backend(settings)
        with tqdm(total=len(jobs), initial=len(jobs) - len(todo), desc="runs", unit="run") as bar:
            for record in backend.map_unordered(run_job, todo):
                store.append(record)
                bar.set_postfix_str(f"{record['agent']} {record['task']} seed {record['seed']}")
                bar.update()
                if on_record is not None:
                    on_record(record)
        records = [store.records[job.key] for job in jobs]
    atomic.write_text(out / "summary.md", summary_markdown(records))
    for cls in dict.fromkeys(r["class"] for r in records):
        plot_convergence([r for r in records if r["class"] == cls], out / f"convergence_{cls}.png")
    return records
