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
    polish_solves: int = 20
    ppo: bool = True
    out: str = "results/designer"


QUICK = Settings(train_solves=6_000, n_targets=10, out="results/designer-quick")


def _row_key(task: str, index: int, settings: Settings) -> dict:
    return {
        "agent": "designer",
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
    agent = agents.make("ppo")
    start = time.perf_counter()
    model, _ = agent.train(task, settings.train_solves, seed=0, target_pool=pool)
    seconds = time.perf_counter() - start
    model.save(path)
    atomic.write_text(path.with_suffix(".json"), json.dumps({"seconds": seconds}))
    return model, seconds


def _target_row(task, designer, ppo_model, target, index, settings) -> dict:
    one = task.with_targets(target)
    proposal = designer.propose(target[None])[0]
    proposal_error = float(one.evaluate(proposal[None])[0])
    polish = agents.make(settings.polish_agent, x0=tuple(proposal))
    polished = polish.run(one, budget=1 + settings.polish_solves, seed=index)
    row = {
        **_row_key(task.name, index, settings),
        "proposal_error": proposal_error,
        "polished_error": float(min(polished.best_error, proposal_error)),
        "polish_solves": int(polished.n_evaluations),
    }
    if ppo_model is not None:
        x = propose(ppo_model, task, target[None])
        row["ppo_error"] = float(one.evaluate(x)[0])
    return row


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
        ppo_model, ppo_seconds = None, None
        if settings.ppo:
            with np.load(folder / "pool.npz") as f:
                pool = f["targets"]
            ppo_model, ppo_seconds = _ppo(task, settings, pool, out / name / "ppo.zip")
        targets = amortized.held_out_targets(task, settings.n_targets)
        rows = []
        for i, target in enumerate(targets):
            key = record_key(_row_key(name, i, settings))
            if key not in store.records:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)
                    store.append(_target_row(task, designer, ppo_model, target, i, settings))
            rows.append(store.records[key])
        summary.append(
            {
                "task": name,
                "proposal": float(np.median([r["proposal_error"] for r in rows])),
                "polished": float(np.median([r["polished_error"] for r in rows])),
                "ppo": float(np.median([r["ppo_error"] for r in rows])) if settings.ppo else None,
                "designer_seconds": designer.meta["seconds"],
                "ppo_seconds": ppo_seconds,
            }
        )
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
