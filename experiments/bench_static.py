"""Speed of the static solver, every figure measured in one run, side by side.

* Table 3 PSO design (20 elements, 30 mT along +x), one core, in the paper's planar idealisation
  (in 3-D the design leaves the plane), the front door against the kernel
  (:func:`front_door_figures`): the kernel's own time per solve (``simulate_batch`` of 400
  copies on one thread), the kernel called alone once per solve (its arguments made once),
  ``hmenv.prepare(...).solve`` and ``hmenv.simulate`` per call, their ratios to the kernel's
  time, and the ratio of the paper's explicit scheme (``solver="explicit"``) to the static
  solve, both through ``hmenv.simulate`` as a user calls them; Newton iterations and time per
  iteration (``--front-door``: these alone; with ``--base DIR``, both checkouts' in fresh
  processes, alternating for ``--rounds``, :func:`compare_front_door`);
* random hybrid designs at 30 mT: the same, against the explicit solver's time per solve (which
  does not depend on the design: a fixed number of time steps);
* cost against the element count, 20 to 640 elements (the same design, refined);
* the cost of the 3-D stability certificate: the default (symmetry="auto", every converged
  increment certified) against symmetry="planar" (end states only), on the same random designs
  that are stable in 3-D, as a ratio;
* simulate_batch on all cores against the same batch on one thread, beside the most that the
  batch's spread of costs allows its two loops (planar solves, then the 3-D continuations,
  :func:`batch_schedule_bound`) and what the host's cores give on a balanced loop in the same
  batches; then the same designs ordered most expensive first;
* with ``--reference FILE``: equilibria of random designs of every task against a file that
  ``--save-reference FILE`` wrote with another version of the code (largest node distance, L,
  over the designs whose equilibrium is continuous at the scale of rounding; the others are
  counted apart, :func:`rounding_sensitivity`);
* with ``--base DIR`` (another checkout, e.g. ``git worktree add ../base main``): the front
  door's figures above (this script's :func:`front_door_figures` run on that checkout's
  hmenv), the Table 3 PSO and random hybrid planar solves above, a 5000-solve CMA-ES search on
  table3, and the solves of given designs (``--designs FILE``, an .npz with X, e.g. the best
  designs of a long search, which ``--save-sa-designs FILE`` writes), timed in both
  checkouts, alternating; with
  ``--bursts`` instead, planar solves at 20, 80 and 640 elements in two live processes taking
  turns at short bursts (:func:`alternate_bursts`, for changes of a few per cent);
* with ``--three-d`` alone: what leaving the plane costs (:func:`three_d_figures`): on table3
  and swimmer-parabola, the random designs that leave the plane (or leave it and come back)
  solved by default against in
  the plane, and a 5000-solve CMA-ES search with the default physics against in the plane.

    python -m experiments.bench_static [--repeats 200] [--batch 200] [--copies 400]
        [--save-reference FILE | --reference FILE]
        [--base DIR [--designs FILE] [--only-base | --bursts]] [--front-door [--rounds 3]]
    python -m experiments.bench_static --three-d
    python -m experiments.bench_static --save-sa-designs FILE [--sa-budget 50000]

Compilation is excluded (one warm-up call each). Absolute times depend on the machine and on
what else runs on it; ratios measured side by side in one run are robust to that.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import subprocess
import sys
import time

import numba
import numpy as np

import hmenv
from experiments.cases import hybrid_design, table3_pso
from hmenv.design import DesignBatch

#: Random designs per task in a reference file (17 tasks: 1003 solves).
REFERENCE_PER_TASK = 59


#: Timed batches per figure; the best is kept (a shared host's load swings between batches).
BATCHES = 15
#: The same for the figures on all cores, whose ceiling (the host's) swings more.
BATCH_FIGURE_BATCHES = 40


def per_call(*jobs, batches=BATCHES):
    """[s per call] of each ``(fn, repeats)`` in ``jobs``: the best of ``batches`` timed
    batches of ``repeats`` calls. The jobs' batches alternate, so that a swing of the host's
    load hits every job of a ratio alike."""
    for fn, _ in jobs:
        fn()
    best = [np.inf] * len(jobs)
    for _ in range(batches):
        for k, (fn, repeats) in enumerate(jobs):
            t0 = time.perf_counter()
            for _ in range(repeats):
                fn()
            best[k] = min(best[k], (time.perf_counter() - t0) / repeats)
    return best


def schedule_bound(costs, n_threads):
    """The speed-up over one thread that ``n_threads`` can reach on jobs of these ``costs`` in
    order, each free thread taking the next job."""
    costs = np.asarray(costs, float)
    busy = [0.0] * n_threads
    for cost in costs:
        busy[int(np.argmin(busy))] += cost
    return float(costs.sum() / max(busy))


def batch_schedule_bound(costs, planar_costs, exit_loads, n_threads):
    """:func:`schedule_bound` of simulate_batch's two loops: every design's planar solve
    (``planar_costs``) in order, then the 3-D continuations (``costs - planar_costs``) of the
    designs that left the plane (``exit_loads`` finite), the earliest exit first."""
    costs, planar_costs = np.asarray(costs, float), np.asarray(planar_costs, float)
    left = np.flatnonzero(np.isfinite(exit_loads))
    order = left[np.argsort(np.asarray(exit_loads)[left], kind="stable")]
    in_3d = (costs - planar_costs)[order]
    planar_time = (costs.sum() - in_3d.sum()) / schedule_bound(planar_costs, n_threads)
    time_3d = in_3d.sum() / schedule_bound(in_3d, n_threads) if len(in_3d) else 0.0
    return float(costs.sum() / (planar_time + time_3d))


@numba.njit(parallel=True, cache=True)
def _balanced_load(n, out):
    """n equal pieces of arithmetic in parallel, about 0.1 s in all on one core: how far the
    host's cores scale at the moment, the ceiling of any batch figure measured beside it."""
    for i in numba.prange(n):
        s = 0.0
        for k in range(250_000):
            s += math.sin(k * 1e-3 + i)
        out[i] = s


def _stays_planar(result):
    """True if the certified planar path never lost out-of-plane stability."""
    return bool(result.stable.all() and np.isnan(result.exit_load).all())


def random_hybrid_designs(n, seed=0, field=(0.03, 0.0, 0.0)):
    rng = np.random.default_rng(seed)
    return [
        hybrid_design(rng.choice([0, 38, 76, 114], 10), rng.uniform(0, 360, 10), [field])
        for _ in range(n)
    ]


#: Node distance (fraction of L) under which two equilibria count as the same.
SAME_EQUILIBRIUM = 1e-10
#: Relative changes of a design's magnetization, of the order of rounding, that probe whether
#: its equilibrium depends continuously on the input at all (a snap can flip in a window of
#: them only, so there are several).
ROUNDING_PROBE = (2e-14, -2e-14, 5e-14, -5e-14, 1e-13, -1e-13, 1e-12, -1e-12)


def _solve(task, u, scale=1.0):
    """The static solve (default physics, no path) of design vector u (d,) on ``task``, its
    magnetization times ``scale``."""
    design = task.space.decode(u)
    if scale != 1.0:
        design = dataclasses.replace(design, magnetization=design.magnetization * scale)
    return hmenv.simulate(task.structure, design, record_path=False)


def rounding_sensitivity(task, u, nodes):
    """Largest node distance (fraction of L) between ``nodes``, the equilibrium of u, and those
    of u with its magnetization changed by each of :data:`ROUNDING_PROBE`.

    Above :data:`SAME_EQUILIBRIUM`, the equilibrium does not depend continuously on the design
    at the scale of rounding (a robot's arms snapping together, where rounding picks which way
    each goes): no change of the arithmetic can keep it, so a speed change is judged on the
    other designs.
    """
    return max(
        np.linalg.norm(_solve(task, u, 1.0 + e).nodes - nodes, axis=-1).max() / task.length
        for e in ROUNDING_PROBE
    )


def reference_solves(per_task=REFERENCE_PER_TASK, seed=16):
    """{key: array} of random designs of every task and their equilibria (default physics).

    Keys ``"<task>|X"`` (per_task, d), ``"<task>|nodes"`` (per_task, n_steps, n_nodes, 3) m,
    ``"<task>|iterations"`` (per_task, n_steps), ``"<task>|rounding"`` (per_task,) each
    design's :func:`rounding_sensitivity` under this code (fraction of L) and
    ``"<task>|length"`` (m).
    """
    rng = np.random.default_rng(seed)
    out = {}
    for name in hmenv.tasks.names():
        task = hmenv.tasks.make(name)
        x = rng.uniform(-1, 1, (per_task, task.dimension))
        results = [_solve(task, u) for u in x]
        out[f"{name}|X"] = x
        out[f"{name}|nodes"] = np.stack([r.nodes for r in results])
        out[f"{name}|iterations"] = np.stack([r.iterations for r in results])
        out[f"{name}|rounding"] = np.array(
            [rounding_sensitivity(task, u, r.nodes) for u, r in zip(x, results, strict=True)]
        )
        out[f"{name}|length"] = np.array(task.length)
    return out


def compare_to_reference(path):
    """Re-solve the designs of a :func:`reference_solves` file; print per task the largest node
    distance (fraction of L) over the designs whose equilibrium is continuous at the scale of
    rounding under both codes, and how many moved but are not (:func:`rounding_sensitivity`,
    under this code and as the file records it under the reference's); then the worst."""
    ref = np.load(path)
    worst, count, n_sensitive = 0.0, 0, 0
    for name in sorted({k.split("|")[0] for k in ref.files}):
        task = hmenv.tasks.make(name)
        designs = ref[f"{name}|X"]
        nodes = np.stack([_solve(task, u).nodes for u in designs])
        gaps = np.linalg.norm(nodes - ref[f"{name}|nodes"], axis=-1).max(axis=(1, 2))
        gaps /= ref[f"{name}|length"]
        # Rounding decides an equilibrium under the reference's code or under this one (a
        # change can move a design from one side of such a window to the other).
        before = ref[f"{name}|rounding"] if f"{name}|rounding" in ref.files else 0.0 * gaps
        sensitive = [
            i
            for i in np.flatnonzero(gaps > SAME_EQUILIBRIUM)
            if max(before[i], rounding_sensitivity(task, designs[i], nodes[i])) > SAME_EQUILIBRIUM
        ]
        kept = np.delete(gaps, sensitive)
        gap = float(kept.max(initial=0.0))
        worst, count, n_sensitive = max(worst, gap), count + len(kept), n_sensitive + len(sensitive)
        note = (
            f"; {len(sensitive)} moved (up to {gaps[sensitive].max():.2f} L), but under one "
            f"code or the other they move as much when M changes by 1e-12 or less"
            if sensitive
            else ""
        )
        print(f"  {name:26s} largest node distance {gap:.1e} L{note}")
    print(
        f"equilibria against {path}: largest node distance {worst:.1e} L over {count} solves "
        f"continuous at the scale of rounding; {n_sensitive} more are not"
    )


def kernel_call(beam, design):
    """A function that runs :func:`hmenv.physics.newton.solve_queue` on the planar solve of
    ``design`` (no path, the options' defaults) with every argument but its counter made once:
    the kernel called alone, its dispatch and the unboxing of its arguments included, and
    none of the Python around it (the internals it reads are those of every release since the
    kernel took plain tuples)."""
    from hmenv.physics import newton, static
    from hmenv.physics.prepare import prepared_model

    model, props = prepared_model(beam, True)
    first = static._first_model(beam, True, model)
    x0, r0, b0 = static._start(beam)
    loads = tuple(a[None] for a in (props, design.magnetization, design.fields, x0, r0, b0))
    head = (
        tuple(first), tuple(model), tuple(model), loads, tuple(static._DEFAULT_KERNEL_OPTIONS),
        newton.CERTIFY, tuple(static._outputs((1,), design.n_steps, beam.n_nodes)),
        tuple(static._no_path(beam.n_nodes)), np.arange(1), False,
    )  # fmt: skip
    return lambda: newton.solve_queue(*head, np.zeros(1, np.int64))


def front_door_figures(repeats=200, copies=400, batches=BATCHES):
    """{figure: s per solve} of Table 3 PSO in the plane on one core, batches alternating
    (:func:`per_call`): ``kernel`` (``simulate_batch`` of ``copies`` copies, per solve),
    ``call`` (:func:`kernel_call`), ``prepared`` (``hmenv.prepare(...).solve``; absent where
    the checkout has no ``hmenv.prepare``), ``simulate`` (``hmenv.simulate``, no path),
    ``evaluate`` (``Task.evaluate`` of the design alone, on table3 in the plane) and
    ``explicit`` (``hmenv.simulate(..., solver="explicit", symmetry="planar")``, no path);
    ``iterations``, the Newton iterations of the solve. Only public names and
    :func:`kernel_call`'s internals: it runs on another checkout's hmenv too (``--base``)."""
    numba.set_num_threads(1)
    beam, design = table3_pso()
    batch = DesignBatch.of([design] * copies)
    jobs = {
        "kernel": (lambda: hmenv.simulate_batch(beam, batch, symmetry="planar"), 1),
        "call": (kernel_call(beam, design), repeats),
    }
    if hasattr(hmenv, "prepare"):
        prepared = hmenv.prepare(beam, symmetry="planar")
        jobs["prepared"] = (lambda: prepared.solve(design, record_path=False), repeats)
    jobs["simulate"] = (
        lambda: hmenv.simulate(beam, design, record_path=False, symmetry="planar"),
        repeats,
    )
    # A search agent's call for one design (SA, a line search): the task decodes, checks,
    # solves and scores it.
    task = dataclasses.replace(hmenv.tasks.make("table3"), symmetry="planar")
    x = task.space.encode(design)[None]
    jobs["evaluate"] = (lambda: task.evaluate(x), repeats)
    jobs["explicit"] = (
        lambda: hmenv.simulate(
            beam, design, solver="explicit", record_path=False, symmetry="planar"
        ),
        1,
    )
    times = dict(zip(jobs, per_call(*jobs.values(), batches=batches), strict=True))
    times["kernel"] /= copies
    result = hmenv.simulate(beam, design, record_path=False, symmetry="planar")
    times["iterations"] = float(result.iterations.sum())
    return times


def front_door_line(times):
    """One line of :func:`front_door_figures`'s figures: µs per solve and ratios."""
    kernel = times["kernel"]
    parts = [f"kernel {1e6 * kernel:.1f} us (simulate_batch of copies, per solve)"]
    for key, label in (("call", "kernel alone"), ("prepared", "prepared.solve"),
                       ("simulate", "hmenv.simulate"),
                       ("evaluate", "Task.evaluate of one design")):  # fmt: skip
        if key in times:
            parts.append(f"{label} {1e6 * times[key]:.1f} us ({times[key] / kernel:.2f}x)")
    return (
        ", ".join(parts) + f"; explicit {times['explicit']:.3f} s through hmenv.simulate: "
        f"{times['explicit'] / times['simulate']:,.0f}x hmenv.simulate"
    )


_FRONT_JOB = """
import importlib.util, json, sys
spec = importlib.util.spec_from_file_location("bench_here", sys.argv[1])
bench = importlib.util.module_from_spec(spec)
spec.loader.exec_module(bench)  # this checkout's script on the hmenv of PYTHONPATH
print(json.dumps(bench.front_door_figures(int(sys.argv[2]), int(sys.argv[3]))))
"""


def compare_front_door(base, rounds=3, repeats=200, copies=400):
    """:func:`front_door_figures` in ``base`` and in this checkout, each in a fresh process,
    alternating for ``rounds``; prints each run's figures, and the median over the runs of
    each ratio to the kernel's time measured in the same run (a shared host's speed swings
    between runs, not between the alternating batches of one)."""
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    runs = {"before": [], "after": []}
    for _ in range(rounds):
        for label, checkout in (("before", base), ("after", here)):
            env = dict(os.environ, PYTHONPATH=checkout, NUMBA_NUM_THREADS="1")
            done = subprocess.run(
                [sys.executable, "-c", _FRONT_JOB, os.path.abspath(__file__), str(repeats),
                 str(copies)],
                cwd=checkout, env=env, capture_output=True, text=True, check=True,
            )  # fmt: skip
            runs[label].append(json.loads(done.stdout.strip().splitlines()[-1]))
    for label, times in runs.items():
        checkout = base if label == "before" else here
        print(f"front door, Table 3 PSO planar, one core, {label} ({checkout}):")
        for t in times:
            print(f"  {front_door_line(t)}")
        ratios = []
        for key in ("call", "prepared", "simulate", "evaluate"):
            if key in times[0]:
                median = np.median([t[key] / t["kernel"] for t in times])
                ratios.append(f"{key} {median:.2f}x")
        explicit = np.median([t["explicit"] / t["simulate"] for t in times])
        print(
            f"  median of {rounds} runs: {', '.join(ratios)} the kernel; explicit {explicit:,.0f}x"
        )


_BASE_JOB = """
import json, sys, time
import numpy as np
import hmenv
from hmenv import agents
kind, arg = sys.argv[1], sys.argv[2]
task = hmenv.tasks.make("table3")
if kind == "cmaes":
    t0 = time.perf_counter()
    best = agents.make("cmaes").run(task, budget=5000, seed=0).best_error
    print(json.dumps({"wall": time.perf_counter() - t0, "best": best}))
else:
    if kind == "designs":
        structure, keywords = task.structure, {}
        designs = [task.space.decode(u) for u in np.load(arg)["X"]]
    else:  # "pso", "hybrid": this script's planar figures
        from experiments.bench_static import random_hybrid_designs
        from experiments.cases import table3_pso
        structure, design = table3_pso()
        designs = [design] if kind == "pso" else random_hybrid_designs(200)
        keywords = {"symmetry": "planar"}
    solve = lambda d: hmenv.simulate(structure, d, record_path=False, **keywords)
    iters = [int(solve(d).iterations.sum()) for d in designs]
    batch = designs * max(1, 200 // len(designs))
    t, stop = np.inf, time.perf_counter() + 10.0  # batches for 10 s at least (a shared host)
    while time.perf_counter() < stop or t == np.inf:
        t0 = time.perf_counter()
        for d in batch:
            solve(d)
        t = min(t, (time.perf_counter() - t0) / len(batch))
    print(json.dumps({"per_solve": t, "iterations": float(np.mean(iters))}))
"""

#: What each --base job times, as compare_checkouts prints it.
_JOB_LABELS = {
    "pso": "Table 3 PSO, planar",
    "hybrid": "200 random hybrid designs, planar",
}


def _job(checkout, kind, arg=""):
    """Run one :data:`_BASE_JOB` with the code of ``checkout``; its JSON answer."""
    env = dict(os.environ, PYTHONPATH=checkout, NUMBA_NUM_THREADS="1")
    done = subprocess.run(
        [sys.executable, "-c", _BASE_JOB, kind, arg],
        cwd=checkout,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def compare_checkouts(base, designs, rounds=2, cmaes=True, planar=True):
    """The planar figures above (if ``planar``), CMA-ES 5000 solves on table3 (if ``cmaes``)
    and the solves of ``designs`` (an .npz with X, or None), in ``base`` and in this checkout,
    alternating for ``rounds`` (twice that for the short planar jobs); prints the best of
    each."""
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    jobs = [("pso", ""), ("hybrid", "")] if planar else []
    jobs += [("cmaes", "")] if cmaes else []
    jobs += [("designs", os.path.abspath(designs))] if designs else []
    for kind, arg in jobs:
        best = {}
        for _ in range(2 * rounds if kind in _JOB_LABELS else rounds):
            for label, checkout in (("before", base), ("after", here)):
                r = _job(checkout, kind, arg)
                key = "wall" if kind == "cmaes" else "per_solve"
                if label not in best or r[key] < best[label][key]:
                    best[label] = r
        b, a = best["before"], best["after"]
        if kind == "cmaes":
            print(
                f"CMA-ES, 5000 solves on table3, one core: before {b['wall']:.2f} s, after "
                f"{a['wall']:.2f} s ({b['wall'] / a['wall']:.2f}x); best error "
                f"{b['best']:.5f} / {a['best']:.5f}"
            )
        else:
            what = _JOB_LABELS.get(kind, f"designs of {designs}")
            print(
                f"{what}: before {1e3 * b['per_solve']:.3f} ms per solve, "
                f"after {1e3 * a['per_solve']:.3f} ms ({b['per_solve'] / a['per_solve']:.2f}x); "
                f"Newton iterations {b['iterations']:.1f} / {a['iterations']:.1f}"
            )


_BURST_WORKER = """
import sys, time
import hmenv
from experiments.cases import table3_pso
cases = {}
for line in sys.stdin:
    n, repeats = map(int, line.split())
    if n not in cases:
        cases[n] = table3_pso(n)
        hmenv.simulate(*cases[n], record_path=False, symmetry="planar")
    beam, design = cases[n]
    t0 = time.perf_counter()
    for _ in range(repeats):
        hmenv.simulate(beam, design, record_path=False, symmetry="planar")
    print((time.perf_counter() - t0) / repeats, flush=True)
"""


def burst_workers(base, worker):
    """One single-threaded process of the Python code ``worker`` in ``base`` ("before") and
    one in this checkout ("after"), each reading jobs from its stdin, kept alive."""
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    workers = {}
    for label, checkout in (("before", base), ("after", here)):
        env = dict(os.environ, PYTHONPATH=checkout, NUMBA_NUM_THREADS="1")
        workers[label] = subprocess.Popen(
            [sys.executable, "-c", worker], cwd=checkout, env=env, text=True,
            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
        )  # fmt: skip
    return workers


def alternate_bursts(base, sizes=(20, 80, 640), rounds=80):
    """Table 3 PSO planar solves at ``sizes`` elements in ``base`` and in this checkout: one
    process each, kept alive, taking turns at short bursts (about 2,000 element-solves each,
    the order swapped every round), so both see the same swings of a shared host; prints
    the best burst of each and the ratio."""
    workers = burst_workers(base, _BURST_WORKER)
    best = {(label, n): np.inf for label in workers for n in sizes}
    try:
        for r in range(rounds):
            for n in sizes:
                order = ("before", "after") if r % 2 == 0 else ("after", "before")
                for label in order:
                    worker = workers[label]
                    worker.stdin.write(f"{n} {max(1, 2000 // n)}\n")
                    worker.stdin.flush()
                    t = float(worker.stdout.readline())
                    best[label, n] = min(best[label, n], t)
    finally:
        for worker in workers.values():
            worker.stdin.close()
            worker.wait()
    for n in sizes:
        b, a = best["before", n], best["after", n]
        print(
            f"Table 3 PSO planar, {n} elements, best of {rounds} bursts: before {1e3 * b:.4f} "
            f"ms, after {1e3 * a:.4f} ms ({b / a:.3f}x)"
        )


#: The tasks, random designs per task and their seed of :func:`three_d_figures`.
THREE_D_TASKS, THREE_D_DESIGNS, THREE_D_SEED = ("table3", "swimmer-parabola"), 120, 0


def three_d_figures(names=THREE_D_TASKS, n=THREE_D_DESIGNS, budget=5000):
    """What leaving the plane costs, per task: of ``n`` random designs (uniform in the design
    space, seed THREE_D_SEED), those that leave it (a step ends out of it) and those that
    leave it and meet it again (a finite exit load, every step ending on it), each design's
    default solve against its solve in the plane (``symmetry="planar"``) on one core, their
    mean ratio and Newton iterations; then a ``budget``-solve CMA-ES search (seed 0) with the
    default physics against the same search in the plane."""
    from hmenv import agents

    numba.set_num_threads(1)
    for name in names:
        task = hmenv.tasks.make(name)
        x = np.random.default_rng(THREE_D_SEED).uniform(-1, 1, (n, task.dimension))
        auto = hmenv.prepare(task.structure)
        planar = hmenv.prepare(task.structure, symmetry="planar")
        ratios, iterations = {"leave": [], "return": []}, {"leave": [], "return": []}
        for design in task.space.decode_batch(x):
            result = auto.solve(design, record_path=False)
            if result.left_plane.any():
                kind = "leave"
            elif np.isfinite(result.exit_load).any():  # left it, and met it again
                kind = "return"
            else:
                continue
            t_auto, t_planar = per_call(
                (lambda d=design, m=auto: m.solve(d, record_path=False), 1),
                (lambda d=design, m=planar: m.solve(d, record_path=False), 1),
                batches=5,
            )
            ratios[kind].append(t_auto / t_planar)
            iterations[kind].append(
                (result.iterations.sum(), planar.solve(design, record_path=False).iterations.sum())
            )
        for kind, text in (("leave", "leave the plane"),
                           ("return", "leave it and end on it again")):  # fmt: skip
            if not ratios[kind]:
                print(f"{name}: none of {n} random designs {text}")
                continue
            its, got = np.mean(iterations[kind], axis=0), ratios[kind]
            print(
                f"{name}: {len(got)} of {n} random designs {text}; default against planar "
                f"solve, one core: mean {np.mean(got):.1f}x (median {np.median(got):.1f}x, "
                f"{min(got):.1f}-{max(got):.1f}x), {its[0]:.0f} against {its[1]:.0f} Newton "
                "iterations"
            )
        seconds = {}
        for symmetry in ("auto", "planar"):
            searched = hmenv.tasks.make(name, symmetry=symmetry)
            t0 = time.perf_counter()
            run = agents.make("cmaes").run(searched, budget=budget, seed=0)
            seconds[symmetry] = (time.perf_counter() - t0, run.best_error)
        (t_auto, e_auto), (t_planar, e_planar) = seconds["auto"], seconds["planar"]
        print(
            f"  CMA-ES, {budget} solves, seed 0: default {t_auto:.2f} s (best "
            f"{100 * e_auto:.3f} %), planar {t_planar:.2f} s ({100 * e_planar:.3f} %): "
            f"{t_auto / t_planar:.2f}x"
        )


def save_search_designs(path, agent="sa", budget=50_000, keep=50, seed=0):
    """Run ``agent`` on table3 for ``budget`` solves and save the ``keep`` best distinct
    designs it evaluated to ``path`` (an .npz with X (keep, d) and their errors), the designs
    a long search spends its late phase on (for ``--designs``)."""
    from hmenv import agents

    seen = {}

    def collect(_generation, x, errors, _search):
        for u, err in zip(np.atleast_2d(x), np.atleast_1d(errors), strict=True):
            if np.isfinite(err):
                seen.setdefault(u.tobytes(), (float(err), u.copy()))

    agents.make(agent).run(hmenv.tasks.make("table3"), budget=budget, seed=seed, callback=collect)
    best = sorted(seen.values(), key=lambda item: item[0])[:keep]
    np.savez(path, X=np.stack([u for _, u in best]), errors=np.array([e for e, _ in best]))
    print(f"saved {path}: the {len(best)} best of {len(seen)} designs, {agent} {budget} solves")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--batch", type=int, default=200)
    parser.add_argument(
        "--copies", type=int, default=400, help="copies in the kernel's batch figure"
    )
    parser.add_argument("--explicit-designs", type=int, default=3)
    parser.add_argument("--save-reference", metavar="FILE")
    parser.add_argument("--reference", metavar="FILE")
    parser.add_argument("--base", metavar="DIR")
    parser.add_argument("--designs", metavar="FILE")
    parser.add_argument("--only-base", action="store_true", help="only the --base comparison")
    parser.add_argument(
        "--bursts", action="store_true", help="with --base: alternate short bursts of planar solves"
    )
    parser.add_argument(
        "--save-sa-designs", metavar="FILE", help="save the 50 best designs of SA on table3"
    )
    parser.add_argument("--sa-budget", type=int, default=50_000)
    parser.add_argument(
        "--front-door",
        action="store_true",
        help="only the front door's figures (with --base: both checkouts, alternating)",
    )
    parser.add_argument("--rounds", type=int, default=3, help="runs per checkout with --base")
    parser.add_argument(
        "--three-d",
        action="store_true",
        help="only what leaving the plane costs: random designs and CMA-ES, default and planar",
    )
    args = parser.parse_args(argv)
    if args.save_sa_designs:
        save_search_designs(args.save_sa_designs, budget=args.sa_budget)
        return
    if args.three_d:
        three_d_figures()
        return
    if args.save_reference:
        np.savez(args.save_reference, **reference_solves())
        print(f"saved {args.save_reference}")
        return
    if args.bursts:
        alternate_bursts(args.base)
        return
    if args.front_door and args.base:
        compare_front_door(args.base, args.rounds, args.repeats, args.copies)
        return
    if args.only_base:
        compare_checkouts(args.base, args.designs, cmaes=not args.designs, planar=not args.designs)
        return

    beam, design = table3_pso()
    times = front_door_figures(args.repeats, args.copies)
    t, iters = times["simulate"], int(times["iterations"])
    print(
        f"Table 3 PSO, 20 elements, planar, one core: {front_door_line(times)}\n"
        f"  {1 / t:,.0f} solves/s through hmenv.simulate ({iters} Newton iterations, "
        f"{1e6 * times['kernel'] / iters:.1f} us each in the kernel)"
    )
    if args.front_door:
        return
    planar = {"symmetry": "planar"}

    designs = random_hybrid_designs(args.batch)
    some = designs[: args.explicit_designs]

    def explicit(d):  # the paper's scheme, in the plane
        return hmenv.simulate(beam, d, solver="explicit", record_path=False, **planar)

    t_rand, t_rand_exp = per_call(
        (lambda: [hmenv.simulate(beam, d, record_path=False, **planar) for d in designs], 1),
        (lambda: [explicit(d) for d in some], 1),
    )
    t_rand /= args.batch
    t_rand_exp /= len(some)
    rand_iters = np.mean(
        [hmenv.simulate(beam, d, record_path=False, **planar).iterations.sum() for d in designs]
    )
    print(
        f"{args.batch} random hybrid designs at 30 mT, one core: {1e3 * t_rand:.3f} ms per "
        f"solve, {1 / t_rand:,.0f} solves/s ({rand_iters:.1f} Newton iterations); explicit "
        f"{t_rand_exp:.3f} s per solve ({len(some)} of them): ratio {t_rand_exp / t_rand:,.0f}x"
    )

    print("\nelements  ms/solve  us/element  iterations")
    for n in (20, 40, 80, 160, 320, 640):
        b, d = table3_pso(n)
        (tn,) = per_call(
            (
                lambda b=b, d=d: hmenv.simulate(b, d, record_path=False, **planar),
                max(1, args.repeats * 20 // n // 4),
            )
        )
        it = int(hmenv.simulate(b, d, record_path=False, **planar).iterations.sum())
        print(f"{n:8d}  {1e3 * tn:8.3f}  {1e6 * tn / n:10.2f}  {it:10d}")

    stable = [d for d in designs if _stays_planar(hmenv.simulate(beam, d, record_path=False))]
    t_cert, t_plan = per_call(
        (lambda: [hmenv.simulate(beam, d, record_path=False) for d in stable], 1),
        (lambda: [hmenv.simulate(beam, d, record_path=False, **planar) for d in stable], 1),
    )
    print(
        f"\n3-D stability certificate, {len(stable)} random designs stable in 3-D all along: "
        f"default "
        f"(auto) {1e3 * t_cert / len(stable):.3f} ms, planar {1e3 * t_plan / len(stable):.3f} "
        f"ms per solve: ratio {t_cert / t_plan:.2f}"
    )

    threads = numba.config.NUMBA_NUM_THREADS

    def batch_on(n_threads, batch):
        numba.set_num_threads(n_threads)
        hmenv.simulate_batch(beam, batch)

    def host_on(n_threads):
        numba.set_num_threads(n_threads)
        _balanced_load(8 * threads, np.empty(8 * threads))

    costs = per_call(
        *[(lambda d=d: hmenv.simulate(beam, d, record_path=False), 1) for d in designs]
    )
    # The planar solve to the end of the ramp stands in for the part before a design's exit.
    planar_costs = per_call(
        *[(lambda d=d: hmenv.simulate(beam, d, record_path=False, **planar), 1) for d in designs]
    )
    results = [hmenv.simulate(beam, d, record_path=False) for d in designs]
    exits = [np.nanmin(np.r_[result.exit_load, np.inf]) for result in results]
    # The same designs, the most expensive first: contiguous blocks would give them all to one
    # thread, so this order shows whether the threads share the work.
    order = np.argsort(costs)[::-1]
    for label, pick in (("", np.arange(len(designs))), (" (the most expensive first)", order)):
        batch = [designs[i] for i in pick]
        bound = batch_schedule_bound(
            np.asarray(costs)[pick], np.asarray(planar_costs)[pick], np.asarray(exits)[pick],
            threads,
        )  # fmt: skip
        serial, parallel, host_serial, host_parallel = per_call(
            (lambda b=batch: batch_on(1, b), 1),
            (lambda b=batch: batch_on(threads, b), 1),
            (lambda: host_on(1), 1),
            (lambda: host_on(threads), 1),
            batches=BATCH_FIGURE_BATCHES,
        )
        print(
            f"\nsimulate_batch of {args.batch} designs{label}: {1e3 * serial:.1f} ms on 1 "
            f"thread, {1e3 * parallel:.1f} ms on {threads} threads: {serial / parallel:.2f}x; "
            f"the most its two loops allow, from the designs' costs: {bound:.2f}x; the host "
            f"itself, same batches: {host_serial / host_parallel:.2f}x on a balanced loop"
        )
    if args.reference:
        print()
        compare_to_reference(args.reference)
    if args.base:
        print()
        compare_front_door(args.base, args.rounds, args.repeats, args.copies)
        compare_checkouts(args.base, args.designs)


if __name__ == "__main__":
    main()
