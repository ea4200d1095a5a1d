"""A designer trained through the solver against PPO, on the same planted family of targets.

    python -m experiments.designer                       # the issue's table, both tasks
    python -m experiments.designer --quick               # a smoke run, a few minutes

For each task:

1. Train an amortised designer (:func:`hmenv.amortized.train`: planted targets, 120,000 solves
   in all, seed 0) into ``OUT/TASK/designer``; a rerun resumes or reuses it.
2. Train PPO (``agents.make("ppo")``) for the same number of solves on the same family: every
   episode's target is a row of the designer's training pool (``OUT/TASK/designer/pool.npz``),
   so both learn from the same targets. Saved to ``OUT/TASK/ppo.zip``.
3. On ``n_targets`` held-out planted targets (:func:`hmenv.amortized.held_out_targets`, a
   generator seed that no training run uses), per target: the error of the designer's
   proposal (1 solve), the best error after ``polish_solves`` more solves of each of
   ``polishers`` (an agent warm-started from the proposal, ``x0``, or cold for comparison),
   and the error of PPO's proposal. The medians are also given apart for the targets in the
   x-z plane and those out of it: the equilibrium gap of the inverse agent covers only the
   first, where its least-squares proposal recovers a planted design exactly, with or without
   the designer.

Each target's row is appended to ``OUT/rows.jsonl`` as it finishes
(:class:`hmenv.benchmark.store.RunStore`), so a killed run resumes where it stopped.
``OUT/summary.md`` holds the table of medians, with the training wall times.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import hmenv.amortized as amortized
import hmenv.tasks
from hmenv import agents, atomic
from hmenv.agents.rl import propose
from hmenv.benchmark.store import KEY_FIELDS, RunStore, record_key


@dataclass(frozen=True)
class Polisher:
    """An agent run for ``polish_solves`` solves on each held-out target: warm-started from
    the designer's proposal, or (``warm=False``) without it, as a baseline."""

    agent: str
    settings: dict = field(default_factory=dict)
    warm: bool = True

    @property
    def label(self) -> str:
        return self.agent if self.warm else f"{self.agent}, no proposal"


@dataclass
class Settings:
    tasks: list[str] = field(default_factory=lambda: ["table3", "swimmer-parabola"])
    train_solves: int = 120_000
    n_targets: int = 200
    polishers: tuple[Polisher, ...] = (
        # in the task's own space: the set coordinates (|M| levels) held at the proposal's
        Polisher("lbfgs", {"relax": False}),
        Polisher("inverse"),
        Polisher("inverse", warm=False),
    )
    polish_solves: int = 20
    ppo: bool = True
    out: str = "results/designer"


QUICK = Settings(train_solves=6_000, n_targets=10, out="results/designer-quick")


def _row_key(
    task: str, index: int, settings: Settings, agent: str, polisher: Polisher | None = None
) -> dict:
    polish = {} if polisher is None else {"polish": dataclasses.asdict(polisher)}
    return {
        "agent": agent,
        "task": task,
        "seed": index,
        "budget": settings.polish_solves,
        "hyperparameters": {"train_solves": settings.train_solves, **polish},
    }


def _ppo(task, settings: Settings, pool: np.ndarray, path: Path):
    """PPO trained on the designer's pool of targets (loaded if already saved)."""
    from stable_baselines3 import PPO

    if path.exists():
        return PPO.load(path), json.loads(path.with_suffix(".json").read_text())["seconds"]
    import torch

    torch.set_num_threads(1)  # its small MLP: more threads only wait for each other
    agent = agents.make("ppo")
    start = time.perf_counter()
    model, _ = agent.train(task, settings.train_solves, seed=0, target_pool=pool)
    seconds = time.perf_counter() - start
    model.save(path)
    atomic.write_text(path.with_suffix(".json"), json.dumps({"seconds": seconds}))
    return model, seconds


def _designer_row(task, designer, target, index, settings, polisher: Polisher) -> dict:
    """The proposal's error and, after ``polisher``'s run (its first solve the proposal's, if
    warm), the best error."""
    one = task.with_targets(target)
    proposal = designer.propose(target[None])[0]
    proposal_error = float(one.evaluate(proposal[None])[0])
    warm = {"x0": tuple(proposal)} if polisher.warm else {}
    polish = agents.make(polisher.agent, **warm, **polisher.settings)
    polished = polish.run(one, budget=1 + settings.polish_solves, seed=index)
    best = polished.best_error if not polisher.warm else min(polished.best_error, proposal_error)
    return {
        **_row_key(task.name, index, settings, "designer", polisher),
        "planar": bool(np.abs(target[..., 1]).max() == 0.0),
        "proposal_error": proposal_error,
        "polished_error": float(best),
        "polish_solves": int(polished.n_evaluations),
    }


def _ppo_row(task, model, target, index, settings) -> dict:
    x = propose(model, task, target[None])
    error = float(task.with_targets(target).evaluate(x)[0])
    return {**_row_key(task.name, index, settings, "ppo"), "proposal_error": error}


def _rows(
    store: RunStore, make_row, name: str, n: int, settings: Settings, agent: str, polisher=None
) -> list:
    """The rows of the n held-out targets, each solved once and stored as it finishes."""
    rows = []
    for i in range(n):
        key = record_key(_row_key(name, i, settings, agent, polisher))
        if key not in store.records:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                store.append(make_row(i))
        rows.append(store.records[key])
    return rows


def _medians(errors: list[float], planar: np.ndarray) -> dict[str, float]:
    """Medians of ``errors`` (n,) over all targets, those in the x-z plane and the rest."""
    e = np.asarray(errors, float)
    parts = {"all": e, "planar": e[planar], "3-D": e[~planar]}
    return {k: float(np.median(v)) if v.size else math.nan for k, v in parts.items()}


def run(settings: Settings) -> list[dict]:
    out = Path(settings.out)
    out.mkdir(parents=True, exist_ok=True)
    store = RunStore(out / "rows.jsonl", required=KEY_FIELDS)
    summary = []
    for name in settings.tasks:
        task = hmenv.tasks.make(name)
        folder = out / name / "designer"
        train = amortized.TrainSettings(train_solves=settings.train_solves)
        designer = amortized.train(task, folder, train, progress=lambda p: print(p, flush=True))
        targets = amortized.held_out_targets(task, settings.n_targets)
        n = len(targets)
        planar = np.abs(targets[..., 1]).max(axis=(1, 2)) == 0.0
        result = {
            "task": name,
            "n_planar": int(planar.sum()),
            "polished": {},
            "designer_seconds": designer.meta["seconds"],
            "ppo": None,
            "ppo_seconds": None,
        }
        for polisher in settings.polishers:

            def designer_row(i, task=task, designer=designer, targets=targets, p=polisher):
                return _designer_row(task, designer, targets[i], i, settings, p)

            rows = _rows(store, designer_row, name, n, settings, "designer", polisher)
            result["proposal"] = _medians([r["proposal_error"] for r in rows], planar)
            result["polished"][polisher.label] = _medians(
                [r["polished_error"] for r in rows], planar
            )
            print(name, polisher.label, result["polished"][polisher.label], flush=True)
        if settings.ppo:
            with np.load(folder / "pool.npz") as f:
                pool = f["targets"]
            model, result["ppo_seconds"] = _ppo(task, settings, pool, out / name / "ppo.zip")

            def ppo_row(i, task=task, model=model, targets=targets):
                return _ppo_row(task, model, targets[i], i, settings)

            ppo_rows = _rows(store, ppo_row, name, n, settings, "ppo")
            result["ppo"] = _medians([r["proposal_error"] for r in ppo_rows], planar)
        summary.append(result)
        print(summary[-1], flush=True)
    _write_summary(out / "summary.md", settings, summary)
    return summary


def _percent(value: float) -> str:
    if math.isnan(value):
        return "-"
    return f"{100 * value:.1e} %" if value < 5e-5 else f"{100 * value:.2f} %"


def _write_summary(path: Path, settings: Settings, summary: list[dict]) -> None:
    labels = [p.label for p in settings.polishers]
    head = (
        f"Medians over {settings.n_targets} held-out planted targets; training "
        f"{settings.train_solves:,} solves per model. Polish: the best error after "
        f"{settings.polish_solves} more solves of each agent (a value and gradient costs 2).\n\n"
        "| task | targets | proposal alone (1 solve) | "
        + " | ".join(f"+ {label}" for label in labels)
        + " | PPO, same family (proposal) | designer training | PPO training |\n"
        + "|---" * (6 + len(labels))
        + "|\n"
    )
    lines = []
    for s in summary:
        n, planar = settings.n_targets, s["n_planar"]
        for part, count in (("all", n), ("planar", planar), ("3-D", n - planar)):
            ppo = "-" if s["ppo"] is None else _percent(s["ppo"][part])
            polished = " | ".join(_percent(s["polished"][label][part]) for label in labels)
            times = ("-", "-")
            if part == "all":
                ppo_t = "-" if s["ppo_seconds"] is None else f"{s['ppo_seconds'] / 60:.1f} min"
                times = (f"{s['designer_seconds'] / 60:.1f} min", ppo_t)
            lines.append(
                f"| {s['task']} | {part} ({count}) | {_percent(s['proposal'][part])} | "
                f"{polished} | {ppo} | {times[0]} | {times[1]} |"
            )
    atomic.write_text(path, head + "\n".join(lines) + "\n")
    print(path.read_text())


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a smoke run")
    parser.add_argument("--out", help="output folder")
    parser.add_argument("--tasks", nargs="+")
    parser.add_argument("--no-ppo", action="store_true", help="skip PPO")
    args = parser.parse_args(argv)
    settings = dataclasses.replace(QUICK) if args.quick else Settings()
    if args.out:
        settings.out = args.out
    if args.tasks:
        settings.tasks = args.tasks
    settings.ppo = settings.ppo and not args.no_ppo
    run(settings)


if __name__ == "__main__":
    main()
