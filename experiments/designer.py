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
   proposal (1 solve), the best error after ``polish_solves`` more solves of the gradient agent
   ``polish_agent`` warm-started from the proposal (``x0``), and the error of PPO's proposal.

Each target's row is appended to ``OUT/rows.jsonl`` as it finishes
(:class:`hmenv.benchmark.store.RunStore`), so a killed run resumes where it stopped.
``OUT/summary.md`` holds the table of medians, with the training wall times.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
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


@dataclass
class Settings:
    tasks: list[str] = field(default_factory=lambda: ["table3", "swimmer-parabola"])
    train_solves: int = 120_000
    n_targets: int = 200
    polish_agent: str = "lbfgs"
    #: In the task's own space: the set coordinates (|M| levels) held at the proposal's.
    polish_settings: dict = field(default_factory=lambda: {"relax": False})
    polish_solves: int = 20
    ppo: bool = True
    out: str = "results/designer"


QUICK = Settings(train_solves=6_000, n_targets=10, out="results/designer-quick")


def _row_key(task: str, index: int, settings: Settings, agent: str = "designer") -> dict:
    return {
        "agent": agent,
        "task": task,
        "seed": index,
        "budget": settings.polish_solves,
        "hyperparameters": {"train_solves": settings.train_solves},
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


def _designer_row(task, designer, target, index, settings) -> dict:
    one = task.with_targets(target)
    proposal = designer.propose(target[None])[0]
    proposal_error = float(one.evaluate(proposal[None])[0])
    polish = agents.make(settings.polish_agent, x0=tuple(proposal), **settings.polish_settings)
    polished = polish.run(one, budget=1 + settings.polish_solves, seed=index)
    return {
        **_row_key(task.name, index, settings),
        "proposal_error": proposal_error,
        "polished_error": float(min(polished.best_error, proposal_error)),
        "polish_solves": int(polished.n_evaluations),
    }


def _ppo_row(task, model, target, index, settings) -> dict:
    x = propose(model, task, target[None])
    error = float(task.with_targets(target).evaluate(x)[0])
    return {**_row_key(task.name, index, settings, "ppo"), "proposal_error": error}


def _rows(store: RunStore, make_row, name: str, n: int, settings: Settings, agent: str) -> list:
    """The rows of the n held-out targets, each solved once and stored as it finishes."""
    rows = []
    for i in range(n):
        key = record_key(_row_key(name, i, settings, agent))
        if key not in store.records:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                store.append(make_row(i))
        rows.append(store.records[key])
    return rows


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

        def designer_row(i, task=task, designer=designer, targets=targets):
            return _designer_row(task, designer, targets[i], i, settings)

        rows = _rows(store, designer_row, name, n, settings, "designer")
        result = {
            "task": name,
            "proposal": float(np.median([r["proposal_error"] for r in rows])),
            "polished": float(np.median([r["polished_error"] for r in rows])),
            "designer_seconds": designer.meta["seconds"],
            "ppo": None,
            "ppo_seconds": None,
        }
        print(result, flush=True)
        if settings.ppo:
            with np.load(folder / "pool.npz") as f:
                pool = f["targets"]
            model, result["ppo_seconds"] = _ppo(task, settings, pool, out / name / "ppo.zip")

            def ppo_row(i, task=task, model=model, targets=targets):
                return _ppo_row(task, model, targets[i], i, settings)

            ppo_rows = _rows(store, ppo_row, name, n, settings, "ppo")
            result["ppo"] = float(np.median([r["proposal_error"] for r in ppo_rows]))
        summary.append(result)
        print(summary[-1], flush=True)
    _write_summary(out / "summary.md", settings, summary)
    return summary


def _write_summary(path: Path, settings: Settings, summary: list[dict]) -> None:
    head = (
        f"Medians over {settings.n_targets} held-out planted targets; training "
        f"{settings.train_solves:,} solves per model.\n\n"
        f"| task | proposal alone (1 solve) | + {settings.polish_solves} solves of "
        f"{settings.polish_agent} | PPO, same family (proposal) | designer training | "
        "PPO training |\n|---|---|---|---|---|---|\n"
    )
    lines = []
    for s in summary:
        ppo = "-" if s["ppo"] is None else f"{100 * s['ppo']:.2f} %"
        ppo_t = "-" if s["ppo_seconds"] is None else f"{s['ppo_seconds'] / 60:.1f} min"
        lines.append(
            f"| {s['task']} | {100 * s['proposal']:.2f} % | {100 * s['polished']:.2f} % | "
            f"{ppo} | {s['designer_seconds'] / 60:.1f} min | {ppo_t} |"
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
