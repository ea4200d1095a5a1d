"""How low a task's error can go: long runs of one agent, their best error at budget marks.

The paper's optima are unknown. Long runs from independent seeds that level off at the same
error (or find the same design) bound what an agent can reach at the paper's budget:

    python -m experiments.best_known --tasks table2 table3 --seeds 0 1 2 --budget 50000 \\
        --agent cmaes --out results/best_known.jsonl

Each finished run is appended to ``--out`` (JSONL: agent, task, seed, budget, best error, best
design vector, and the best error after each budget mark), so an interrupted run resumes.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import hmenv
from hmenv import agents

#: Solves after which the best error so far is reported.
MARKS = (500, 1000, 2000, 5000, 10000, 20000, 50000, 100000)


def best_at(history, marks) -> dict[int, float]:
    """{mark: best error after ``mark`` solves} for the marks within the run."""
    n, best = np.asarray(history.n_evaluations), np.asarray(history.best_error)
    out = {}
    for m in marks:
        i = np.searchsorted(n, m, side="right") - 1
        if i >= 0 and m <= n[-1]:
            out[m] = float(best[i])
    return out


def run(task_name: str, seed: int, budget: int, agent: str = "cmaes") -> dict:
    task = hmenv.tasks.make(task_name)
    t0 = time.perf_counter()
    result = agents.make(agent).run(task, budget=budget, seed=seed)
    return {
        "agent": agent,
        "task": task_name,
        "seed": seed,
        "budget": budget,
        "best_error": float(result.best_error),
        "best_x": [float(v) for v in result.best_x],
        "best_at": {
            str(m): e for m, e in best_at(result.history, sorted({*MARKS, budget})).items()
        },
        "seconds": time.perf_counter() - t0,
    }


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=["table2", "table3"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--budget", type=int, default=50000)
    parser.add_argument("--agent", default="cmaes", choices=agents.names())
    parser.add_argument("--out", type=Path, default=Path("results/best_known.jsonl"))
    args = parser.parse_args(argv)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    done = set()
    if args.out.exists():
        done = {_key(r) for r in map(json.loads, args.out.open())}
    for name in args.tasks:
        for seed in args.seeds:
            if (args.agent, name, seed, args.budget) in done:
                continue
            row = run(name, seed, args.budget, args.agent)
            with args.out.open("a") as f:
                f.write(json.dumps(row) + "\n")
            marks = ", ".join(f"{m}: {100 * e:.3f} %" for m, e in row["best_at"].items())
            print(
                f"{args.agent} {name} seed {seed}: {100 * row['best_error']:.3f} % ({marks})",
                flush=True,
            )
    rows = [r for r in map(json.loads, args.out.open()) if r["task"] in args.tasks]
    for name in args.tasks:
        mine = [r for r in rows if r["task"] == name]
        if not mine:
            continue
        best = min(mine, key=lambda r: r["best_error"])
        same = sum(np.allclose(r["best_x"], best["best_x"], atol=1e-3) for r in mine)
        print(
            f"{name}: best {100 * best['best_error']:.3f} % over {len(mine)} runs of "
            f"{', '.join(sorted({_key(r)[0] for r in mine}))} ({same} of them found that design, "
            f"by {_key(best)[0]})"
        )


def _key(row: dict) -> tuple:
    """(agent, task, seed, budget) of a row; rows written before ``agent`` was kept are CMA-ES."""
    return row.get("agent", "cmaes"), row["task"], row["seed"], row["budget"]


if __name__ == "__main__":
    main()
