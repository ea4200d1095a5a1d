"""Cost of an exact value-and-gradient against a forward solve, measured side by side.

    python -m experiments.bench_adjoint [--repeats 50]

For the Table 3 GA design (stable in 3-D; 20 elements, and refined to 640) on one core: a static
solve, and a solve plus the adjoint gradient of its Eq. 14 error (hmenv.adjoint). The goal is a
ratio of at most 1.5; the figures are the best of 15 batches of ``repeats`` calls, the two
alternating (bench_static.per_call).
"""

from __future__ import annotations

import argparse

import numba

import hmenv
from experiments.bench_static import per_call
from hmenv.objective import relative_error_gradient
from hmenv.paper import PUBLISHED_DESIGNS


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=50)
    args = parser.parse_args(argv)
    numba.set_num_threads(1)
    published = PUBLISHED_DESIGNS["table3-ga"]
    print("elements  symmetry  solve ms  value+grad ms  ratio")
    for n in (20, 640):
        beam = hmenv.paper.beam(n)
        design = published.design(n)
        target = hmenv.tasks.make("table3", n_elements=n, segments=10).targets
        for symmetry in ("planar", "auto"):

            def solve(beam=beam, design=design, symmetry=symmetry):
                return hmenv.simulate(beam, design, record_path=False, symmetry=symmetry)

            def value_and_grad(beam=beam, design=design, symmetry=symmetry, target=target):
                res = solve(beam, design, symmetry)
                dloss = relative_error_gradient(res.nodes, target)
                return hmenv.adjoint(beam, design, res, dloss)

            repeats = max(1, args.repeats * 20 // n)
            t_solve, t_grad = per_call((solve, repeats), (value_and_grad, repeats))
            print(
                f"{n:8d}  {symmetry:8s}  {1e3 * t_solve:8.3f}  {1e3 * t_grad:13.3f}  "
                f"{t_grad / t_solve:5.2f}"
            )


if __name__ == "__main__":
    main()
