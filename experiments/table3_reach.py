"""How low can Table 3 go? The inverse agent's design, its planar polish, and a richer space.

    python -m experiments.table3_reach [--budget 500] [--iterations 300]

Prints, as error (%) of Table 3's target (realizable physics unless the row says planar):

1. the inverse agent's best design at ``--budget`` solves (``agents.make("inverse")``), with
   its magnetization and its angles from the field in the solved shape;
2. that design's angles polished by L-BFGS-B in the planar idealisation (levels held), and
   what the polished design scores in 3-D;
3. every element given its own magnetization, |M| anywhere in [0, 114] kA/m (40 continuous
   coordinates: a space that holds every Table 3 design), L-BFGS-B for ``--iterations`` from
   each field-aligned start (:func:`hmenv.agents.inverse.aligned_proposals`), planar and realizable.

These are local searches: a floor they find is not a bound.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

import hmenv
from hmenv import agents
from hmenv.agents.gradient import _local, _Oracle
from hmenv.agents.inverse import aligned_proposals
from hmenv.physics.gap import chord_rotations


def descend(task: hmenv.tasks.Task, x0: np.ndarray, held: np.ndarray, iterations: int):
    """(x, error): the best point of the gradient agents' L-BFGS-B run (no budget to speak of)
    from x0 (d,) with the coordinates ``held`` fixed; a jump or an unstable design ends it."""
    oracle = _Oracle(task, 10**9, None)
    return _local(oracle, task, x0, held, iterations, float(task.evaluate(x0[None])[0]))


def angles_from_field(task: hmenv.tasks.Task, x: np.ndarray) -> np.ndarray:
    """(n_el,) degrees: each element's magnetization from the field (+x) in the solved shape."""
    design = task.space.decode(x)
    nodes = hmenv.simulate(task.structure, design, record_path=False).nodes[-1]
    turned = -chord_rotations(np.diff(task.structure.nodes, axis=0), np.diff(nodes, axis=0))
    m = design.magnetization
    world = np.degrees(np.arctan2(m[:, 2], m[:, 0]) + turned)  # x towards +z
    return (world + 180.0) % 360.0 - 180.0


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=int, default=500)
    parser.add_argument("--iterations", type=int, default=300)
    args = parser.parse_args(argv)

    task = hmenv.tasks.make("table3")
    planar = dataclasses.replace(task, symmetry="planar")
    run = agents.make("inverse").run(task, budget=args.budget, seed=0)
    reached = run.history.n_evaluations[np.argmax(run.history.best_error <= run.best_error)]
    print(f"inverse agent, {args.budget} solves: {100 * run.best_error:.3f} % (at solve {reached})")
    magnitude = np.linalg.norm(run.best_design.magnetization, axis=1)
    print("  |M| (kA/m):", np.round(magnitude / 1e3).astype(int).tolist())
    angles = np.round(angles_from_field(task, run.best_x)).astype(int)
    print("  from the field (deg):", angles.tolist())

    held = np.asarray(task.space.levels) > 0
    x, error = descend(planar, run.best_x, held, args.iterations)
    print(f"its angles polished, planar: {100 * error:.3f} %; "
          f"the same design realizable: {100 * task.evaluate(x[None])[0]:.3f} %")  # fmt: skip

    per_element = hmenv.tasks.make("table3", segments=task.space.n_elements).relaxed()
    for symmetry in ("planar", "auto"):
        space = dataclasses.replace(per_element, symmetry=symmetry)
        starts = aligned_proposals(space, agents.make("inverse").offsets)
        free = np.zeros(space.dimension, bool)
        best = min(descend(space, x0, free, args.iterations)[1] for x0 in starts)
        print(f"per-element |M| in [0, 114] kA/m, {symmetry}, {len(starts)} field-aligned "
              f"starts x {args.iterations} iterations: {100 * best:.3f} %")  # fmt: skip


if __name__ == "__main__":
    main()
