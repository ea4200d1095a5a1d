"""Realizable physics, measured: planar against 3-D answers, and the explicit scheme beside them.

    python -m experiments.realizable [--designs 40] [--duration 8]

1. The published Table 3 PSO design, and any design vectors given with ``--x FILE.npy``, under
   symmetry "planar", "auto" and "none", and the explicit scheme with a 1e-4 |B| out-of-plane
   field part (``--duration`` s per field step, ramp over the first half).
2. Random design vectors of table3 and swimmer-parabola: how many leave the plane, whether
   "auto" and "none" agree, and the explicit scheme's end state against the static one (mean node
   distance, mirror images identified) for those that leave it.
"""

from __future__ import annotations

import argparse

import numpy as np

import hmenv
from hmenv.paper import PUBLISHED_DESIGNS

MIRROR = np.array([1.0, -1.0, 1.0])


def mean_distance(a, b, length):
    """Mean node distance (fraction of L) of a and b or b's mirror image in y."""
    return (
        min(np.linalg.norm(a - b, axis=-1).mean(), np.linalg.norm(a - b * MIRROR, axis=-1).mean())
        / length
    )


def describe(task, design, duration):
    for symmetry in ("planar", "auto", "none"):
        sol = task.solve(design, symmetry=symmetry, record_path=False)
        res = sol.result
        print(
            f"  {symmetry:6s} error {100 * sol.error:6.2f} %  left_plane {res.left_plane.tolist()}"
            f"  jumped {res.jumped.tolist()}  exit_load {np.round(res.exit_load, 3).tolist()}"
        )
    explicit = task.solve(
        design, solver="explicit", symmetry="auto", imperfection=1e-4, duration=duration,
        record_path=False,
    )  # fmt: skip
    print(f"  explicit, imperfection 1e-4: error {100 * explicit.error:6.2f} %")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--designs", type=int, default=40)
    parser.add_argument("--duration", type=float, default=8.0)
    parser.add_argument("--x", nargs="*", default=[], help="table3 design vectors (.npy)")
    args = parser.parse_args(argv)
    table3 = hmenv.tasks.make("table3")
    print("Table 3 PSO, published:")
    describe(table3, PUBLISHED_DESIGNS["table3-pso"].design(), args.duration)
    for path in args.x:
        print(f"{path}:")
        describe(table3, table3.space.decode(np.load(path)), args.duration)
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
            agree += all(
                mean_distance(auto.nodes[k], full.nodes[k], task.length) < 1e-5
                for k in range(design.n_steps)
            )
            explicit = hmenv.simulate(
                task.structure, design, solver="explicit", imperfection=1e-4,
                duration=args.duration, record_path=False,
            )  # fmt: skip
            distances.append(
                max(
                    mean_distance(auto.nodes[k], explicit.nodes[k], task.length)
                    for k in range(design.n_steps)
                )  # fmt: skip
            )
        d = np.array(distances)
        print(
            f"{name}: {left} of {args.designs} random designs leave the plane; auto = none on "
            f"{agree}; explicit against static, mean node distance: median "
            f"{100 * np.median(d) if d.size else float('nan'):.2f} % of L, within 0.5 % on "
            f"{int((d < 5e-3).sum())}"
        )


if __name__ == "__main__":
    main()
