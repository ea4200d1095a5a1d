"""The paper's robots simulated whole: swimmer (Fig. 6), gripper (Fig. 7), chiral network (Fig. 8).

    python -m experiments.robots                 # 5000 solves per task, seeds 0 1 2
    python -m experiments.robots --quick         # 300 solves, one seed: a smoke run

1. Optimises the single-beam tasks with one agent (CMA-ES by default) and the best of the seeds:
   the tentacle (``swimmer-parabola``, ``swimmer-sine``), the finger (``gripper-sine``,
   ``gripper-quarter``) and the 4 network beams (``network-1`` ... ``network-4``, per beam as the
   paper did), through :func:`hmenv.benchmark.run_sweep` (resumable: finished runs in
   ``<out>/search/runs.jsonl`` are skipped).
2. Builds each robot from its beams (:mod:`hmenv.robots`) and simulates it whole through its
   field steps (static solver); the network at 50, 100, 150 and 200 mT along +z (Fig. 8d), and
   once more by the explicit solver to compare the two.
3. Writes per robot ``<out>/<robot>.rrd`` (Rerun: the morph, magnetization, field, targets) and
   ``<out>/<robot>.png``, and ``<out>/summary.json`` with each arm's error; robots already in
   it (with their files) are skipped. The settings go to ``<out>/settings.json``.

Arm errors are Eq. 14 of each arm, seen in its single beam's frame, against that beam's task
targets, summed over field steps as in Eq. 17; for the network, against the 30 mT targets at
every field (as in Fig. 8d).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import hmenv
from hmenv import benchmark, rerun_log, robots
from hmenv.plotting import millitesla

logger = logging.getLogger(__name__)

SWIMMER_TASKS = ("swimmer-parabola", "swimmer-sine")
GRIPPER_TASKS = ("gripper-sine", "gripper-quarter")
NETWORK_TASKS = ("network-1", "network-2", "network-3", "network-4")
STEP_COLORS = ("tab:orange", "tab:blue", "tab:green", "tab:red")


@dataclass
class Settings:
    """One run of the robot experiment."""

    agent: str = "cmaes"
    """Search agent for every single-beam task (``agents.names()``)."""
    seeds: list[int] = field(default_factory=lambda: [0, 1, 2])
    """Seeds per task; the best design over them is used."""
    budget: int | None = None
    """Forward solves per run; None: the tasks' own (the paper's 5000)."""
    network_fields_mt: list[float] = field(default_factory=lambda: [50.0, 100.0, 150.0, 200.0])
    """|B| (mT) along +z of the network's field steps (Fig. 8d)."""
    cells: tuple[int, int] = (2, 2)
    """Cells (n_x, n_z) of the chiral network."""
    network_time_step: float = 4e-6
    """s, explicit time step for the network (its 8.75 mm walls need < 4.04e-6 s)."""
    explicit_network: bool = True
    """Also run the network by the explicit solver and compare."""
    out: str = "results/robots"
    """Output directory."""


def optimise(settings: Settings) -> dict[str, hmenv.Design]:
    """The best design per single-beam task over the seeds (runs stored and resumed)."""
    sweep = benchmark.Settings(
        agents=[settings.agent],
        tasks=[*SWIMMER_TASKS, *GRIPPER_TASKS, *NETWORK_TASKS],
        seeds=list(settings.seeds),
        budget=settings.budget,
        out=str(Path(settings.out) / "search"),
    )
    best = {}
    for record in benchmark.run_sweep(sweep):
        name = record["task"]
        if name not in best or record["best_error"] < best[name]["best_error"]:
            best[name] = record
    return {
        name: hmenv.tasks.make(name).space.decode(np.array(r["best_x"])) for name, r in best.items()
    }


def arm_errors(robot, nodes, beam_targets) -> np.ndarray:
    """(k, n_steps) Eq. 14 of each arm in its beam's frame against its kind's targets."""
    shapes = robot.arm_shapes(nodes)  # (S, k, n + 1, 3)
    targets = np.stack([beam_targets[kind] for kind in robot.arm_kinds], axis=1)
    return hmenv.relative_error(shapes, targets).T


def plot_robot(robot, result, targets, path, title, labels) -> None:
    """PNG of the deformed structure at the end of each field step, targets dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mm = 1e3
    el = robot.structure.elements
    planar = not np.any(robot.structure.nodes[:, 1])
    if planar:
        n = result.n_steps
        fig, axes = plt.subplots(1, n, figsize=(3.6 * n, 3.8), squeeze=False)
        for k, ax in enumerate(axes[0]):
            for shape, style, color in ((targets[k], "--", "0.6"), (result.nodes[k], "-", None)):
                seg = shape[el] * mm
                for s in seg:
                    ax.plot(s[:, 0], s[:, 2], style, color=color or STEP_COLORS[k % 4], lw=1.4)
            ref = robot.structure.nodes[el] * mm
            for s in ref:
                ax.plot(s[:, 0], s[:, 2], ":", color="0.85", lw=0.8)
            ax.set_aspect("equal")
            ax.set_title(labels[k], fontsize=9)
            ax.set_xlabel("x (mm)")
        axes[0, 0].set_ylabel("z (mm)")
    else:
        fig = plt.figure(figsize=(5.0 * result.n_steps, 4.6))
        for k in range(result.n_steps):
            ax = fig.add_subplot(1, result.n_steps, k + 1, projection="3d")
            for shape, style, color in ((targets[k], "--", "0.55"), (result.nodes[k], "-", None)):
                for s in shape[el] * mm:
                    ax.plot(*s.T, style, color=color or STEP_COLORS[k % 4], lw=1.3)
            lo, hi = (result.nodes[k] * mm).min(axis=0), (result.nodes[k] * mm).max(axis=0)
            ax.set_box_aspect(np.maximum(hi - lo, 1.0))
            ax.set_title(labels[k], fontsize=9)
            ax.set_xlabel("x (mm)")
            ax.set_ylabel("y (mm)")
            ax.set_zlabel("z (mm)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _record(out, name, robot, result, targets) -> None:
    rec = rerun_log.open_recording(out / f"{name}.rrd")
    rerun_log.log_morph(rec, robot.structure, robot.design, result, targets, prefix=name)
    rerun_log.close_recording(rec)


def _field_label(b) -> str:
    return "B = (" + ", ".join(f"{v:.1f}" for v in millitesla(b)) + ") mT"


def simulate_robot(name, robot, beam_tasks, out, settings) -> dict:
    """Simulate ``robot`` whole, write its recording and PNG; returns its summary."""
    beam_targets = [t.targets for t in beam_tasks]
    n_steps = robot.design.n_steps
    if beam_targets[0].shape[0] != n_steps:  # the network: its one 30 mT target at every field
        beam_targets = [np.repeat(t, n_steps, axis=0) for t in beam_targets]
    result = hmenv.simulate(robot.structure, robot.design)
    errors = arm_errors(robot, result.nodes, beam_targets)
    targets = robot.targets(beam_targets)
    _record(out, name, robot, result, targets)
    labels = [_field_label(b) for b in robot.design.fields]
    summary = {
        "robot": robot.name,
        "beam_tasks": [t.name for t in beam_tasks],
        "n_nodes": robot.structure.n_nodes,
        "n_elements": robot.structure.n_elements,
        "fields_T": robot.design.fields.tolist(),
        "converged": result.converged.tolist(),
        "jumped": result.jumped.tolist(),
        "arm_kinds": robot.arm_kinds.tolist(),
        "arm_errors": errors.tolist(),
        "kind_mean_error": [errors[robot.arm_kinds == k].mean(axis=0).tolist()
                            for k in range(len(beam_tasks))],
    }  # fmt: skip
    # Each kind's beam alone, as a cantilever under the robot's fields (seen in its frame).
    singles = [hmenv.simulate(t.structure, _beam_design(robot, k)).nodes
               for k, t in enumerate(beam_tasks)]  # fmt: skip
    summary["single_beam_errors"] = [
        hmenv.relative_error(n, t).tolist() for n, t in zip(singles, beam_targets, strict=True)
    ]
    shapes = robot.arm_shapes(result.nodes)
    dev = [np.abs(shapes[:, i] - singles[k]).max() for i, k in enumerate(robot.arm_kinds)]
    summary["max_arm_deviation_from_single_beam_over_L"] = float(max(dev) / beam_tasks[0].length)
    if robot.name == "chiral-network" and settings.explicit_network:
        explicit = hmenv.simulate(
            robot.structure, robot.design, solver="explicit", record_path=False,
            time_step=settings.network_time_step,
        )  # fmt: skip
        dist = np.linalg.norm(explicit.nodes - result.nodes, axis=-1) / beam_tasks[0].length
        summary["explicit_converged"] = explicit.converged.tolist()
        summary["explicit_static_mean_distance_over_L"] = dist.mean(axis=-1).tolist()
        summary["explicit_static_max_distance_over_L"] = dist.max(axis=-1).tolist()
    per_step = (" / ".join(f"{100 * v:.2f}" for v in e) for e in summary["kind_mean_error"])
    title = f"{name}, arm error per field step: " + ", ".join(
        f"{t.name} {e} %" for t, e in zip(beam_tasks, per_step, strict=True)
    )
    plot_robot(robot, result, targets, out / f"{name}.png", title, labels)
    return summary


def _beam_design(robot, kind) -> hmenv.Design:
    """The single-beam design of arm kind ``kind``, back in its beam's frame, with the robot's
    fields seen in that frame."""
    arm = int(np.flatnonzero(robot.arm_kinds == kind)[0])
    q = robot.arm_rotations[arm]
    return hmenv.Design(robot.design.magnetization[robot.arm_elements[arm]] @ q,
                        robot.design.fields @ q)  # fmt: skip


def run(settings: Settings) -> dict:
    """The whole experiment; returns the summary per robot (also in ``<out>/summary.json``)."""
    out = Path(settings.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "settings.json").write_text(json.dumps(dataclasses.asdict(settings), indent=2))
    designs = optimise(settings)
    path = out / "summary.json"
    summary = json.loads(path.read_text()) if path.exists() else {}
    fields = [[0.0, 0.0, b * 1e-3] for b in settings.network_fields_mt]
    builders = {
        **{f"swimmer-{t.split('-')[1]}": (lambda t=t: robots.swimmer(designs[t]), [t])
           for t in SWIMMER_TASKS},
        **{f"gripper-{t.split('-')[1]}": (lambda t=t: robots.gripper(designs[t]), [t])
           for t in GRIPPER_TASKS},
        "chiral-network": (
            lambda: robots.chiral_network([designs[t] for t in NETWORK_TASKS], fields=fields,
                                          cells=tuple(settings.cells)),
            list(NETWORK_TASKS),
        ),
    }  # fmt: skip
    for name, (build, task_names) in builders.items():
        done = name in summary and all((out / f"{name}{x}").exists() for x in (".png", ".rrd"))
        if done:
            logger.info("%s: done, skipped", name)
            continue
        beam_tasks = [hmenv.tasks.make(t) for t in task_names]
        summary[name] = simulate_robot(name, build(), beam_tasks, out, settings)
        summary[name]["beam_design_errors"] = [
            float(t.evaluate(t.space.encode(designs[t.name])[None])[0]) for t in beam_tasks
        ]
        path.write_text(json.dumps(summary, indent=2))
        logger.info("%s: %s", name, summary[name]["kind_mean_error"])
    return summary


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--agent", default="cmaes")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--budget", type=int, default=None, help="solves per run (task's own)")
    p.add_argument("--out", default="results/robots")
    p.add_argument("--no-explicit", action="store_true", help="skip the explicit network run")
    p.add_argument(
        "--quick", action="store_true", help="300 solves, seed 0, no explicit run (smoke test)"
    )
    return p


def settings_from_args(argv=None) -> Settings:
    args = parser().parse_args(argv)
    settings = Settings(
        agent=args.agent, seeds=args.seeds, budget=args.budget, out=args.out,
        explicit_network=not args.no_explicit,
    )  # fmt: skip
    if args.quick:
        settings = dataclasses.replace(settings, seeds=[0], budget=300, explicit_network=False)
    return settings


def main(argv=None) -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    summary = run(settings_from_args(argv))
    for name, s in summary.items():
        errors = ", ".join(f"{100 * np.sum(e):.2f} %" for e in s["kind_mean_error"])
        logger.info("%-16s arm errors (Eq. 17 per kind): %s", name, errors)


if __name__ == "__main__":
    main()
