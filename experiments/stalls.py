"""Convergence of full 3-D static solves on random designs (issue 20), and the planar check.

Design vectors are drawn uniformly from each task's space [-1, 1]^d. The swimmer and gripper
robots are built whole from a decoded tentacle / finger design (half the draws from each of the
two tasks of that robot); the lone beams of every task are solved with ``symmetry="none"``.

    python -m experiments.stalls [--n 500] [--seed 0] [--save-stalled FILE]
    python -m experiments.stalls --planar FILE [--n 1000]   # save, or compare with, FILE
    python -m experiments.stalls --explicit STALLED.json --out FILE.jsonl [--duration 4]
    python -m experiments.stalls --recheck FILE.jsonl [--duration 4]
    python -m experiments.stalls --restatic FILE.jsonl [--duration 4]

``--save-stalled`` writes every design that did not converge (JSON: task, robot, vector).
``--planar FILE`` solves ``n`` random planar designs (``symmetry="planar"``, spread over the
tasks whose problems are planar) and saves their equilibria to FILE (.npz), or, if FILE exists,
prints the largest difference from it in units of L. ``--explicit`` solves each design of a
``--save-stalled`` file with the static solver and with the explicit one (damped dynamics,
``duration`` s per field step), both with the field's out-of-plane imperfection
:data:`IMPERFECTION`, and appends the largest node distance between them (fraction of L; also
against the static state's mirror image y -> -y, the other branch of a symmetric pair) to
FILE.jsonl; a rerun resumes. ``--recheck`` runs the explicit solver again, overdamped
(:data:`OVERDAMPED` 1/s, 10 times ``duration`` per step), on each row of an ``--explicit``
output farther than 1 % of L from the static state, and prints its distances from the static
state and its mirror image: which of two branches heavily damped dynamics of the imperfect beam
reaches. ``--restatic`` re-solves the static side of an ``--explicit`` output with the current
code, against the explicit end states stored in its rows (after a change of the static solver),
in place.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

import hmenv
from hmenv.physics.static import is_planar

#: The robots and the tasks whose beam each is built from.
ROBOTS = {
    "swimmer": ("swimmer-parabola", "swimmer-sine"),
    "gripper": ("gripper-sine", "gripper-quarter"),
}

#: Out-of-plane field part (fraction of |B|, along +y) of the explicit comparison.
IMPERFECTION = 1e-4
#: 1/s, the mass-proportional damping of the overdamped re-check (the paper's: 20, damping
#: ratio 0.16 on the first bending mode of its beam; 200 gives 1.6).
OVERDAMPED = 200.0
#: y -> -y: the mirror image in the x-z plane of node positions (n, 3).
MIRROR = np.array([1.0, -1.0, 1.0])


def robot_of(kind: str, task: hmenv.tasks.Task, u: np.ndarray) -> hmenv.robots.Robot:
    """The ``kind`` robot ("swimmer" or "gripper") of the design vector ``u`` of ``task``."""
    builder = hmenv.robots.swimmer if kind == "swimmer" else hmenv.robots.gripper
    return builder(task.space.decode(u))


def draw(task: hmenv.tasks.Task, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, d) design vectors uniform in the task's space."""
    return rng.uniform(-1.0, 1.0, (n, task.dimension))


def run_robot(kind: str, n: int, seed: int) -> list[dict]:
    """One record per design: task, vector, converged, jumped, reason, iterations."""
    rng = np.random.default_rng(seed)
    records = []
    names = ROBOTS[kind]
    for i in range(n):
        task = hmenv.tasks.make(names[i % len(names)])
        u = draw(task, 1, rng)[0]
        robot = robot_of(kind, task, u)
        res = hmenv.simulate(robot.structure, robot.design, record_path=False)
        records.append(_record(task.name, kind, u, res.converged, res.jumped, res.reason))
    return records


def run_beam(name: str, n: int, seed: int) -> list[dict]:
    """As :func:`run_robot`, for the lone beam of task ``name`` in 3-D (symmetry "none")."""
    task = hmenv.tasks.make(name)
    X = draw(task, n, np.random.default_rng(seed))
    records = []
    for u in X:
        res = hmenv.simulate(
            task.structure, task.space.decode(u), record_path=False, symmetry="none"
        )
        records.append(_record(name, None, u, res.converged, res.jumped, res.reason))
    return records


def _record(task, robot, u, converged, jumped, reason) -> dict:
    return {
        "task": task,
        "robot": robot,
        "vector": [float(v) for v in u],
        "converged": bool(np.all(converged)),
        "jumped": bool(np.any(jumped)),
        "reason": next((r for r in reason if r), ""),
    }


def table(n: int, seed: int) -> tuple[list[str], list[dict]]:
    """The table's lines and every record."""
    lines = ["| structure | converged | jumped | not converged: reason | s per solve |"]
    lines.append("|---|---|---|---|---|")
    everything = []
    rows = [(kind, lambda k=kind: run_robot(k, n, seed)) for kind in ROBOTS]
    rows += [(f"{name} (none)", lambda m=name: run_beam(m, n, seed)) for name in _beam_tasks()]
    for label, run in rows:
        t0 = time.perf_counter()
        records = run()
        dt = (time.perf_counter() - t0) / n
        ok = sum(r["converged"] for r in records)
        jumped = sum(r["jumped"] for r in records)
        reasons = Counter(r["reason"] for r in records if not r["converged"])
        why = "; ".join(f"{c}x {r}" for r, c in reasons.items()) or "-"
        lines.append(f"| {label} | {ok}/{n} ({100 * ok / n:.1f} %) | {jumped} | {why} | {dt:.4f} |")
        print(lines[-1], flush=True)
        everything += records
    return lines, everything


def _beam_tasks() -> tuple[str, ...]:
    return hmenv.tasks.names()


def _is_planar_task(task: hmenv.tasks.Task) -> bool:
    """True if the task's problems are symmetric about the x-z plane (its centre design is)."""
    return is_planar(task.structure, [task.space.decode(np.zeros(task.dimension))])


def planar(path: Path, n: int, seed: int) -> None:
    """Save (or compare with) the planar equilibria of ``n`` random designs, spread over the
    tasks whose problems are symmetric about the x-z plane (the robots are 3-D)."""
    rng = np.random.default_rng(seed)
    names = [m for m in _beam_tasks() if _is_planar_task(hmenv.tasks.make(m))]
    per = -(-n // len(names))
    nodes, rotations = [], []
    t0 = time.perf_counter()
    for name in names:
        task = hmenv.tasks.make(name)
        length = task.length
        for u in draw(task, per, rng):
            res = hmenv.simulate(
                task.structure, task.space.decode(u), record_path=False, symmetry="planar"
            )
            nodes.append((res.nodes / length).ravel())
            rotations.append(res.rotations.ravel())
    nodes, rotations = np.concatenate(nodes), np.concatenate(rotations)  # tasks differ in shape
    print(f"{per * len(names)} planar designs solved in {time.perf_counter() - t0:.1f} s")
    if not path.exists():
        np.savez_compressed(path, nodes=nodes, rotations=rotations)
        print(f"saved {path}")
        return
    ref = np.load(path)
    dx = np.nanmax(np.abs(nodes - ref["nodes"]))
    dr = np.nanmax(np.abs(rotations - ref["rotations"]))
    same_nan = np.array_equal(np.isnan(nodes), np.isnan(ref["nodes"]))
    print(f"largest node difference {dx:.3e} L, rotation difference {dr:.3e}; NaN same: {same_nan}")


def case_of(record: dict) -> tuple[hmenv.Structure, hmenv.Design, str]:
    """(structure, design, symmetry) of a record of :func:`run_robot` or :func:`run_beam`."""
    task = hmenv.tasks.make(record["task"])
    u = np.asarray(record["vector"], float)
    if record["robot"]:
        robot = robot_of(record["robot"], task, u)
        return robot.structure, robot.design, "auto"
    return task.structure, task.space.decode(u), "none"


def imperfect(design: hmenv.Design, fraction: float) -> hmenv.Design:
    """``design`` with the field part ``fraction`` |B| along +y added to each step (as the
    explicit solver's ``imperfection``)."""
    tilt = fraction * np.linalg.norm(design.fields, axis=1)
    fields = design.fields + tilt[:, None] * np.array([0.0, 1.0, 0.0])
    return hmenv.Design(design.magnetization, fields, design.shear_modulus)


def against_explicit(record: dict, duration: float, damping: float = 20.0) -> dict:
    """Static and explicit equilibria of one record, with the imperfection, compared. The
    explicit end states are kept in the row (``explicit_nodes``, m) for :func:`restatic`;
    a row that has them is not run again."""
    structure, design, _ = case_of(record)
    if "explicit_nodes" in record:
        nodes, converged, seconds = (
            np.asarray(record["explicit_nodes"]), record["explicit_converged"],
            record["explicit_seconds"],
        )  # fmt: skip
    else:
        t0 = time.perf_counter()
        dynamic = hmenv.simulate(
            structure, design, solver="explicit", record_path=False,
            options=hmenv.physics.ExplicitOptions(
                imperfection=IMPERFECTION, duration=duration, damping=damping
            ),
        )  # fmt: skip
        nodes, converged = dynamic.nodes, bool(dynamic.converged.all())
        seconds = time.perf_counter() - t0
    return {
        **record,
        **_static_distances(record, nodes),
        "explicit_converged": converged,
        "explicit_seconds": seconds,
        "explicit_nodes": np.asarray(nodes).tolist(),
    }


def _static_distances(record: dict, explicit_nodes: np.ndarray) -> dict:
    """The static solves of one record (with and without the imperfection) against the
    explicit end states ``explicit_nodes`` (n_steps, n_nodes, 3) m, as fractions of L."""
    structure, design, symmetry = case_of(record)
    length = float(structure.element_lengths().sum())
    static = hmenv.simulate(
        structure, imperfect(design, IMPERFECTION), record_path=False, symmetry=symmetry
    )
    perfect = hmenv.simulate(structure, design, record_path=False, symmetry=symmetry)
    return {
        "static_converged": bool(static.converged.all()),
        "perfect_converged": bool(perfect.converged.all()),
        "distance": float(np.abs(static.nodes - explicit_nodes).max() / length),
        "mirror_distance": float(np.abs(static.nodes * MIRROR - explicit_nodes).max() / length),
        "perfect_distance": float(
            min(np.abs(perfect.nodes * m - explicit_nodes).max() for m in (1.0, MIRROR)) / length
        ),
    }


def restatic(out: Path, duration: float) -> None:
    """Re-solve the static side of every row of ``out`` with this code against the stored
    explicit end states (running the explicit solver only for rows without them), rewrite
    ``out`` in place and print the summary of :func:`compare_explicit`."""
    rows = [json.loads(line) for line in out.open()]
    fresh = out.with_suffix(".restatic.jsonl")
    with ThreadPoolExecutor(2) as pool, fresh.open("w") as f:
        for row in pool.map(lambda r: against_explicit(r, duration), rows):
            f.write(json.dumps(row) + "\n")
            f.flush()
    fresh.replace(out)
    _summary(out)


def compare_explicit(stalled: Path, out: Path, duration: float) -> None:
    """:func:`against_explicit` for every distinct design of ``stalled``, appended to ``out``."""
    records, seen = [], set()
    saved = json.loads(stalled.read_text())
    for r in saved["designs"] if isinstance(saved, dict) else saved:
        key = (r["robot"], tuple(r["vector"]))
        if key not in seen:
            seen.add(key)
            records.append(r)
    done = set()
    if out.exists():
        done = {(r["robot"], tuple(r["vector"])) for r in map(json.loads, out.open())}
    todo = [r for r in records if (r["robot"], tuple(r["vector"])) not in done]
    rank = Counter()
    order = {}
    for r in todo:  # the cheap lone beams first, then the robot kinds in turn
        order[id(r)] = (r["robot"] is not None, rank[r["robot"]])
        rank[r["robot"]] += 1
    todo.sort(key=lambda r: order[id(r)])
    print(f"{len(records)} distinct designs, {len(todo)} to run")
    with ThreadPoolExecutor(2) as pool, out.open("a") as f:
        for row in pool.map(lambda r: against_explicit(r, duration), todo):
            f.write(json.dumps(row) + "\n")
            f.flush()
    _summary(out)


def _summary(out: Path) -> None:
    """Print how many rows of an ``--explicit`` output agree to 1 % of L."""
    rows = [json.loads(line) for line in out.open()]
    worst = max(rows, key=lambda r: r["distance"])
    mirrored = sum(min(r["distance"], r["mirror_distance"]) <= 0.01 for r in rows)
    print(
        f"{len(rows)} compared: static converged {sum(r['static_converged'] for r in rows)}, "
        f"explicit converged {sum(r['explicit_converged'] for r in rows)}, within 1 % of L "
        f"{sum(r['distance'] <= 0.01 for r in rows)} ({mirrored} with mirror images identified); "
        f"largest distance {worst['distance']:.2e} L ({worst['task']}, {worst['robot']}); "
        f"without the imperfection in the static solve, within 1 % "
        f"{sum(r['perfect_distance'] <= 0.01 for r in rows)}"
    )


def recheck(out: Path, duration: float) -> None:
    """Overdamped explicit re-runs of the rows of ``out`` farther than 1 % of L (module doc)."""
    rows = [json.loads(line) for line in out.open()]
    far = [r for r in rows if r["distance"] > 0.01]
    print(f"{len(far)} of {len(rows)} rows farther than 1 % of L from the static state")
    for r in far:
        fresh = {k: v for k, v in r.items() if k != "explicit_nodes"}  # run it again
        row = against_explicit(fresh, 10.0 * duration, OVERDAMPED)
        print(
            f"{r['task']} ({r['robot'] or 'lone beam'}): damping 20 /s {r['distance']:.2e} L "
            f"(mirror image {r['mirror_distance']:.2e} L); damping {OVERDAMPED:g} /s "
            f"{row['distance']:.2e} L (mirror image {row['mirror_distance']:.2e} L)",
            flush=True,
        )


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=500, help="designs per row")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--save-stalled", type=Path, help="JSON file of the failed designs")
    parser.add_argument("--planar", type=Path, help=".npz of planar equilibria to save/compare")
    parser.add_argument("--explicit", type=Path, help="a --save-stalled file to compare")
    parser.add_argument("--out", type=Path, help="JSONL results of --explicit")
    parser.add_argument("--recheck", type=Path, help="an --explicit output to re-check")
    parser.add_argument(
        "--restatic", type=Path, help="an --explicit output: re-solve its static side"
    )
    parser.add_argument("--duration", type=float, default=4.0, help="s per step (explicit)")
    args = parser.parse_args(argv)
    if args.recheck is not None:
        recheck(args.recheck, args.duration)
        return
    if args.restatic is not None:
        restatic(args.restatic, args.duration)
        return
    if args.explicit is not None:
        if args.out is None:
            parser.error("--explicit needs --out")
        compare_explicit(args.explicit, args.out, args.duration)
        return
    if args.planar is not None:
        planar(args.planar, args.n, args.seed)
        return
    _, records = table(args.n, args.seed)
    if args.save_stalled is not None:
        failed = [r for r in records if not r["converged"]]
        args.save_stalled.write_text(json.dumps(failed, indent=1))
        print(f"{len(failed)} failed designs written to {args.save_stalled}")


if __name__ == "__main__":
    main()
