"""One forward solve: the paper's Table 3 PSO design (30 mT along +x) against its semicircle.

python -m experiments.forward_solve
"""

from __future__ import annotations

import time

import hmenv
from experiments.cases import table3_pso
from hmenv import paper


def main():
    beam, design = table3_pso()
    t0 = time.perf_counter()
    result = hmenv.simulate(beam, design)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    hmenv.simulate(beam, design)
    again = time.perf_counter() - t0
    task = hmenv.tasks.make("table3")
    error = float(hmenv.total_error(result.nodes, task.targets))
    tip = result.nodes[-1, -1] * 1e3
    print("Table 3 PSO design, 20 elements, B = 30 mT along +x (static solver)")
    print(
        f"  converged: {bool(result.all_converged)}, stable: {bool(result.stable.all())}, "
        f"Newton iterations: {int(result.iterations.sum())}, path frames: {result.path.n_frames}"
    )
    print(f"  tip at x = {tip[0]:.3f} mm, z = {tip[2]:.3f} mm")
    published = paper.PUBLISHED_DESIGNS["table3-pso"].published_error
    print(
        f"  shape error against the semicircle (Eq. 14): {100 * error:.3f} % "
        f"(published {100 * published:.2f} %)"
    )
    print(f"  solve time: {1e3 * again:.2f} ms (first call, with numba compilation: {first:.1f} s)")


if __name__ == "__main__":
    main()
