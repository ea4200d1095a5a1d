"""Do the explicit and static solvers agree by default? Random designs of table3 and
swimmer-parabola, each solved by ``hmenv.simulate(structure, design)`` (static, the default)
and ``hmenv.simulate(structure, design, solver="explicit")``, both with their defaults
(``symmetry="auto"``: the static solver leaves the plane where its certificate finds it
unstable, the explicit one through its default out-of-plane imperfection).

    python -m experiments.bench_explicit_agreement [--designs 50] [--seed 0]
        [--tasks table3 swimmer-parabola] [--explicit-symmetry auto]

Per task it prints how many designs leave the plane (the static end state of some step more
than 1e-6 L out of it), the mean node distance between the two end states over L (the worst
field step of each design; median, largest, how many above 0.2 %), once as they are and once
with mirror images in the x-z plane identified (the two solvers may pick the two sides of a
mirror-image pair, which have the same shape error), and every design above 0.2 % with what
tells why: its steps' ``jumped`` flags in both solvers, convergence, and whether either left
the plane. The explicit designs run in parallel (``simulate_batch``, threads on all cores).
``--explicit-symmetry planar`` runs the explicit solver as it ran before its default
imperfection (the paper's planar scheme), against the same static default.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import hmenv
from hmenv.physics.static import SYMMETRIES

#: y -> -y: the mirror image in the x-z plane of node positions (..., 3).
MIRROR = np.array([1.0, -1.0, 1.0])
#: Mean node distance (fraction of L) the issue asks the two defaults to agree within.
AGREEMENT = 2e-3
#: Out-of-plane extent (fraction of L) above which a state has left the plane.
LEFT = 1e-6


def step_distances(a: np.ndarray, b: np.ndarray, length: float) -> tuple[np.ndarray, np.ndarray]:
    """(k,), (k,): the mean node distance / ``length`` of ``a`` and ``b`` (k, n, 3) per field
    step, as they are and with the nearer of ``b`` and its mirror image."""
    direct = np.linalg.norm(a - b, axis=-1).mean(axis=-1) / length
    mirrored = np.linalg.norm(a - b * MIRROR, axis=-1).mean(axis=-1) / length
    return direct, np.minimum(direct, mirrored)


def flags(values: np.ndarray) -> str:
    """``values`` (k,) bool as a string of T and F, one per field step."""
    return "".join("T" if v else "F" for v in values)


def compare_task(name: str, n_designs: int, seed: int, explicit_symmetry: str = "auto") -> None:
    task = hmenv.tasks.make(name)
    rng = np.random.default_rng(seed)
    vectors = rng.uniform(-1.0, 1.0, (n_designs, task.space.dimension))
    designs = [task.space.decode(u) for u in vectors]
    structure, length = task.structure, task.length
    t0 = time.perf_counter()
    static = [hmenv.simulate(structure, d, record_path=False) for d in designs]
    t_static = time.perf_counter() - t0
    t0 = time.perf_counter()
    explicit = hmenv.simulate_batch(
        structure, designs, solver="explicit", symmetry=explicit_symmetry
    )
    t_explicit = time.perf_counter() - t0
    reference_y = structure.nodes[:, 1]
    direct = np.empty(n_designs)
    mirrored = np.empty(n_designs)
    leaves = np.empty(n_designs, bool)
    for i, res in enumerate(static):
        d, m = step_distances(explicit.nodes[i], res.nodes, length)
        direct[i], mirrored[i] = d.max(), m.max()
        leaves[i] = np.abs(res.nodes[..., 1] - reference_y).max() > LEFT * length
    n_steps = designs[0].n_steps
    print(
        f"{name}: {n_designs} random designs (seed {seed}, {n_steps} field step(s) each), "
        f"{leaves.sum()} leave the plane (static end state > {LEFT:g} L out of it); "
        f"static {t_static:.1f} s, explicit (symmetry {explicit_symmetry!r}) {t_explicit:.1f} s "
        "(batch)"
    )
    for label, dist in (("as they are", direct), ("mirror images identified", mirrored)):
        for subset, which in (("all", np.ones(n_designs, bool)), ("leave the plane", leaves)):
            if not which.any():
                continue
            sel = dist[which]
            print(
                f"  mean node distance / L, worst step, {label}, {subset} ({which.sum()}): "
                f"median {100 * np.median(sel):.4f} %, max {100 * sel.max():.4f} %, "
                f"{(sel > AGREEMENT).sum()} above {100 * AGREEMENT:.1f} %"
            )
    worst = int(np.argmax(direct))
    print(
        f"  the farthest, design {worst}: {100 * direct[worst]:.4f} % of L, leaves the plane "
        f"{bool(leaves[worst])}, jumped: static {flags(static[worst].jumped)}, explicit "
        f"{flags(explicit.jumped[worst])}"
    )
    differ = [i for i, res in enumerate(static) if (res.jumped != explicit.jumped[i]).any()]
    print(f"  jumped flags differ on {len(differ)} design(s): {differ}")
    worse = np.flatnonzero(direct > AGREEMENT)
    if not len(worse):
        print(f"  every design within {100 * AGREEMENT:.1f} % of L")
    for i in worse:
        res = static[i]
        print(
            f"  design {i}: {100 * direct[i]:.3f} % of L ({100 * mirrored[i]:.3f} % mirror "
            f"images identified); leaves the plane: static {leaves[i]}, explicit "
            f"{bool(explicit.left_plane[i].any())}; jumped: static {flags(res.jumped)}, "
            f"explicit {flags(explicit.jumped[i])}; converged: static {flags(res.converged)}, "
            f"explicit {flags(explicit.converged[i])}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--designs", type=int, default=50, help="random designs per task")
    parser.add_argument("--seed", type=int, default=0, help="seed of the design vectors")
    parser.add_argument("--tasks", nargs="+", default=["table3", "swimmer-parabola"])
    parser.add_argument(
        "--explicit-symmetry", default="auto", choices=SYMMETRIES,
        help="the explicit solver's symmetry (the static one keeps its default, 'auto')",
    )  # fmt: skip
    args = parser.parse_args()
    for name in args.tasks:
        compare_task(name, args.designs, args.seed, args.explicit_symmetry)


if __name__ == "__main__":
    main()
