"""Benchmark search agents on hmenv tasks: agents x tasks x seeds at a budget, resumable.

    python -m experiments.benchmark --agents ga pso sa cmaes --tasks table3 --seeds 0 1 2 \\
        --budget 5000 --out results/bench

Each finished run is appended as one JSON line to ``<out>/runs.jsonl`` (flushed and fsynced),
so a sweep killed at any point and started again skips the runs already there: none is lost
or repeated. A run is identified by (agent, task, seed, budget, hyperparameters) and is
deterministic, so the backend that ran it does not change its result. The sweep's
:class:`Settings` go to ``<out>/settings.json``; at the end ``<out>/summary.md`` (median and
IQR of the best error per agent x task, median wall time, median solves to reach 1 %) and
one convergence figure per task, ``<out>/convergence_<task>.png`` (like paper Fig. 3 a-c).

Backends: ``local`` (default) runs in this process with ``--workers 1`` and on a process
pool otherwise (each process compiles the numba kernels once, or loads them from numba's
cache; one worker is the default because each evaluation already uses every core).
``ray`` runs the same jobs as Ray tasks (``--address`` of a cluster, else a local Ray).
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import dataclasses
import json
import multiprocessing
import os
import sys
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import agents
import hmenv

#: Threshold of the "solves to reach" column (a fraction: 1 %).
TARGET_ERROR = 0.01


@dataclass
class Settings:
    """One sweep: every agent on every task for every seed."""

    agents: list[str]
    """Agent names (``agents.names()``)."""
    tasks: list[str]
    """Task names (``hmenv.tasks.names()``)."""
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

    def jobs(self) -> list[Job]:
        """The sweep's runs, in agent, task, seed order."""
        own = self.budget is None
        budgets = {t: hmenv.tasks.make(t).budget if own else self.budget for t in self.tasks}
        return [
            Job(a, t, s, budgets[t], self.hyperparameters.get(a, {}))
            for a in self.agents
            for t in self.tasks
            for s in self.seeds
        ]


@dataclass(frozen=True)
class Job:
    """One run: ``agents.make(agent, **hyperparameters).run(task, budget, seed)``."""

    agent: str
    task: str
    seed: int
    budget: int
    hyperparameters: dict = field(default_factory=dict, hash=False)

    @property
    def key(self) -> str:
        return job_key(self.agent, self.task, self.seed, self.budget, self.hyperparameters)


def job_key(agent, task, seed, budget, hyperparameters) -> str:
    """The identity of a run in runs.jsonl."""
    return json.dumps([agent, task, seed, budget, hyperparameters], sort_keys=True)


def run_job(job: Job) -> dict:
    """Run one job; returns its JSON record (the :class:`agents.RunResult` fields, the job's
    fields, and ``evaluations_to_1pct``)."""
    task = hmenv.tasks.make(job.task)
    result = agents.make(job.agent, **job.hyperparameters).run(task, job.budget, job.seed)
    record = result.to_dict()
    record.update(dataclasses.asdict(job))
    record["evaluations_to_1pct"] = result.history.evaluations_to(TARGET_ERROR)
    return record


def record_key(record: dict) -> str:
    r = record
    return job_key(r["agent"], r["task"], r["seed"], r["budget"], r["hyperparameters"])


# --- the store of finished runs -------------------------------------------------------------


class RunStore:
    """``runs.jsonl``: one JSON record per line, appended and fsynced one run at a time.

    Opening it drops a trailing partial line (a write cut off by a kill), so the file is
    always a sequence of whole records.
    """

    def __init__(self, path: Path):
        self.path = Path(path)
        self.records: dict[str, dict] = {}
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        whole = data[: data.rfind(b"\n") + 1]
        if len(whole) < len(data):
            with open(self.path, "r+b") as f:
                f.truncate(len(whole))
        for line in whole.decode().splitlines():
            if line.strip():
                record = json.loads(line)
                self.records[record_key(record)] = record

    def append(self, record: dict) -> None:
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(json.dumps(record) + "\n")
            f.flush()
            os.fsync(f.fileno())
        self.records[record_key(record)] = record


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


class LocalBackend(Backend):
    """This process for one worker, else a pool of ``workers`` spawned processes."""

    def __init__(self, workers: int = 1):
        if workers < 1:
            raise ValueError(f"workers: expected >= 1, got {workers}")
        self.workers = workers

    def map_unordered(self, fn, jobs):
        if self.workers == 1:
            yield from map(fn, jobs)
            return
        context = multiprocessing.get_context("spawn")
        with cf.ProcessPoolExecutor(self.workers, mp_context=context) as pool:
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
            raise ImportError(
                "--backend ray needs Ray, which is not installed: pip install 'hmenv[dist]'"
            ) from None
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
    if settings.backend == "ray":
        return RayBackend(settings.address, settings.workers)
    raise ValueError(f"backend: expected 'local' or 'ray', got {settings.backend!r}")


# --- the sweep ------------------------------------------------------------------------------


def run_sweep(settings: Settings, on_record: Callable[[dict], None] | None = None) -> list[dict]:
    """Run every job of ``settings`` not yet in ``<out>/runs.jsonl``, then write the summary
    and the figures. Returns the sweep's records (agent, task, seed order).

    ``on_record(record)`` is called after each run is stored.
    """
    from tqdm import tqdm

    out = Path(settings.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "settings.json").write_text(json.dumps(dataclasses.asdict(settings), indent=2))
    store = RunStore(out / "runs.jsonl")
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
    (out / "summary.md").write_text(summary_markdown(records))
    for task in settings.tasks:
        plot_convergence([r for r in records if r["task"] == task], out / f"convergence_{task}.png")
    return records


# --- reports --------------------------------------------------------------------------------


def group(records: Iterable[dict]) -> dict[tuple[str, str], list[dict]]:
    """Records by (agent, task), in first-seen order."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in records:
        groups.setdefault((r["agent"], r["task"]), []).append(r)
    return groups


def median_error(records: list[dict]) -> float:
    """Median best error over the records (a fraction)."""
    return float(np.median([r["best_error"] for r in records]))


def summary_markdown(records: list[dict]) -> str:
    """The Markdown table: per agent x task, the median and IQR of the best error (%), the
    median wall time (s) and the median solves to reach 1 % (runs that never did count as
    infinite: "—" when half or more never did)."""
    lines = [
        "| agent | task | runs | median error (%) | IQR (%) | median wall time (s) "
        "| median solves to 1 % | reached 1 % |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (agent, task), rs in group(records).items():
        err = 100 * np.array([r["best_error"] for r in rs])
        q1, q3 = np.percentile(err, [25, 75])
        wall = np.median([r["wall_time"] for r in rs])
        hits = [r["evaluations_to_1pct"] for r in rs]
        to_1 = np.median([np.inf if h is None else h for h in hits])
        reached = sum(h is not None for h in hits)
        lines.append(
            f"| {agent} | {task} | {len(rs)} | {np.median(err):.3f} | {q1:.3f}–{q3:.3f} "
            f"| {wall:.1f} | {'—' if np.isinf(to_1) else f'{to_1:.0f}'} | {reached}/{len(rs)} |"
        )
    return "\n".join(lines) + "\n"


def plot_convergence(records: list[dict], path: Path) -> None:
    """One panel per agent (paper Fig. 3 a-c): best-so-far error (lines) and each
    generation's mean error (dots) against forward solves, every seed, log scale in %."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = group(records)
    if not groups:
        return
    fig, axes = plt.subplots(1, len(groups), figsize=(4 * len(groups), 3.4), squeeze=False)
    for ax, ((agent, task), rs) in zip(axes[0], groups.items(), strict=True):
        for i, r in enumerate(rs):
            h = r["history"]
            n = np.array(h["n_evaluations"])
            mean_label, best_label = ("generation mean", "best so far") if i == 0 else (None, None)
            ax.plot(n, 100 * np.array(h["mean_error"]), ".", color="tab:blue", ms=1.5, alpha=0.4,
                    label=mean_label)  # fmt: skip
            ax.plot(n, 100 * np.array(h["best_error"]), "-", color="black", lw=1, label=best_label)
        ax.set(yscale="log", xlabel="forward solves", title=f"{agent}: {task} ({len(rs)} seeds)")
    axes[0, 0].set_ylabel("error (%)")
    axes[0, 0].legend(loc="upper right", fontsize="small", markerscale=4)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# --- command line ---------------------------------------------------------------------------


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--agents", nargs="+", default=["ga", "pso", "sa"], choices=agents.names())
    p.add_argument("--tasks", nargs="+", default=["table3"], choices=hmenv.tasks.names())
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--budget", type=int, default=None, help="solves per run (task's own)")
    p.add_argument("--out", default="results/bench")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--address", default=None, help="Ray cluster address")
    p.add_argument(
        "--hyperparameters",
        type=json.loads,
        default={},
        help='JSON per agent, e.g. \'{"pso": {"v_max": 0.2}}\'',
    )
    return p


def settings_from_args(argv=None, **defaults) -> Settings:
    """:class:`Settings` from the command line (``defaults`` replace the parser's)."""
    p = parser()
    p.set_defaults(**defaults)
    return Settings(**vars(p.parse_args(argv)))


def main(argv=None) -> None:
    settings = settings_from_args(argv)
    run_sweep(settings)
    print((Path(settings.out) / "summary.md").read_text(), end="")
    print(f"runs: {Path(settings.out) / 'runs.jsonl'}", file=sys.stderr)


if __name__ == "__main__":
    main()
