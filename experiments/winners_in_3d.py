"""Are a sweep's winners realizable? Each winner re-solved in full 3-D with an imperfection.

    python -m experiments.winners_in_3d results/bench/runs.jsonl [--imperfection 1e-8]

For every record of a sweep (``hmenv benchmark --out``) on a single-beam task, the best design
is solved as the task scores it (its own ``symmetry``, the realizable default ``auto``) and again
with ``symmetry="none"`` from the start, its fields given an out-of-plane part of
``imperfection`` |B| along +y. A realizable winner lands on the same state: the script prints
the largest node distance between the two, in units of L, per task, and every winner that
differs by more than ``--tolerance`` (or whose 3-D solve does not converge).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import hmenv
from hmenv import tasks


def imperfect(design: hmenv.Design, imperfection: float) -> hmenv.Design:
    """``design`` with an out-of-plane field part of ``imperfection`` |B| along +y per step."""
    fields = design.fields.copy()
    fields[:, 1] += imperfection * np.linalg.norm(design.fields, axis=1)
    return hmenv.Design(design.magnetization, fields, design.shear_modulus)


def distance_in_3d(task: tasks.Task, x: np.ndarray, imperfection: float) -> tuple[float, bool]:
    """(largest node distance / L, converged) between the task's answer for ``x`` and the 3-D
    solve of the imperfect design."""
    design = task.space.decode(x)
    scored = task.solve(design, record_path=False).result
    free = hmenv.simulate(task.structure, imperfect(design, imperfection), symmetry="none",
                          record_path=False)  # fmt: skip
    if not free.all_converged:
        return np.inf, False
    return float(np.linalg.norm(scored.nodes - free.nodes, axis=-1).max() / task.length), True


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", type=Path, help="a sweep's runs.jsonl")
    p.add_argument("--imperfection", type=float, default=1e-8)
    p.add_argument("--tolerance", type=float, default=1e-6, help="in units of L")
    args = p.parse_args(argv)
    worst: dict[str, float] = {}
    count: dict[str, int] = {}
    for line in args.runs.read_text().splitlines():
        record = json.loads(line)
        if record.get("suite"):
            continue  # planted instances are reported by hmenv report
        physics = {"symmetry": record["symmetry"]} if record.get("symmetry") else {}
        task = tasks.make(record["task"], **physics)
        dist, converged = distance_in_3d(task, np.asarray(record["best_x"]), args.imperfection)
        name = record["task"]
        worst[name] = max(worst.get(name, 0.0), dist)
        count[name] = count.get(name, 0) + 1
        if dist > args.tolerance:
            state = "differs" if converged else "3-D solve did not converge"
            print(f"{name} {record['agent']} seed {record['seed']}: {state}, {dist:.2e} L")
    for name, dist in worst.items():
        print(f"{name}: {count[name]} winners, largest distance {dist:.1e} L")


if __name__ == "__main__":
    main()
