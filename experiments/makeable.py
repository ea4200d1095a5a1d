"""Designed to be made: searches scored as the magnetising template makes the beam (issue 38).

    python -m experiments.makeable [--budget 5000] [--seeds 0 1 2] [--agents inverse cmaes]
        [--tasks table3 swimmer-parabola swimmer-sine] [--fillet-length MM] [--out DIR]
        [--robust SIGMA_DEG [--robust-draws 16]] [--process template|bonded]

Each (task, agent, seed) searches the makeable task (``Task(fabrication=Fabrication(...))``:
``--process``, default the template: strain limit 0.5, the fillet of ``--fillet-length``,
default half the shortest segment; bonded: made as designed), saves its design file (with its
fabrication settings) and evaluates the design as ``hmenv export`` does: the template or the
bonded strips of the design file's settings (:func:`hmenv.fabrication.plan.made_by`), the
beam's as-made error, the template's feasibility and peak strain, and the design's error as
designed, and the export's Monte Carlo of the beam as made (σ = 5° on every segment's angle,
200 draws, seed 0). With ``--robust`` the search minimises the mean error under N(0, SIGMA²)
angle errors (:class:`hmenv.robust.RobustTask`, ``--robust-draws`` draws; the budget counts
evaluations). One JSON row per run goes to ``OUT/runs.jsonl`` as it finishes (a rerun skips
the runs already there, and adds the Monte Carlo to rows without it); the table of medians
over seeds is printed at the end, and the better of the two agents per task beside the goal.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from hmenv import agents, tasks
from hmenv.designio import load_task_design, save_design
from hmenv.fabrication import made_monte_carlo, segment_table
from hmenv.fabrication.plan import made_by, made_error, magnetised
from hmenv.makeable import PROCESSES, Fabrication
from hmenv.robust import RobustTask

#: The Monte Carlo of each design: σ (degrees) and draws, as ``hmenv export`` runs it.
MC_SIGMA_DEG, MC_DRAWS = 5.0, 200

#: The issue's goals, error as made (fraction).
GOALS = {"table3": 0.006, "swimmer-parabola": 0.020, "swimmer-sine": 0.025}


def exported(path: Path) -> dict:
    """The design file at ``path`` evaluated as ``hmenv export`` evaluates it: its template or
    bonded strips from the file's fabrication settings, the as-made error, the template's
    feasibility and peak strain (a bonded beam: feasible, None), and the design's error as
    designed."""
    task, design, _ = load_task_design(path)
    made = task.fabrication
    assert made is not None
    designed = dataclasses.replace(task, fabrication=None)
    table = segment_table(designed, design)
    template, strips = made_by(table, made)
    as_made = magnetised(designed, table, template, strips)[1]
    mc = made_monte_carlo(designed, design, as_made, [np.radians(MC_SIGMA_DEG)], MC_DRAWS)[0]
    return {
        "mc_mean": float(mc.mean()),
        "mc_p90": float(np.percentile(mc, 90)),
        "as_made_error": made_error(designed, design, as_made),
        "design_error": designed.solve(design, record_path=False).error,
        "feasible": template is None or template.feasible,
        "peak_strain": None if template is None else template.peak_strain,
        "fillet_length_mm": None if template is None else 1e3 * template.fillet_length,
    }


def run_one(name, agent_name, seed, budget, made: Fabrication, robust, out: Path) -> dict:
    task = tasks.make(name, fabrication=made)
    sigma, draws = robust
    searched = task if sigma is None else RobustTask(task, np.radians(sigma), draws)
    start = time.perf_counter()
    run = agents.make(agent_name).run(searched, budget=budget, seed=seed)
    wall = time.perf_counter() - start
    design = task.space.decode(run.best_x)
    folder = out / _folder({"task": name, "agent": agent_name, "seed": seed,
                            "robust_sigma_deg": sigma, "process": made.process})  # fmt: skip
    folder.mkdir(parents=True, exist_ok=True)
    path = save_design(
        folder / "design.json",
        task.name,
        design,
        fabrication=task.fabrication,
        error=run.best_error,
        agent=agent_name,
        seed=seed,
        budget=budget,
        x=run.best_x,
    )
    return {
        "task": name,
        "agent": agent_name,
        "seed": seed,
        "process": made.process,
        "budget": budget,
        "robust_sigma_deg": sigma,
        "robust_draws": None if sigma is None else draws,
        "in_loop_error": run.best_error,
        "n_evaluations": run.n_evaluations,
        "wall_s": wall,
        **exported(path),
    }


def table(rows: list[dict], task_names, agent_names) -> str:
    """The medians over seeds, per task, agent and process, and the better agent of each
    process beside the goal."""
    lines = [
        "| task | agent | process | seeds | median error as made | median as designed | "
        f"feasible | median peak strain | median MC mean, σ = {MC_SIGMA_DEG:g}° | goal | met |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name in task_names:
        for process in PROCESSES:
            lines += _task_rows(rows, name, process, agent_names)
    return "\n".join(lines)


def _task_rows(rows: list[dict], name: str, process: str, agent_names) -> list[str]:
    """The table's lines of task ``name`` made by ``process``, one per agent and the better."""
    lines, best = [], None
    goal = GOALS.get(name)
    for agent_name in agent_names:
        sel = [
            r for r in rows if (r["task"], r["agent"], _process(r)) == (name, agent_name, process)
        ]
        if not sel:
            continue
        made = float(np.median([r["as_made_error"] for r in sel]))
        designed = float(np.median([r["design_error"] for r in sel]))
        strains = [r["peak_strain"] for r in sel if r["peak_strain"] is not None]
        strain = f"{np.median(strains):.3f}" if strains else "—"
        mc = float(np.median([r["mc_mean"] for r in sel]))
        feasible = sum(r["feasible"] for r in sel)
        met = "" if goal is None else ("yes" if made <= goal else "no")
        lines.append(
            f"| {name} | {agent_name} | {process} | {len(sel)} | {100 * made:.2f} % | "
            f"{100 * designed:.2f} % | {feasible}/{len(sel)} | {strain} | {100 * mc:.2f} % | "
            f"{'' if goal is None else f'{100 * goal:.1f} %'} | {met} |"
        )
        best = made if best is None else min(best, made)
    if best is not None and goal is not None:
        met = "yes" if best <= goal else "no"
        lines.append(
            f"| {name} | **better of the two** | {process} | | **{100 * best:.2f} %** | | | | | "
            f"{100 * goal:.1f} % | **{met}** |"
        )
    return lines


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--budget", type=int, default=5000)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--agents", nargs="+", default=["inverse", "cmaes"])
    p.add_argument("--tasks", nargs="+", default=list(GOALS))
    p.add_argument("--process", choices=PROCESSES, default="template")
    p.add_argument("--fillet-length", type=float, help="mm (default half the shortest segment)")
    p.add_argument("--robust", type=float, metavar="SIGMA_DEG", help="robust search, σ (deg)")
    p.add_argument("--robust-draws", type=int, default=16)
    p.add_argument("--out", default="results/makeable")
    args = p.parse_args(argv)
    robust = (args.robust, args.robust_draws)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    log = out / "runs.jsonl"
    rows = [json.loads(line) for line in log.read_text().splitlines()] if log.exists() else []
    fillet = None if args.fillet_length is None else 1e-3 * args.fillet_length
    made = Fabrication(process=args.process, fillet_length=fillet)
    for seed in args.seeds:  # every task and agent once before the next seed
        for name in args.tasks:
            for agent_name in args.agents:
                key = (name, agent_name, seed, args.budget, args.robust, args.process)
                if any(_key(r) == key for r in rows):
                    continue
                row = run_one(name, agent_name, seed, args.budget, made, robust, out)
                rows.append(row)
                with log.open("a") as f:
                    f.write(json.dumps(row) + "\n")
                print(
                    f"{name} {agent_name} seed {seed}: in loop {100 * row['in_loop_error']:.3f} %, "
                    f"exported as made {100 * row['as_made_error']:.3f} % "
                    f"({_made_how(row)}), as designed {100 * row['design_error']:.3f} %, "
                    f"{row['wall_s']:.0f} s",
                    flush=True,
                )
    for r in rows:  # rows of an earlier version of this script: the Monte Carlo added
        if "mc_mean" not in r:
            r.update(exported(out / _folder(r) / "design.json"))
    log.write_text("".join(json.dumps(r) + "\n" for r in rows))
    done = [
        r for r in rows if (r["budget"], r.get("robust_sigma_deg")) == (args.budget, args.robust)
    ]
    print(table(done, args.tasks, args.agents))


def _process(row: dict) -> str:
    """The row's process (the template for a row of an earlier version of this script)."""
    return row.get("process", "template")


def _made_how(row: dict) -> str:
    """How the row's beam is made: the template's feasibility and peak strain, or bonded."""
    if row["peak_strain"] is None:
        return "bonded"
    feasible = "feasible" if row["feasible"] else "INFEASIBLE"
    return f"{feasible}, peak strain {row['peak_strain']:.3f}"


def _key(row: dict) -> tuple:
    return (row["task"], row["agent"], row["seed"], row["budget"], row.get("robust_sigma_deg"),
            _process(row))  # fmt: skip


def _folder(row: dict) -> str:
    sigma = row.get("robust_sigma_deg")
    return (
        f"{row['task']}-{row['agent']}-seed{row['seed']}"
        + ("" if sigma is None else f"-robust{sigma:g}")
        + ("" if _process(row) == "template" else f"-{_process(row)}")
    )


if __name__ == "__main__":
    main()
