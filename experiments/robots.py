"""The paper's robots designed whole: swimmer (Fig. 6), gripper (Fig. 7), chiral network (Fig. 8).

    nice -n 10 python -m experiments.robots           # the full run (resumable)
    python -m experiments.robots --workers 2          # two runs at a time
    python -m experiments.robots --quick              # 200 solves, one seed: a smoke run

1. *Lone-beam design*, as the paper: CMA-ES on the single-beam tasks (the tentacle
   ``swimmer-*``, the finger ``gripper-*``, the 4 network walls ``network-*``), best of
   ``lone_seeds`` at the task's budget.
2. *Whole-structure design*: CMA-ES on the whole-structure tasks (``chiral-network``,
   ``swimmer-robot-*``, ``gripper-robot-*``, see :mod:`hmenv.tasks`): cold starts over
   ``whole_seeds`` and one run warm-started from the lone-beam design (its design vector is the
   whole task's: the 4 wall designs side by side for the network). The whole-structure design
   is the best of these runs, or the warm start itself where no run found better.
3. Each whole task scores both designs on the assembled structure; the network also through the
   Fig. 8d sweep 30, 50, 100, 150, 200 mT (error per field, and the mean wall error: each wall
   in its own frame after the whole network's alignment). Timing of one solve of the network
   against a 20-element beam and lattices of 1 x 1 and 3 x 3 cells.
4. Writes ``<figures>/robot-<task>.png``, ``<out>/<task>.rrd`` (Rerun: the whole-structure
   design's morph; for the network the field sweep), ``<figures>/robot-gripper-quarter-budget.png``
   (best error against solves) and ``<out>/summary.json``.

Runs go through :func:`hmenv.benchmark.run_sweep` (``<out>/lone`` and ``<out>/whole``,
finished runs skipped); a task already in ``summary.json`` with its files is skipped.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import hmenv
from hmenv import benchmark, objective, rerun_log, tasks
from hmenv.physics.static import DofMap
from hmenv.plotting import millitesla

logger = logging.getLogger(__name__)

NETWORK_TASKS = ("network-1", "network-2", "network-3", "network-4")
#: whole-structure task: its lone-beam tasks (whose best vectors, side by side, are its x0)
WHOLE_TASKS = {
    "chiral-network": NETWORK_TASKS,
    "gripper-robot-quarter": ("gripper-quarter",),
    "gripper-robot-sine": ("gripper-sine",),
    "swimmer-robot-parabola": ("swimmer-parabola",),
    "swimmer-robot-sine": ("swimmer-sine",),
}
SWEEP_MT = (30.0, 50.0, 100.0, 150.0, 200.0)
STEP_COLORS = ("tab:orange", "tab:blue", "tab:green", "tab:red", "tab:purple")


@dataclass
class Settings:
    """One run of the robot experiment."""

    agent: str = "cmaes"
    """Search agent (``agents.names()``)."""
    lone_seeds: list[int] = field(default_factory=lambda: [0, 1, 2])
    """Seeds per lone-beam task (the best design over them is used)."""
    lone_budget: int | None = None
    """Solves per lone-beam run; None: the task's own (the paper's 5000)."""
    whole_seeds: dict[str, list[int]] = field(
        default_factory=lambda: {
            "chiral-network": [0, 1, 2],
            "gripper-robot-quarter": [0, 1, 2, 3, 4],
            "gripper-robot-sine": [],
            "swimmer-robot-parabola": [],
            "swimmer-robot-sine": [],
        }
    )
    """Cold-start seeds per whole-structure task (a warm start from the lone design is added)."""
    whole_budget: dict[str, int] = field(
        default_factory=lambda: {
            "chiral-network": 5000,
            "gripper-robot-quarter": 4000,  # 5 seeds: 20,000 whole-robot solves
            "gripper-robot-sine": 600,
            "swimmer-robot-parabola": 600,
            "swimmer-robot-sine": 600,
        }
    )
    """Solves per whole-structure run."""
    warm_sigma: float = 0.2
    """CMA-ES initial step of the warm start, in [-1, 1] units."""
    tasks: list[str] = field(default_factory=lambda: list(WHOLE_TASKS))
    """Whole-structure tasks to run, in order."""
    out: str = "results/robots"
    """Output directory (runs, recordings, summary)."""
    figures: str = "docs"
    """Directory of the PNGs."""
    workers: int = 1
    """Runs at a time (local processes; records identical to one at a time)."""


def _sweep(settings: Settings, sub: str, names, seeds, budget, hyper=None) -> list[dict]:
    """``run_sweep`` of the agent on ``names`` (resumable in ``<out>/<sub>``)."""
    if not seeds:
        return []
    sweep = benchmark.Settings(
        agents=[settings.agent],
        tasks=list(names),
        seeds=list(seeds),
        budget=budget,
        out=str(Path(settings.out) / sub),
        workers=settings.workers,
        hyperparameters={settings.agent: hyper} if hyper else {},
    )
    return benchmark.run_sweep(sweep)


def best_records(records: list[dict]) -> dict[str, dict]:
    """The lowest-error record per task."""
    best: dict[str, dict] = {}
    for r in records:
        if r["task"] not in best or r["best_error"] < best[r["task"]]["best_error"]:
            best[r["task"]] = r
    return best


def lone_designs(settings: Settings) -> dict[str, dict]:
    """The best lone-beam record of every beam task the chosen whole tasks need."""
    names = sorted({b for t in settings.tasks for b in WHOLE_TASKS[t]})
    return best_records(_sweep(settings, "lone", names, settings.lone_seeds, settings.lone_budget))


def wall_errors(task: tasks.Task, nodes: np.ndarray, cells=(2, 2)) -> np.ndarray:
    """(n_steps, n_walls) Eq. 14 of each wall in its own frame, after the alignment of the whole
    network onto its target (``nodes``: (n_steps, n_nodes, 3) m)."""
    robot = tasks.case("chiral-network").robot(np.zeros((1, 3)), cells)
    walls = objective.Arms(robot.arm_nodes, robot.arm_rotations, 1.0)
    x, t = walls.parts(objective.kabsch(nodes, task.targets), task.targets)
    return objective.relative_error(x, t)


def network_sweep(x: np.ndarray, per_wall: bool = False) -> tuple[tasks.Task, hmenv.Solution]:
    """The network task over the Fig. 8d sweep (30 ... 200 mT along +z) and the solve of ``x``."""
    fields = [(0.0, 0.0, b * 1e-3) for b in SWEEP_MT]
    task = tasks.make("chiral-network", fields=fields, per_wall=per_wall)
    return task, task.solve(x)


def timing(repeats: int = 3, population: int = 8) -> dict:
    """s per solve of the 240-element network, of 1 x 1 and 3 x 3 lattices and of a
    20-element wall (``network-1``), measured side by side (best of ``repeats`` batches), with
    the Newton iterations per solve, the s per iteration and the half-bandwidth of the banded
    3-D tangent (its Cholesky factor costs about n_dofs * bandwidth**2)."""
    cases = {"network-1": tasks.make("network-1")}
    for c in (1, 2, 3):
        cases[f"chiral-network {c}x{c}"] = tasks.make("chiral-network", cells=(c, c))
    rng = np.random.default_rng(0)
    out = {}
    for name, task in cases.items():
        X = rng.uniform(-1, 1, (population, task.dimension))
        task.evaluate(X[:1])  # compile
        best = np.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            task.evaluate(X)
            best = min(best, (time.perf_counter() - t0) / population)
        iterations = np.mean([task.solve(x, record_path=False).result.iterations.sum() for x in X])
        dofs = DofMap.of(task.structure)  # the 3-D tangent (the networks are solved in 3-D)
        out[name] = {
            "n_elements": task.structure.n_elements,
            "s_per_solve": best,
            "iterations_per_solve": float(iterations),
            "s_per_iteration": best / float(iterations),
            "n_dofs": dofs.n_dofs,
            "bandwidth": dofs.bandwidth,
        }
    return out


def warm_start(name: str, lone: dict[str, dict]) -> np.ndarray:
    """The whole task's design vector of the lone-beam designs: their vectors side by side."""
    return np.concatenate([np.asarray(lone[b]["best_x"]) for b in WHOLE_TASKS[name]])


def whole_records(settings: Settings, name: str, x0: np.ndarray) -> list[dict]:
    """Cold starts over the task's seeds and one warm start from ``x0``."""
    budget = settings.whole_budget[name]
    hyper = {"x0": [float(v) for v in np.clip(x0, -1, 1)], "sigma0": settings.warm_sigma}
    warm = _sweep(settings, "whole-warm", [name], [0], budget, hyper)
    for r in warm:
        r["warm"] = True
    cold = _sweep(settings, "whole", [name], settings.whole_seeds.get(name, []), budget)
    return warm + cold


def evaluate_whole(settings: Settings, name: str, lone: dict[str, dict]) -> dict:
    """Design task ``name`` whole; score the lone and the whole designs on it; write files."""
    out, figures = Path(settings.out), Path(settings.figures)
    task = tasks.make(name)
    x_lone = warm_start(name, lone)
    records = whole_records(settings, name, x_lone)
    best = min(records, key=lambda r: r["best_error"])
    solved = {"lone": task.solve(x_lone), "whole": task.solve(np.asarray(best["best_x"]))}
    # The warm start is a candidate too (CMA-ES samples around it without evaluating it).
    kept_lone = solved["lone"].error < solved["whole"].error
    if kept_lone:
        solved["whole"] = solved["lone"]
    x_whole = x_lone if kept_lone else np.asarray(best["best_x"])
    summary = {
        "task": name,
        "n_elements": task.structure.n_elements,
        "dimension": task.dimension,
        "lone_beam_tasks": list(WHOLE_TASKS[name]),
        "lone_beam_errors": [lone[b]["best_error"] for b in WHOLE_TASKS[name]],
        "paper_lone_beam_errors": [hmenv.paper.BEST_ERRORS[b] for b in WHOLE_TASKS[name]],
        "lone_design_error": solved["lone"].error,
        "whole_design_error": solved["whole"].error,
        "whole_step_errors": solved["whole"].info["step_errors"].tolist(),
        "whole_converged": solved["whole"].info["converged"].tolist(),
        "whole_left_plane": solved["whole"].info["left_plane"].tolist(),
        "runs": [
            {k: r[k] for k in ("seed", "budget", "best_error", "n_evaluations", "wall_time")}
            | {"warm": bool(r.get("warm")), "history": r["history"]}
            for r in records
        ],
        "search_best_error": best["best_error"],
        "best_run": "the warm start itself (no search found better)"
        if kept_lone
        else {"seed": best["seed"], "warm": bool(best.get("warm"))},
    }
    if name == "chiral-network":
        summary |= network_summary(out, figures, task, x_lone, x_whole)
    else:
        rec = rerun_log.open_recording(out / f"{name}.rrd")
        design = task.space.decode(x_whole)
        res = task.solve(x_whole).result
        rerun_log.log_morph(rec, task.structure, design, res, task.targets, prefix=name)
        rerun_log.close_recording(rec)
        plot_robot(task, solved, figures / f"robot-{name}.png", name)
    if name == "gripper-robot-quarter":
        plot_budget(records, figures / "robot-gripper-quarter-budget.png", name)
    return summary


def network_summary(out, figures, task, x_lone, x_whole) -> dict:
    """The Fig. 8d sweep of both designs, the mean wall errors, the recording and the figure."""
    sweeps = {k: network_sweep(x) for k, x in (("lone", x_lone), ("whole", x_whole))}
    summary = {}
    for kind, (sweep_task, sol) in sweeps.items():
        walls = wall_errors(sweep_task, sol.result.nodes)
        summary[f"{kind}_sweep"] = {
            "field_mT": list(SWEEP_MT),
            "aligned_error": sol.info["step_errors"].tolist(),
            "mean_wall_error": walls.mean(axis=1).tolist(),
            "max_wall_error": walls.max(axis=1).tolist(),
            "converged": sol.info["converged"].tolist(),
            "left_plane": sol.info["left_plane"].tolist(),
        }
    sweep_task, sol = sweeps["whole"]
    rec = rerun_log.open_recording(out / "chiral-network.rrd")
    design = sweep_task.space.decode(x_whole)
    rerun_log.log_morph(rec, sweep_task.structure, design, sol.result, sweep_task.targets,
                        prefix="chiral-network")  # fmt: skip
    rerun_log.close_recording(rec)
    summary["timing"] = timing()
    plot_network(sweeps, summary, figures / "robot-chiral-network.png")
    return summary


def _segments(ax, structure, nodes, style, color, lw=1.3, planar=True):
    mm = 1e3
    for s in nodes[structure.elements] * mm:
        if planar:
            ax.plot(s[:, 0], s[:, 2], style, color=color, lw=lw)
        else:
            ax.plot(*s.T, style, color=color, lw=lw)


def plot_network(sweeps, summary, path) -> None:
    """Lattice at 30 mT (lone and whole designs, aligned on the target) and error vs field."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4.3))
    for ax, kind in zip(axes[:2], ("lone", "whole"), strict=True):
        task, sol = sweeps[kind]
        st = task.structure
        _segments(ax, st, st.nodes, ":", "0.8", 0.8)
        _segments(ax, st, task.targets[0], "--", "0.45")
        aligned = objective.kabsch(sol.result.nodes[0], task.targets[0])
        _segments(ax, st, aligned, "-", "tab:blue" if kind == "whole" else "tab:red")
        s = summary[f"{kind}_sweep"]
        ax.set_title(
            f"{kind}-{'structure' if kind == 'whole' else 'beam'} design at 30 mT: Eq. 14 "
            f"{100 * s['aligned_error'][0]:.2f} %, walls {100 * s['mean_wall_error'][0]:.2f} %",
            fontsize=9,
        )
        ax.set_aspect("equal")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("z (mm)")
    ax = axes[2]
    for kind, color in (("lone", "tab:red"), ("whole", "tab:blue")):
        s = summary[f"{kind}_sweep"]
        ax.plot(s["field_mT"], 100 * np.array(s["aligned_error"]), "o-", color=color,
                label=f"{kind}: Eq. 14, aligned")  # fmt: skip
        ax.plot(s["field_mT"], 100 * np.array(s["mean_wall_error"]), "s--", color=color,
                label=f"{kind}: mean wall")  # fmt: skip
    ax.set(xlabel="|B| along +z (mT)", ylabel="error (%)", yscale="log",
           title="error against field (target: the 30 mT lattice)")  # fmt: skip
    ax.legend(fontsize=8)
    fig.suptitle("chiral network (2 x 2 cells, corner clamped); dashed grey: target", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_robot(task, solved, path, name) -> None:
    """3-D shapes of the robot at each field step (lone design red, whole blue, target dashed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    st = task.structure
    fig = plt.figure(figsize=(5.0 * task.n_steps, 4.6))
    for k in range(task.n_steps):
        ax = fig.add_subplot(1, task.n_steps, k + 1, projection="3d")
        _segments(ax, st, task.targets[k], "--", "0.5", planar=False)
        for kind, color in (("lone", "tab:red"), ("whole", "tab:blue")):
            _segments(ax, st, solved[kind].result.nodes[k], "-", color, planar=False)
        pts = np.concatenate([task.targets[k], solved["whole"].result.nodes[k]]) * 1e3
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        ax.set_box_aspect(np.maximum(hi - lo, 1.0))
        b = ", ".join(f"{v:.1f}" for v in millitesla(solved["whole"].info["fields"][k]))
        ax.set_title(
            f"step {k + 1}, B = ({b}) mT: lone {100 * solved['lone'].info['step_errors'][k]:.2f} %,"
            f" whole {100 * solved['whole'].info['step_errors'][k]:.2f} %",
            fontsize=8,
        )
        ax.set(xlabel="x (mm)", ylabel="y (mm)", zlabel="z (mm)")
    fig.suptitle(f"{name}: lone-beam design (red) and whole-structure design (blue), "
                 "mean arm error per step; dashed: targets", fontsize=10)  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_budget(records, path, name) -> None:
    """Best error so far against forward solves, one line per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4))
    for r in records:
        h = r["history"]
        label = "warm start" if r.get("warm") else f"seed {r['seed']}"
        ax.plot(h["n_evaluations"], 100 * np.array(h["best_error"]), label=label)
    ax.axhline(100 * hmenv.paper.BEST_ERRORS["gripper-quarter"], color="k", ls=":",
               label="paper (lone finger) 1.74 %")  # fmt: skip
    ax.set(xlabel="forward solves", ylabel="best error (%)", yscale="log", title=name)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _files(settings: Settings, name: str) -> list[Path]:
    files = [Path(settings.figures) / f"robot-{name}.png", Path(settings.out) / f"{name}.rrd"]
    if name == "gripper-robot-quarter":
        files.append(Path(settings.figures) / "robot-gripper-quarter-budget.png")
    return files


def run(settings: Settings) -> dict:
    """The whole experiment; returns the summary per task (also in ``<out>/summary.json``)."""
    out = Path(settings.out)
    out.mkdir(parents=True, exist_ok=True)
    Path(settings.figures).mkdir(parents=True, exist_ok=True)
    (out / "settings.json").write_text(json.dumps(dataclasses.asdict(settings), indent=2))
    path = out / "summary.json"
    summary = json.loads(path.read_text()) if path.exists() else {}
    lone = lone_designs(settings)
    for name in settings.tasks:
        if name in summary and all(f.exists() for f in _files(settings, name)):
            logger.info("%s: done, skipped", name)
            continue
        summary[name] = evaluate_whole(settings, name, lone)
        # another process may have written other tasks meanwhile: merge, then write
        done = json.loads(path.read_text()) if path.exists() else {}
        summary = done | {name: summary[name]}
        path.write_text(json.dumps(summary, indent=2))
        s = summary[name]
        logger.info("%s: lone design %.2f %%, whole design %.2f %%", name,
                    100 * s["lone_design_error"], 100 * s["whole_design_error"])  # fmt: skip
    return summary


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--agent", default="cmaes")
    p.add_argument("--tasks", nargs="+", choices=list(WHOLE_TASKS), default=list(WHOLE_TASKS))
    p.add_argument("--out", default="results/robots")
    p.add_argument("--figures", default="docs", help="directory of the PNGs")
    p.add_argument("--lone-seeds", nargs="+", type=int, default=[0, 1, 2],
                   help="seeds per lone-beam task")  # fmt: skip
    p.add_argument("--cold-seeds", nargs="*", type=int, default=None,
                   help="cold-start seeds of the tasks that have them")  # fmt: skip
    p.add_argument("--whole-budget", type=int, default=None,
                   help="solves per whole-structure run of the chosen tasks")  # fmt: skip
    p.add_argument("--workers", type=int, default=1, help="runs at a time (local processes)")
    p.add_argument("--quick", action="store_true", help="200 solves, one seed (smoke test)")
    return p


def settings_from_args(argv=None) -> Settings:
    args = parser().parse_args(argv)
    settings = Settings(agent=args.agent, tasks=args.tasks, out=args.out, figures=args.figures,
                        lone_seeds=args.lone_seeds, workers=args.workers)  # fmt: skip
    if args.cold_seeds is not None:
        cold = {t: list(args.cold_seeds) if s else [] for t, s in settings.whole_seeds.items()}
        settings = dataclasses.replace(settings, whole_seeds=cold)
    if args.whole_budget is not None:
        budget = settings.whole_budget | dict.fromkeys(args.tasks, args.whole_budget)
        settings = dataclasses.replace(settings, whole_budget=budget)
    if args.quick:
        settings = dataclasses.replace(
            settings,
            lone_seeds=[0],
            lone_budget=200,
            whole_seeds={t: [0] for t in WHOLE_TASKS},
            whole_budget=dict.fromkeys(WHOLE_TASKS, 200),
        )
    return settings


def main(argv=None) -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    run(settings_from_args(argv))


if __name__ == "__main__":
    main()
