"""Speed of the paper's explicit solver, and of the static solver beside it, on one design.

Prints the explicit solver's element-steps per second on the Table 3 PSO design at the paper's
settings (2 s, time step 1e-5 s: 200,000 time steps x 20 elements), the static solve time and
the static-to-explicit speed ratio, measured in the same run, both on one core. Each time is the
best of 15 timed batches (one explicit solve, or 200 static solves, per batch); compilation is
excluded (one warm-up solve each).

With ``--base DIR`` (another checkout, e.g. ``git worktree add ../base main``) it instead times
the same kernels in both checkouts, alternating: the explicit solver with the paper's element
and with the rod model's (``element="rod"``, the 3-D element gradient), each 0.2 s of simulated
time, and the static solver in 3-D (``symmetry="none"``, the 3-D element Hessian). One live
process per checkout takes turns at short bursts, the order swapped every round, so both see
the same swings of a shared host; it prints the best burst of each and the ratio.

    python -m experiments.bench_explicit [--base DIR [--rounds 30]]
"""

from __future__ import annotations

import argparse

import numba
import numpy as np

import hmenv
from experiments.bench_static import burst_workers, per_call
from experiments.cases import table3_pso
from hmenv.physics.explicit import solve_explicit

#: What each checkout's worker times, one burst per line read ("job repeats"); it answers with
#: the time per call (s). It runs on the code of either checkout: the options object is passed
#: positionally, which both the old and the new solve_explicit take, with imperfection 0 (the
#: paper's planar run in both, not this design's default 3-D run).
_BURST_WORKER = """
import sys, time
import numba
import hmenv
from experiments.cases import table3_pso
from hmenv.physics.explicit import ExplicitOptions, solve_explicit
numba.set_num_threads(1)
beam, design = table3_pso()
paper = ExplicitOptions(duration=0.2, imperfection=0.0)
rod = ExplicitOptions(duration=0.2, element="rod", imperfection=0.0)
jobs = {
    "paper": lambda: solve_explicit(beam, design, paper, record_path=False),
    "rod": lambda: solve_explicit(beam, design, rod, record_path=False),
    "static-3d": lambda: hmenv.simulate(beam, design, symmetry="none", record_path=False),
}
warm = set()
for line in sys.stdin:
    name, repeats = line.split()
    if name not in warm:
        jobs[name]()
        warm.add(name)
    t0 = time.perf_counter()
    for _ in range(int(repeats)):
        jobs[name]()
    print((time.perf_counter() - t0) / int(repeats), flush=True)
"""
#: (job, calls per burst, what it measures).
_BURSTS = (
    ("paper", 2, "explicit, paper's element, 0.2 s (20,000 time steps x 20 elements)"),
    ("rod", 1, "explicit, rod model's element, 0.2 s (20,000 time steps x 20 elements)"),
    ("static-3d", 20, "static, Table 3 PSO in 3-D (symmetry='none')"),
)


def alternate_bursts(base, rounds):
    """The :data:`_BURSTS` in ``base`` and in this checkout, taking turns (order swapped every
    round); prints the best of ``rounds`` bursts of each and the ratio before / after."""
    workers = burst_workers(base, _BURST_WORKER)
    best = {(label, job): np.inf for label in workers for job, _, _ in _BURSTS}
    try:
        for r in range(rounds):
            for job, repeats, _ in _BURSTS:
                for label in ("before", "after") if r % 2 == 0 else ("after", "before"):
                    worker = workers[label]
                    worker.stdin.write(f"{job} {repeats}\n")
                    worker.stdin.flush()
                    best[label, job] = min(best[label, job], float(worker.stdout.readline()))
    finally:
        for worker in workers.values():
            worker.stdin.close()
            worker.wait()
    for job, _, what in _BURSTS:
        b, a = best["before", job], best["after", job]
        print(
            f"{what}, best of {rounds} bursts: before {1e3 * b:.3f} ms, after {1e3 * a:.3f} ms "
            f"per solve ({b / a:.3f}x)"
        )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", metavar="DIR", help="time against the checkout DIR")
    parser.add_argument("--rounds", type=int, default=30, help="with --base: bursts per job")
    args = parser.parse_args()
    if args.base:
        alternate_bursts(args.base, args.rounds)
        return
    numba.set_num_threads(1)
    beam, design = table3_pso()
    planar = {"record_path": False, "symmetry": "planar"}  # the paper's scheme, in the plane
    res = solve_explicit(beam, design, **planar)
    t_explicit, t_static = per_call(
        (lambda: solve_explicit(beam, design, **planar), 1),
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
