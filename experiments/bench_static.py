"""Speed of the static solver, measured in one run.

* solves per second on one core, Table 3 PSO design (20 elements, 30 mT along +x), in the
  paper's planar idealisation (in 3-D the design leaves the plane);
* the cost of the 3-D stability certificate: the default (symmetry="auto", every converged
  increment certified) against symmetry="planar" (end states only), side by side on the same
  random designs that are stable in 3-D, as a ratio;
* cost against the element count, 20 to 640 elements (the same design, refined);
* simulate_batch on all cores against the same batch solved on one thread.

    python -m experiments.bench_static [--repeats 200] [--batch 200]

Compilation is excluded (one warm-up call each). Figures depend on the machine and on what else
runs on it.
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

import hmenv
from experiments.cases import hybrid_design, table3_pso


def per_call(fn, repeats):
    """s per call of ``fn``: the best of five timed batches of ``repeats`` calls."""
    fn()
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(repeats):
            fn()
        best = min(best, (time.perf_counter() - t0) / repeats)
    return best


def _stays_planar(result):
    """True if the certified planar path never lost out-of-plane stability."""
    return bool(result.stable.all() and np.isnan(result.exit_load).all())


def random_hybrid_designs(n, seed=0, field=(0.03, 0.0, 0.0)):
    rng = np.random.default_rng(seed)
    return [
        hybrid_design(rng.choice([0, 38, 76, 114], 10), rng.uniform(0, 360, 10), [field])
        for _ in range(n)
    ]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--batch", type=int, default=200)
    args = parser.parse_args(argv)

    beam, design = table3_pso()
    numba.set_num_threads(1)
    planar = {"symmetry": "planar"}
    t = per_call(lambda: hmenv.simulate(beam, design, record_path=False, **planar), args.repeats)
    iters = int(hmenv.simulate(beam, design, **planar).iterations.sum())
    print(
        f"Table 3 PSO, 20 elements, one core: {1e3 * t:.3f} ms per solve, "
        f"{1 / t:,.0f} solves/s ({iters} Newton iterations)"
    )

    designs = random_hybrid_designs(args.batch)
    t_rand = per_call(
        lambda: [hmenv.simulate(beam, d, record_path=False, **planar) for d in designs], 1
    )
    print(
        f"{args.batch} random hybrid designs at 30 mT, one core: "
        f"{1e3 * t_rand / args.batch:.3f} ms per solve, {args.batch / t_rand:,.0f} solves/s"
    )

    print("\nelements  ms/solve  us/element")
    for n in (20, 40, 80, 160, 320, 640):
        b, d = table3_pso(n)
        tn = per_call(
            lambda b=b, d=d: hmenv.simulate(b, d, record_path=False, **planar),
            max(1, args.repeats * 20 // n // 4),
        )
        print(f"{n:8d}  {1e3 * tn:8.3f}  {1e6 * tn / n:10.2f}")

    stable = [d for d in designs if _stays_planar(hmenv.simulate(beam, d, record_path=False))]
    t_cert = per_call(lambda: [hmenv.simulate(beam, d, record_path=False) for d in stable], 1)
    t_plan = per_call(
        lambda: [hmenv.simulate(beam, d, record_path=False, **planar) for d in stable], 1
    )
    print(
        f"\n3-D stability certificate, {len(stable)} random designs stable in 3-D all along: "
        f"default "
        f"(auto) {1e3 * t_cert / len(stable):.3f} ms, planar {1e3 * t_plan / len(stable):.3f} "
        f"ms per solve: ratio {t_cert / t_plan:.2f}"
    )

    serial = per_call(lambda: hmenv.simulate_batch(beam, designs), 1)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    parallel = per_call(lambda: hmenv.simulate_batch(beam, designs), 1)
    print(
        f"\nsimulate_batch of {args.batch} designs: {1e3 * serial:.1f} ms on 1 thread, "
        f"{1e3 * parallel:.1f} ms on {numba.config.NUMBA_NUM_THREADS} threads: "
        f"{serial / parallel:.2f}x"
    )


if __name__ == "__main__":
    main()
