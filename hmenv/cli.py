"""The ``hmenv`` command: list tasks, run a design search, replay or re-solve a design file.

    hmenv tasks
    hmenv design TASK --agent NAME --budget N --seed S [--rrd PATH] [--out DIR]
    hmenv replay DESIGN.json [--solver explicit] [--rrd PATH]
    hmenv simulate DESIGN.json [--solver explicit]
    hmenv benchmark [--suite planted-v1] --agents ... --seeds ... [--out DIR]
    hmenv report RESULTS --out DIR [--race TASK]

Design files are described in :mod:`hmenv.designio`. A bad design file exits with code 2 and
its message on stderr.
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import sys
from pathlib import Path

from . import spaces, tasks
from .designio import load_task_design, save_design, write_magnetization_table
from .physics.simulate import SOLVERS, simulate

EXIT_BAD_INPUT = 2
EXIT_UNAVAILABLE = 1


class CommandError(Exception):
    """A failure reported as ``hmenv: error: ...`` on stderr with ``code`` as the exit code."""

    def __init__(self, message, code=EXIT_BAD_INPUT):
        super().__init__(message)
        self.code = code


# --- describing tasks -----------------------------------------------------------------------


def _vec(v, scale=1.0) -> str:
    return "(" + ", ".join(f"{scale * c + 0.0:g}" for c in v) + ")"  # + 0.0: no "-0"


def _ka(values) -> str:
    return ", ".join(f"{v / 1e3:g}" for v in values)


def describe_domain(domain) -> str:
    """One line on a per-segment magnetization domain, in kA/m."""
    if isinstance(domain, spaces.Continuous):
        bounds = _ka([domain.low, domain.high])
        return f"continuous M in [{bounds}] kA/m along {_vec(domain.direction)}"
    if isinstance(domain, spaces.Discrete):
        return f"discrete M in {{{_ka(domain.values)}}} kA/m along {_vec(domain.direction)}"
    if isinstance(domain, spaces.Hybrid):
        return f"hybrid |M| in {{{_ka(domain.magnitudes)}}} kA/m, θᴹ in [0°, 360°) in x-z"
    return f"free 3-D |M| in [0, {domain.high / 1e3:g}] kA/m, any direction"


def describe_field(spec) -> str:
    """One line on a field-step spec, in mT."""
    if isinstance(spec, spaces.FixedField):
        return f"fixed {_vec(spec.field, 1e3)} mT"
    if isinstance(spec, spaces.FieldAlong):
        return f"B in [{1e3 * spec.low:g}, {1e3 * spec.high:g}] mT along {_vec(spec.direction)}"
    return f"|B| in [0, {1e3 * spec.high:g}] mT, any direction"


def _tasks(args) -> int:
    for name in tasks.names():
        task = tasks.make(name)
        sp = task.space
        published = (
            "" if task.published_error is None else f", paper {100 * task.published_error:.2f} %"
        )
        print(f"{name}: {sp.n_steps} step(s), d = {sp.dimension}{published}")
        graded = ", graded G (Eq. 15)" if sp.graded else ""
        print(f"  domain: {describe_domain(sp.magnetization)}, {sp.n_segments} segments{graded}")
        for k, spec in enumerate(sp.fields):
            print(f"  field {k + 1}: {describe_field(spec)}")
        if args.verbose:
            print(f"  {task.description}")
    return 0


# --- design ---------------------------------------------------------------------------------


def _hyperparameter(text) -> tuple[str, object]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value


def _int_at_least(low):
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < low:
            raise argparse.ArgumentTypeError(f"expected an int >= {low}, got {text!r}")
        return value

    return parse


def _import(module, what):
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise CommandError(f"{what} is not available ({exc})", EXIT_UNAVAILABLE) from None


def write_shapes_png(path, task, info) -> Path:
    """PNG of the target (dashed) against the achieved shape (solid) of each step, in mm.

    ``info``: a step info of :meth:`hmenv.tasks.Task.evaluate_one`.
    """
    from matplotlib.image import imsave

    from .envs.hardmag import render_frame

    imsave(path, render_frame(task, task.targets, info))
    return Path(path)


def _design(args) -> int:
    from tqdm import tqdm

    from . import rerun_log

    agents = _import("agents", "the agents package")
    task = tasks.make(args.task)
    params = dict(args.param)
    try:
        agent = agents.make(args.agent, **params)
    except (ImportError, KeyError, TypeError, ValueError) as exc:  # ImportError: an extra
        raise CommandError(f"agent: {exc}") from None
    out = Path(args.out or f"results/{task.name}-{args.agent}-seed{args.seed}")
    out.mkdir(parents=True, exist_ok=True)
    rrd = Path(args.rrd) if args.rrd else out / "search.rrd"
    rec = rerun_log.open_recording(rrd, spawn=args.spawn, serve=args.serve)
    recorder = rerun_log.SearchRecorder(rec, task)
    with tqdm(total=args.budget, unit="solve", desc=f"{args.agent} on {task.name}") as bar:

        def callback(generation, X, errors, state=None):
            recorder(generation, X, errors, state)
            bar.update(len(errors))
            bar.set_postfix(best=f"{100 * recorder.best_error:.3g} %", refresh=False)

        run = agent.run(task, budget=args.budget, seed=args.seed, callback=callback)
    recorder.close()
    design = run.best_design
    error, info = task.evaluate_one(run.best_x)
    rerun_log.log_morph(rec, task.structure, design, simulate(task.structure, design), task.targets)
    files = {
        "design": save_design(
            out / "design.json",
            task.name,
            design,
            error=error,
            step_errors=info["step_errors"],
            converged=info["converged"],
            agent=args.agent,
            hyperparameters=params,
            seed=args.seed,
            budget=args.budget,
            n_evaluations=run.n_evaluations,
            search_best_error=run.best_error,
            x=run.best_x,
        ),
        "magnetization table": write_magnetization_table(out / "magnetization.csv", task, design),
        "shapes": write_shapes_png(out / "shapes.png", task, info),
        "recording": rrd,
    }
    print(f"{task.name}: best error {100 * error:.3f} % after {run.n_evaluations} solves")
    for what, path in files.items():
        print(f"  {what}: {path}")
    _finish(rec, args.serve)
    return 0


def _finish(rec, serving) -> None:
    """Close ``rec``; while serving from a terminal, first wait for Enter."""
    from . import rerun_log

    if serving and sys.stdin.isatty():
        input("Serving the recording; press Enter to stop. ")
    rerun_log.close_recording(rec)


# --- design files ---------------------------------------------------------------------------


def _load(path):
    try:
        return load_task_design(path)
    except (ValueError, OSError) as exc:
        raise CommandError(f"{path}: {exc}") from None


def _replay(args) -> int:
    from . import rerun_log

    task, design, _ = _load(args.design)
    result = simulate(task.structure, design, solver=args.solver)
    rrd = Path(args.rrd) if args.rrd else Path(args.design).with_suffix(".rrd")
    rec = rerun_log.open_recording(rrd, spawn=args.spawn, serve=args.serve)
    frames = rerun_log.log_morph(rec, task.structure, design, result, task.targets)
    print(f"{task.name}: {frames} frames ({args.solver} solver) written to {rrd}")
    _finish(rec, args.serve)
    return 0


def _simulate(args) -> int:
    task, design, _ = _load(args.design)
    result = simulate(task.structure, design, solver=args.solver, record_path=False)
    sc = tasks.score(result.nodes[None], result.converged[None], task.targets, task.length)
    print(f"{task.name} ({args.solver} solver)")
    print("step  B (mT)                  error %  converged  stable  iterations  residual")
    for k in range(result.n_steps):
        reason = f"  {result.reason[k]}" if result.reason[k] else ""
        print(
            f"{k + 1:>4}  {_vec(design.fields[k], 1e3):<22}  {100 * sc.step_errors[0, k]:>7.3f}"
            f"  {str(bool(result.converged[k])):>9}  {str(bool(result.stable[k])):>6}"
            f"  {int(result.iterations[k]):>10}  {result.residual[k]:>8.2e}{reason}"
        )
    print(f"total error (Eq. 17, non-converged steps penalised): {100 * sc.error[0]:.3f} %")
    return 0


# --- benchmark and report --------------------------------------------------------------------


class _OneLineParser(argparse.ArgumentParser):
    """A parser whose mistakes raise :class:`CommandError` (one line, exit code 2)."""

    def error(self, message):
        raise CommandError(message)


def _json_object(text):
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"expected JSON, got {text!r} ({exc})") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object, got {text!r}")
    return value


def benchmark_parser() -> argparse.ArgumentParser:
    p = _OneLineParser(
        prog="hmenv benchmark",
        description="Run agents x tasks x seeds at a budget into OUT/runs.jsonl (resumable: a "
        "sweep started again skips the runs already there), then write OUT/summary.md and "
        "convergence figures. Tasks: paper tasks (--tasks), or a suite's instances (--suite).",
    )
    p.add_argument("--agents", nargs="+", default=["ga", "pso", "sa"], help="agent names")
    p.add_argument("--suite", help="a suite of planted instances, e.g. planted-v1")
    p.add_argument(
        "--tasks", nargs="+", default=None, help="paper tasks (default table3), or instances"
    )
    p.add_argument("--seeds", nargs="+", type=_int_at_least(0), default=[0, 1, 2])
    p.add_argument(
        "--budget", type=_int_at_least(1), default=None, help="solves per run (task's own)"
    )
    p.add_argument("--out", default="results/bench", help="output directory")
    p.add_argument("--workers", type=_int_at_least(1), default=1, help="local processes or CPUs")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--address", default=None, help="Ray cluster address")
    p.add_argument(
        "--hyperparameters",
        type=_json_object,
        default={},
        help='JSON per agent, e.g. \'{"pso": {"v_max": 0.2}}\'',
    )
    return p


def benchmark_settings(argv):
    """:class:`hmenv.benchmark.Settings` from ``hmenv benchmark`` arguments; mistakes raise
    :class:`CommandError`."""
    from .benchmark import Settings, runner

    args = vars(benchmark_parser().parse_args(argv))
    if args["tasks"] is None:
        args["tasks"] = [] if args["suite"] else ["table3"]
    try:
        settings = Settings(**args)
        if settings.backend == "ray":
            runner.make_backend(settings)  # imports Ray
    except (ImportError, ValueError) as exc:  # ImportError: an extra (rl, dist)
        raise CommandError(str(exc)) from None
    return settings


def _benchmark(argv) -> int:
    from .benchmark import SweepLockedError, run_sweep

    settings = benchmark_settings(argv)
    try:
        run_sweep(settings)
    except (SweepLockedError, ValueError) as exc:
        raise CommandError(str(exc)) from None
    print((Path(settings.out) / "summary.md").read_text(), end="")
    print(f"runs: {Path(settings.out) / 'runs.jsonl'}", file=sys.stderr)
    return 0


def report_parser() -> argparse.ArgumentParser:
    p = _OneLineParser(
        prog="hmenv report",
        description="Offline report of a sweep: ERT per agent and class, runtime ECDF PNGs, "
        "the fight matrix (OUT/report.md) and one CSV row per run (OUT/runs.csv).",
    )
    p.add_argument("results", help="a sweep folder (hmenv benchmark --out) or its runs.jsonl")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument(
        "--race",
        metavar="TASK",
        help="also run the recorded runs of TASK again into OUT/race-TASK.rrd (Rerun)",
    )
    return p


def _report(argv) -> int:
    from .benchmark import load_records, race, write_report

    args = report_parser().parse_args(argv)
    try:
        records = load_records(args.results)
        files = write_report(records, args.out)
        if args.race:
            files["race"] = race.record_race(
                records, args.race, Path(args.out) / f"race-{args.race}.rrd"
            )
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    print(files["report"].read_text(), end="")
    for what, path in files.items():
        print(f"  {what}: {path}")
    return 0


# --- the parser -----------------------------------------------------------------------------


def _design_file_arguments(p):
    """The design file and the forward solver, for the commands that solve a design file."""
    p.add_argument("design", help="a design file (hmenv design writes OUT/design.json)")
    p.add_argument("--solver", choices=SOLVERS, default="static", help="forward solver")


def _viewer_options(parser) -> None:
    live = parser.add_mutually_exclusive_group()
    live.add_argument(
        "--spawn", action="store_true", help="also stream to a new Rerun Viewer (needs a display)"
    )
    live.add_argument(
        "--serve",
        action="store_true",
        help="also serve the recording over gRPC on port 9876 while the command runs "
        "(from a terminal it waits for Enter at the end)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hmenv", description="Inverse design of hard-magnetic soft beams."
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("tasks", help="list the tasks with their domains and fields")
    p.add_argument("-v", "--verbose", action="store_true", help="also print each description")
    p.set_defaults(func=_tasks)

    p = sub.add_parser(
        "design",
        help="search a task for its best design; write it, its table, a PNG and a recording",
        description="Run a search with a progress bar and write OUT/design.json (SI units), "
        "OUT/magnetization.csv (per segment, for fabrication), OUT/shapes.png (target against "
        "achieved shape per step) and the Rerun recording.",
    )
    p.add_argument("task", choices=tasks.names(), metavar="TASK", help="a task from `hmenv tasks`")
    p.add_argument("--agent", required=True, help="search agent name (agents.make), e.g. pso")
    p.add_argument(
        "--budget", type=_int_at_least(1), default=tasks.PAPER_BUDGET, help="forward solves"
    )
    p.add_argument("--seed", type=_int_at_least(0), default=0, help="random seed")
    p.add_argument(
        "-p",
        "--param",
        type=_hyperparameter,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="agent hyperparameter (VALUE read as JSON, else as a string); repeatable",
    )
    p.add_argument("--out", help="output directory (default results/TASK-AGENT-seedSEED)")
    p.add_argument("--rrd", help="recording file (default OUT/search.rrd)")
    _viewer_options(p)
    p.set_defaults(func=_design)

    p = sub.add_parser(
        "replay",
        help="replay a design file's morphing sequence into a Rerun recording",
        description="Solve a design file with its path and record the morphing sequence.",
    )
    _design_file_arguments(p)
    p.add_argument("--rrd", help="recording file (default: the design file with .rrd)")
    _viewer_options(p)
    p.set_defaults(func=_replay)

    p = sub.add_parser(
        "simulate",
        help="one forward solve of a design file; print the per-step errors",
        description="Solve a design file and print each step's error and convergence.",
    )
    _design_file_arguments(p)
    p.set_defaults(func=_simulate)

    # Listed for the help text only: main() hands "benchmark ..." and "report ..." to their
    # own parsers.
    sub.add_parser("benchmark", help="run a resumable sweep of agents x tasks x seeds")
    sub.add_parser("report", help="ERT, runtime ECDFs and a fight matrix of a sweep (offline)")
    return parser


def main(argv=None) -> int:
    """Run the ``hmenv`` command with ``argv`` (default ``sys.argv[1:]``); returns the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] in (["benchmark"], ["report"]):
        command, args = {"benchmark": _benchmark, "report": _report}[argv[0]], argv[1:]
    else:
        args = build_parser().parse_args(argv)
        command = args.func
    log = logging.getLogger("hmenv")
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("hmenv: %(levelname)s: %(message)s"))
    level = log.level
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    try:
        return command(args)
    except CommandError as exc:
        print(f"hmenv: error: {exc}", file=sys.stderr)
        return exc.code
    finally:
        log.removeHandler(handler)
        log.setLevel(level)


if __name__ == "__main__":
    sys.exit(main())
