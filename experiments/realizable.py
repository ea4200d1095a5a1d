"""Realizable physics, measured: planar against 3-D answers, and the explicit scheme beside them.

    python -m experiments.realizable [--designs 40] [--duration 8] [--element auto] [--cmaes]

1. The published Table 3 PSO design, the best design of a planar CMA-ES search on table3
   (``--cmaes``: 5000 solves, seed 0, ``symmetry="planar"``), and any design vectors given with
   ``--x FILE.npy``, under
   symmetry "planar", "auto" and "none", and the explicit scheme with a 1e-4 |B| out-of-plane
   field part (``--duration`` s per field step, ramp over the first half; ``--element`` its
   internal forces, see ``ExplicitOptions``): its error and its mean node distance from
   the static "auto" state (mirror images identified) and from the static "none" solve of the
   same imperfect field.
2. Random design vectors of table3 and swimmer-parabola: how many leave the plane, whether
   "auto" and "none" agree, and the explicit scheme's end state against the static one (mean
   node distance, the worst field step, mirror images identified) for those that leave it.
"""

from __future__ import annotations

import argparse

import numpy as np

import hmenv
from hmenv import agents
from hmenv.paper import PUBLISHED_DESIGNS
from hmenv.physics.explicit import ELEMENTS

#: y -> -y: the mirror image in the x-z plane of node positions (..., 3).
MIRROR = np.array([1.0, -1.0, 1.0])
#: Out-of-plane field part (fraction of |B|, along +y) of the explicit runs.
IMPERFECTION = 1e-4


def mean_distance(a, b, length):
    """Mean node distance (fraction of L) of a and b or b's mirror image in y."""
    return (
        min(np.linalg.norm(a - b, axis=-1).mean(), np.linalg.norm(a - b * MIRROR, axis=-1).mean())
        / length
    )


def worst_step(a, b, length):
    """The largest over field steps of :func:`mean_distance` of ``a``, ``b`` (k, n, 3)."""
    return max(mean_distance(a[k], b[k], length) for k in range(a.shape[0]))


def imperfect(design, fraction=IMPERFECTION):
    """``design`` with the explicit solver's ``imperfection`` added to its fields."""
    tilt = fraction * np.linalg.norm(design.fields, axis=1)
    fields = design.fields + tilt[:, None] * np.array([0.0, 1.0, 0.0])
    return hmenv.Design(design.magnetization, fields, design.shear_modulus)


def describe(task, design, duration, element):
    auto = None
    for symmetry in ("planar", "auto", "none"):
        sol = task.solve(design, symmetry=symmetry, record_path=False)
        res = sol.result
        auto = res if symmetry == "auto" else auto
        print(
            f"  {symmetry:6s} error {100 * sol.error:6.2f} %  left_plane {res.left_plane.tolist()}"
            f"  jumped {res.jumped.tolist()}  exit_load {np.round(res.exit_load, 3).tolist()}"
        )
    same = hmenv.simulate(task.structure, imperfect(design), symmetry="none", record_path=False)
    explicit = task.solve(
        design, solver="explicit", record_path=False,
        options=hmenv.physics.ExplicitOptions(
            imperfection=IMPERFECTION, duration=duration, element=element
        ),
    )  # fmt: skip
    nodes = explicit.result.nodes
    from_auto = 100 * worst_step(auto.nodes, nodes, task.length)
    from_same = 100 * worst_step(same.nodes, nodes, task.length)
    print(
        f"  explicit ({element}), imperfection {IMPERFECTION:g}: error "
        f"{100 * explicit.error:6.2f} %, mean node distance from auto {from_auto:.3f} % of L, "
        f"from none with the same imperfection {from_same:.3f} % of L"
    )


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--designs", type=int, default=40)
    parser.add_argument("--duration", type=float, default=8.0)
    parser.add_argument("--element", default="auto", choices=ELEMENTS)
    parser.add_argument("--cmaes", action="store_true", help="also a planar CMA-ES design")
    parser.add_argument("--x", nargs="*", default=[], help="table3 design vectors (.npy)")
    args = parser.parse_args(argv)
    table3 = hmenv.tasks.make("table3")
    print("Table 3 PSO, published:")
    describe(table3, PUBLISHED_DESIGNS["table3-pso"].design(), args.duration, args.element)
    if args.cmaes:
        run = agents.make("cmaes").run(
            hmenv.tasks.make("table3", symmetry="planar"), budget=5000, seed=0
        )
        print(f"CMA-ES on table3 in the plane (5000 solves, seed 0), {100 * run.best_error:.2f} %:")
        describe(table3, table3.space.decode(run.best_x), args.duration, args.element)
    for path in args.x:
        print(f"{path}:")
        describe(table3, table3.space.decode(np.load(path)), args.duration, args.element)
    for name in ("table3", "swimmer-parabola"):
        task = hmenv.tasks.make(name)
        x = np.random.default_rng(0).uniform(-1, 1, (args.designs, task.dimension))
        left = agree = 0
        distances = []
        for design in task.space.decode_batch(x):
            auto = hmenv.simulate(task.structure, design, record_path=False)
            if not auto.left_plane.any():
                continue
            left += 1
            full = hmenv.simulate(task.structure, design, symmetry="none", record_path=False)
            agree += worst_step(auto.nodes, full.nodes, task.length) < 1e-5
            explicit = hmenv.simulate(
                task.structure, design, solver="explicit", record_path=False,
                options=hmenv.physics.ExplicitOptions(
                    imperfection=IMPERFECTION, duration=args.duration, element=args.element
                ),
            )  # fmt: skip
            distances.append(worst_step(auto.nodes, explicit.nodes, task.length))
            print(f"  {name}: explicit against static {100 * distances[-1]:.4f} % of L", flush=True)
        d = np.array(distances)
        print(
            f"{name}: {left} of {args.designs} random designs leave the plane; auto = none on "
            f"{agree}; explicit ({args.element}) against static, mean node distance: median "
            f"{100 * np.median(d) if d.size else float('nan'):.3f} %, largest "
            f"{100 * d.max() if d.size else float('nan'):.3f} % of L, within 0.5 % on "
            f"{int((d < 5e-3).sum())}"
        )


if __name__ == "__main__":
    main()
