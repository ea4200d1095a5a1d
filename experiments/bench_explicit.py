"""Speed of the paper's explicit solver, and of the static solver beside it, on one design.

Prints the explicit solver's element-steps per second on the Table 3 PSO design at the paper's
settings (2 s, time step 1e-5 s: 200,000 time steps x 20 elements), the static solve time and
the static-to-explicit speed ratio, measured in the same run, both on one core. Each time is the
best of 15 timed batches (one explicit solve, or 200 static solves, per batch); compilation is
excluded (one warm-up solve each).

    python -m experiments.bench_explicit
"""

from __future__ import annotations

import argparse

import numba
import numpy as np

import hmenv
from experiments.bench_static import per_call
from experiments.cases import table3_pso
from hmenv.physics.explicit import solve_explicit


def main():
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    numba.set_num_threads(1)
    beam, design = table3_pso()
    res = solve_explicit(beam, design, record_path=False)
    t_explicit, t_static = per_call(
        (lambda: solve_explicit(beam, design, record_path=False), 1),
        (lambda: hmenv.simulate(beam, design, record_path=False), 200),
    )
    element_steps = beam.n_elements * int(res.iterations.sum())
    print(f"explicit: {t_explicit:.3f} s per solve at the paper's settings (2 s, dt 1e-5 s)")
    print(f"explicit: {element_steps / t_explicit / 1e6:.2f} M element-steps/s")
    print(f"explicit: converged {res.converged.tolist()}, residual {res.residual[0]:.2e}")

    static = hmenv.simulate(beam, design, solver="static")
    print(
        f"static: {t_static * 1e3:.3f} ms per solve (best of 15 batches of 200, alternating "
        "with the explicit ones), one core"
    )
    print(f"static-to-explicit speed ratio: {t_explicit / t_static:.0f}x")
    gap = np.linalg.norm(static.nodes - res.nodes, axis=-1).mean() / beam.length
    print(f"mean node distance static vs explicit: {gap:.2e} L")


if __name__ == "__main__":
    main()
