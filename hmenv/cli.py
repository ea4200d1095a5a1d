"""The ``hmenv`` command: list tasks, run a design search, replay or re-solve a design file.

    hmenv tasks
    hmenv design TASK --agent NAME --budget N --seed S [--init PATH] [--rrd PATH] [--out DIR]
    hmenv replay DESIGN.json [--solver explicit [--time-step DT]] [--rrd PATH]
    hmenv simulate DESIGN.json [--solver explicit [--time-step DT]]
    hmenv export DESIGN.json [--out DIR]
    hmenv benchmark [--suite planted-v1] --agents ... --seeds ... [--out DIR]
    hmenv report RESULTS --out DIR [--race TASK]
    hmenv --version

Design files are described in :mod:`hmenv.designio`. Exit codes: 0 done, 2 a command-line
mistake or a bad file (one line on stderr), 1 a missing optional package, 130 interrupted
(Ctrl-C), 143 terminated (SIGTERM), 129 hung up (SIGHUP); on any of the three ``hmenv design``
first writes the best design so far. Every file is written atomically (:mod:`hmenv.atomic`),
and an ``--out`` folder is locked while a command writes into it (:mod:`hmenv.folderlock`).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import importlib
import json
import logging
import math
import os
import re
import signal
import sys
import threading
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any, NoReturn

from ._startup import EXIT_INTERRUPTED, start_up

with start_up():  # Ctrl-C while the command starts up: one line, no traceback
    import numpy as np

    from . import atomic, taskfile, tasks
    from ._version import __version__
    from .describe import vector
    from .designio import load_task_design, save_design, write_magnetization_table
    from .folderlock import FolderLock, FolderLockedError
    from .makeable import PROCESSES, TEMPLATE_ONLY, Fabrication, longest_fillet
    from .physics.compilecache import KERNEL_GROUPS, compile_jobs
    from .physics.explicit import ExplicitOptions
    from .physics.simulate import SOLVERS
    from .physics.static import SYMMETRIES
    from .physics.warmup import compile_groups, warm_up
    from .plotting import write_shapes_png
    from .validation import RANGES, bounded, reduced_angle

EXIT_BAD_INPUT = 2
EXIT_UNAVAILABLE = 1
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE: the reader went away (``hmenv tasks | head``)
#: The signals handled as Ctrl-C is while a command runs (exit code 128 + the signal).
STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


class CommandError(Exception):
    """A failure reported as ``hmenv: error: ...`` on stderr with ``code`` as the exit code."""

    def __init__(self, message: str, code: int = EXIT_BAD_INPUT):
        super().__init__(message)
        self.code = code


class Stopped(KeyboardInterrupt):
    """A signal of :data:`STOP_SIGNALS`, raised where Ctrl-C raises KeyboardInterrupt (so
    every ``except KeyboardInterrupt`` takes it too); ``code``: 128 + the signal."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.code = 128 + signum


def _exit_code(interrupt: KeyboardInterrupt) -> int:
    """130 for Ctrl-C, 128 + the signal for a :class:`Stopped`."""
    return interrupt.code if isinstance(interrupt, Stopped) else EXIT_INTERRUPTED


def _signal_name(interrupt: KeyboardInterrupt) -> str:
    """`` (SIGTERM)`` for a :class:`Stopped`, nothing for Ctrl-C."""
    return f" ({interrupt})" if isinstance(interrupt, Stopped) else ""


@contextlib.contextmanager
def _stop_signals_interrupt() -> Iterator[None]:
    """While the block runs (in the main thread), the first of :data:`STOP_SIGNALS` raises
    :class:`Stopped` and later ones are ignored, so that what it interrupts can save; the
    previous handlers are restored after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    raised: list[int] = []

    def handler(signum, frame):
        if not raised:
            raised.append(signum)
            raise Stopped(signum)

    previous = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def _check_outputs(inputs: Iterable[str | os.PathLike[str]], outputs: Sequence[Path]) -> None:
    """CommandError unless every output path differs from every input file and from the
    other outputs (a path equal to another after resolving links counts as the same)."""
    seen = {Path(p).resolve(): f"the input file {p}" for p in inputs}
    for path in outputs:
        key = path.resolve()
        if key in seen:
            raise CommandError(f"{path}: is also {seen[key]}; give another output path")
        seen[key] = f"the output {path}"


#: A negative number, also in exponent form (argparse's own test misses "-4.5e1" and takes it
#: for an option).
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose mistakes are one line on stderr and exit code 2, and which
    reads "-4.5e1" as a number."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


# --- tasks ---------------------------------------------------------------------------------


def _tasks(args) -> int:
    if args.action == "show":
        return _show_task(args)
    for name in tasks.names():
        task = tasks.make(name)
        published = (
            "" if task.published_error is None else f", paper {100 * task.published_error:.2f} %"
        )
        _print_task(task, published, args.verbose)
    return 0


def _print_task(task: tasks.Task, extra: str, description: bool) -> None:
    """A task's lines of ``hmenv tasks``: its steps, dimension (and ``extra``), domain and
    field specs, and with ``description`` its description."""
    sp = task.space
    print(f"{task.name}: {sp.n_steps} step(s), d = {sp.dimension}{extra}")
    graded = ", graded G (Eq. 15)" if sp.graded else ""
    print(f"  domain: {sp.magnetization.describe()}, {sp.n_segments} segments{graded}")
    for k, spec in enumerate(sp.fields):
        print(f"  field {k + 1}: {spec.describe()}")
    if description and task.description:
        print(f"  {task.description}")


def _show_task(args) -> int:
    """``hmenv tasks show NAME [--toml]``: one task, as the listing gives it or as a task file."""
    if args.name is None:
        raise CommandError("tasks show: give a task name or a task file")
    task = _make_task(args.name)
    if args.toml:
        print(taskfile.dumps(task), end="")
        return 0
    extra = (
        f", {task.structure.n_elements} elements, budget {task.budget}, symmetry {task.symmetry}"
    )
    _print_task(task, extra, description=True)
    return 0


def _task_argument(text: str) -> str:
    """A registered task name or a task file's path (argparse type)."""
    if tasks.is_task_file(text) or text in tasks.names():
        return text
    raise argparse.ArgumentTypeError(
        f"unknown task {text!r}: a name from `hmenv tasks`, or a task file (.toml)"
    )


def _make_task(name: str, **overrides: Any) -> tasks.Task:
    """The task ``name`` (registered, or a task file), or a CommandError saying why not."""
    try:
        return tasks.make(name, **overrides)
    except ValueError as exc:
        raise CommandError(str(exc)) from None


# --- design ---------------------------------------------------------------------------------


def _hyperparameter(text) -> tuple[str, object]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value
    except RecursionError:
        raise argparse.ArgumentTypeError(f"{key}: value nested too deeply") from None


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


def _design(args) -> int:
    from . import rerun_log

    overrides = {"symmetry": args.symmetry}
    task = _makeable(_make_task(args.task, **overrides), args)  # bad input before the imports
    agents = _import("hmenv.agents", "the agents package")
    params = dict(args.param)
    if args.init is not None:
        if "x0" in params:
            raise CommandError("--init, --param x0: give one warm start, not both")
        params["x0"] = _warm_start(args.init, task).tolist()
    try:  # every setting checked here, for this run, before any solve
        agent = agents.make(
            args.agent, budget=args.budget, dimension=task.dimension, force=args.force, **params
        )
    except ImportError as exc:  # an agent of an extra that is not installed (rl: ppo, sac)
        raise CommandError(f"agent: {exc}", EXIT_UNAVAILABLE) from None
    except (KeyError, TypeError, ValueError) as exc:
        raise CommandError(f"agent: {exc}") from None
    out = Path(args.out or f"results/{task.name}-{args.agent}-seed{args.seed}")
    rrd = Path(args.rrd) if args.rrd else out / "search.rrd"
    inputs = [args.task] if tasks.is_task_file(args.task) else []
    inputs += [] if args.init is None else [args.init]
    _check_outputs(
        inputs, [out / "design.json", out / "magnetization.csv", out / "shapes.png", rrd]
    )
    with FolderLock(out):
        rec = rerun_log.open_recording(rrd, spawn=args.spawn, serve=args.serve)
        try:
            code, wrote = _search_and_save(args, agent, task, params, overrides, out, rrd, rec)
        except BaseException:
            _finish(rec, False, keep=False)
            raise
        _finish(rec, args.serve and code == 0, keep=wrote)
    return code


def _warm_start(path: str, task: tasks.Task) -> np.ndarray:
    """The warm start x0 (d,) of ``--init PATH``: the design of a design file, encoded in
    ``task``'s space, or, from a folder with ``designer.json``, the amortised designer's
    proposal for ``task``'s targets; CommandError if the file is another task's."""
    if Path(path).is_dir():
        if not (Path(path) / "designer.json").is_file():
            raise CommandError(
                f"--init {path}: expected a design file or a designer's folder (designer.json)"
            )
        amortized = _import("hmenv.amortized", "the amortised designer")
        try:
            return np.asarray(amortized.load(path).propose(task.targets[None]), float)[0]
        except ImportError as exc:  # its network's extra
            raise CommandError(f"--init {path}: {exc}", EXIT_UNAVAILABLE) from None
        except (ValueError, OSError) as exc:
            raise CommandError(f"--init {path}: {exc}") from None
    mine, design, _ = _load(path, "--init ")
    if (
        mine.name != task.name
        or not np.array_equal(mine.targets, task.targets)
        or not np.array_equal(mine.space.levels, task.space.levels)
    ):
        raise CommandError(
            f"--init {path}: a design for task {mine.name!r} ({mine.dimension} coordinates), "
            f"not for this {task.name!r} ({task.dimension})"
        )
    return task.space.encode(design)


def _makeable(task: tasks.Task, args) -> tasks.Task:
    """``task`` made makeable by ``--makeable`` (or a task file's ``[fabrication]``), with
    ``--process``, ``--strain-limit`` and ``--fillet-length`` over its settings."""
    given = {
        "process": args.process,
        "strain_limit": args.strain_limit,
        "fillet_length": args.fillet_length,
    }
    given = {k: v for k, v in given.items() if v is not None}
    if not args.makeable and task.fabrication is None:
        if given:
            option = "--" + next(iter(given)).replace("_", "-")
            raise CommandError(f"{option}: needs --makeable (or a task file's [fabrication])")
        return task
    if "fillet_length" in given:
        given["fillet_length"] *= 1e-3
    made = task.fabrication or Fabrication()
    _template_only(args, args.process or made.process)
    try:
        return dataclasses.replace(task, fabrication=made.replaced(**given))
    except ValueError as exc:
        raise CommandError(str(exc)) from None


def _template_only(args, process: str) -> None:
    """CommandError naming ``--fillet-length`` or ``--strain-limit`` if given for a
    ``process`` that bends no template."""
    for name in TEMPLATE_ONLY:
        if process != "template" and getattr(args, name) is not None:
            option = "--" + name.replace("_", "-")
            raise CommandError(f"{option}: applies to --process template only, not {process}")


def _robust(task: tasks.Task, args):
    """The task the agent searches: ``task``, or its :class:`hmenv.robust.RobustTask` with
    ``--robust``."""
    if args.robust is None:
        return task
    from .robust import RobustTask

    return RobustTask(task, math.radians(args.robust), args.robust_draws)


def _search_and_save(args, agent, task, params, overrides, out, rrd, rec) -> tuple[int, bool]:
    """Run the search of ``hmenv design`` with the agent's hyperparameters ``params`` (as
    given; x0 the warm start of ``--init``) and write its files; (exit code, whether it wrote
    them). An interruption keeps the best design evaluated so far."""
    from tqdm import tqdm

    from . import rerun_log

    # It warms up the kernels that the run needs, before the bar.
    recorder = rerun_log.SearchRecorder(rec, task, gradient=agent.uses_gradient)
    try:
        with tqdm(total=args.budget, unit="solve", desc=f"{args.agent} on {task.name}") as bar:

            def callback(generation, X, errors, state=None):
                recorder(generation, X, errors, state)
                bar.update(len(errors))
                bar.set_postfix(best=f"{100 * recorder.best_error:.3g} %", refresh=False)

            forced = {"force": True} if args.force else {}  # an agent of your own needs no force
            searched = _robust(task, args)
            run = agent.run(
                searched, budget=args.budget, seed=args.seed, callback=callback, **forced
            )
        best_x, n_evaluations, search_best = run.best_x, run.n_evaluations, run.best_error
        interrupted = None
    except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM, SIGHUP: keep the best evaluated
        if recorder.best_x is None:
            print("hmenv: interrupted before the first solve; nothing written", file=sys.stderr)
            return _exit_code(exc), False
        best_x, n_evaluations = recorder.best_x, recorder.n_evaluations
        search_best, interrupted = recorder.best_error, exc
    solved = recorder.close()  # the solve of the recorder's best, if it logged one
    design = task.space.decode(best_x)
    if solved is None or recorder.best_x is None or not np.array_equal(recorder.best_x, best_x):
        solved = task.solve(design)  # the file's errors and the recorded morph
    rerun_log.log_morph(rec, task.structure, design, solved.result, task.targets)
    robust = {}
    if args.robust is not None:
        mean, p90 = _robust(task, args).statistics(best_x[None])
        robust = {
            "robust": {"sigma_deg": args.robust, "draws": args.robust_draws,
                       "mean_error": float(mean[0]), "p90_error": float(p90[0])}
        }  # fmt: skip
    meta = {
        **robust,
        "error": solved.error,
        "step_errors": solved.info["step_errors"],
        "converged": solved.info["converged"],
        "agent": args.agent,
        "hyperparameters": params,
        **({} if args.init is None else {"init": args.init}),
        "seed": args.seed,
        "budget": args.budget,
        "n_evaluations": n_evaluations,
        "search_best_error": search_best,
        "interrupted": interrupted is not None,
        "x": best_x,
    }
    files = {
        "design": out / "design.json",
        "magnetization table": out / "magnetization.csv",
        "shapes": out / "shapes.png",
    }
    with contextlib.ExitStack() as stack:  # the three replace the earlier ones together, or none
        tmp = {what: stack.enter_context(atomic.replacing(path)) for what, path in files.items()}
        save_design(tmp["design"], task.name, design, task_overrides=overrides,
                    task_file=task.source, fabrication=task.fabrication, **meta)  # fmt: skip
        write_magnetization_table(tmp["magnetization table"], task, design)
        write_shapes_png(tmp["shapes"], task, solved.info)
    files["recording"] = rrd
    if interrupted is not None:
        print(
            f"hmenv: interrupted{_signal_name(interrupted)} after {n_evaluations} solves; the "
            f"best design so far ({100 * solved.error:.3f} %) is in {files['design']}",
            file=sys.stderr,
        )
        return _exit_code(interrupted), True
    made = " as made" if task.fabrication is not None else ""
    print(f"{task.name}: best error{made} {100 * solved.error:.3f} % after {n_evaluations} solves")
    if robust:
        print(
            f"  angle errors N(0, ({args.robust:g}°)²), {args.robust_draws} draws: mean "
            f"{100 * robust['robust']['mean_error']:.3f} %, 90th percentile "
            f"{100 * robust['robust']['p90_error']:.3f} %"
        )
    for what, path in files.items():
        print(f"  {what}: {path}")
    return 0, True


def _finish(rec, serving, keep=True) -> None:
    """Close ``rec`` (its file replaced only if ``keep``); while ``serving`` from a terminal,
    first wait for Enter."""
    from . import rerun_log

    if serving and sys.stdin.isatty():
        input("Serving the recording; press Enter to stop. ")
    rerun_log.close_recording(rec, keep=keep)


# --- design files ---------------------------------------------------------------------------


def _load(path, option: str = ""):
    """(task, design, meta) of the design file ``path`` (given as ``option``, e.g. "--init ")."""
    try:
        return load_task_design(path)
    except (ValueError, OSError) as exc:
        raise CommandError(f"{option}{path}: {exc}") from None


def _solve_file(args, record_path: bool):
    """(task, design, Solution) of the design file of ``args`` with its solver options."""
    options = {}
    if args.time_step is not None:
        if args.solver != "explicit":
            raise CommandError("--time-step: applies to --solver explicit only")
        options["options"] = ExplicitOptions(time_step=args.time_step, force=args.force)
    task, design, _ = _load(args.design)
    warm_up(args.solver)
    try:
        solved = task.solve(design, args.solver, record_path=record_path, **options)
    except ValueError as exc:  # e.g. a time step above the explicit solver's stability limit
        hint = " (set --time-step)" if "time_step" in str(exc) else ""
        raise CommandError(f"{args.design}: {exc}{hint}") from None
    return task, design, solved


def _replay(args) -> int:
    from . import rerun_log

    rrd = Path(args.rrd) if args.rrd else Path(args.design).with_suffix(".rrd")
    _check_outputs([args.design], [rrd])
    task, design, solved = _solve_file(args, record_path=True)
    rec = rerun_log.open_recording(rrd, spawn=args.spawn, serve=args.serve)
    try:
        frames = rerun_log.log_morph(rec, task.structure, design, solved.result, task.targets)
    except BaseException:
        _finish(rec, False, keep=False)
        raise
    print(f"{task.name}: {frames} frames ({args.solver} solver) written to {rrd}")
    _finish(rec, args.serve)
    return 0


def _simulate(args) -> int:
    task, design, solved = _solve_file(args, record_path=False)
    result, info = solved.result, solved.info
    print(f"{task.name} ({args.solver} solver)")
    print("step  B (mT)                  error %  converged  stable  iterations  residual")
    for k in range(result.n_steps):
        reason = f"  {result.reason[k]}" if result.reason[k] else ""
        print(
            f"{k + 1:>4}  {vector(design.fields[k], 1e3):<22}  {100 * info['step_errors'][k]:>7.3f}"
            f"  {str(bool(result.converged[k])):>9}  {str(bool(result.stable[k])):>6}"
            f"  {int(result.iterations[k]):>10}  {result.residual[k]:>8.2e}{reason}"
        )
    print(f"total error (Eq. 17, non-converged steps penalised): {100 * solved.error:.3f} %")
    return 0


def _ranged(key: str, scale: float = 1.0, unit: str | None = None):
    """argparse type: a number that, times ``scale`` (e.g. 1e-3 for mm), lies in
    ``RANGES[key]``; the message gives the range in the option's ``unit``."""

    def parse(text):
        try:
            return bounded(key, float(text) * scale) / scale
        except ValueError:
            span = RANGES[key].describe(scale, unit)
            raise argparse.ArgumentTypeError(f"expected a number in {span}, got {text!r}") from None

    return parse


def _degrees(text: str) -> float:
    """argparse type: an angle in degrees, reduced into [0, 360) (at most ±1e6 before)."""
    try:
        return reduced_angle("angle", float(text))
    except ValueError:
        span = RANGES["angle"].describe()
        raise argparse.ArgumentTypeError(f"expected an angle in {span}, got {text!r}") from None


def _compile(args) -> int:
    """Fill numba's cache with the kernel groups of ``args.groups`` (default all of them)."""
    names = args.groups or list(KERNEL_GROUPS)
    where = os.environ.get("NUMBA_CACHE_DIR") or "each module's __pycache__"
    print(f"compiling {len(names)} kernel groups into {where}", flush=True)

    def progress(i, n, group, seconds):
        if seconds is None:
            print(f"[{i}/{n}] {group.description} ...", end="", flush=True)
        else:
            print(f" {seconds:.1f} s", flush=True)

    try:
        compile_groups(names, progress, args.jobs)
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    return 0


def _amortize(args) -> int:
    """Train an amortised designer for a task (``hmenv amortize``)."""
    task = _make_task(args.task)
    amortized = _import("hmenv.amortized", "the amortised designer (needs the torch extra)")
    try:
        settings = amortized.TrainSettings(
            family=args.family, train_solves=args.train_solves, batch=args.batch, seed=args.seed
        )
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    out = Path(args.out or f"results/{task.name}-designer")
    print(f"training {settings.steps} steps of {settings.batch} targets into {out}", flush=True)

    def progress(point):
        batch = point["train_median"]
        trained = "" if batch is None else f"training batch {100 * batch:.3g} %, "
        print(
            f"  {point['solves']:>8,} solves: median error {trained}validation "
            f"{100 * point['validation_median']:.3g} %, {point['seconds']:.0f} s",
            flush=True,
        )

    try:
        designer = amortized.train(task, out, settings, force=args.force, progress=progress)
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    print(f"designer: {out / 'designer.json'} (curve: {out / 'training.png'})")
    median = designer.meta["validation_median"]
    if median is not None:
        print(f"validation median error: {100 * median:.3g} %")
    return 0


def _export(args) -> int:
    from . import fabrication

    out = Path(args.out) if args.out else Path(args.design).with_name("fabrication")
    _check_outputs([args.design], [out / name for name in fabrication.FILE_NAMES])
    task, design, meta = _load(args.design)
    _template_only(args, args.process or (task.fabrication or Fabrication()).process)
    overrides = json.loads(Path(args.design).read_text()).get("task_overrides")
    options = {
        "task_overrides": overrides,
        "meta": meta,
        "process": args.process,
        "field_angle": None if args.field_angle is None else math.radians(args.field_angle),
        "field": args.field,
        "fillet_length": None if args.fillet_length is None else 1e-3 * args.fillet_length,
        "strain_limit": args.strain_limit,
        "allowed_increase": 1e-2 * args.allowed_increase,
        "sigmas": [math.radians(s) for s in args.sigmas],
        "draws": args.draws,
        "seed": args.seed,
        "force": args.force,
    }
    try:
        plan = fabrication.make_plan(task, design, **options)
    except ValueError as exc:
        raise CommandError(f"{args.design}: {exc}") from None
    try:
        with FolderLock(out):
            files = fabrication.write_plan(plan, out)
    except OSError as exc:
        raise CommandError(f"{out}: cannot write ({exc})") from None
    if plan.provenance["copies"] > 1:
        print(f"{task.name}: one {plan.task.name} beam for each of its "
              f"{plan.provenance['copies']} arms")  # fmt: skip
    if plan.template is None:
        _print_bonded(plan)
    else:
        _print_template(plan, plan.template)
    tol = plan.tolerances
    worst = tol.worst_segment
    limits = tol.first_order if tol.direct is None else tol.direct
    print(
        f"  worst segment {worst + 1}: ±{math.degrees(limits[worst]):.3g}° for "
        f"+{100 * tol.allowed_increase:g} percentage point(s)"
    )
    for what, path in files.items():
        print(f"  {what}: {path}")
    if plan.template is not None and not plan.template.feasible:
        print(f"hmenv: warning: the template is infeasible; see {out / 'summary.json'}",
              file=sys.stderr)  # fmt: skip
    return 0


def _print_template(plan, tp) -> None:
    """The export's lines on the template ``tp`` of ``plan``: feasibility, as-made error."""
    state = "feasible" if tp.feasible else "INFEASIBLE"
    print(
        f"{plan.task.name}: error {100 * plan.derivatives.error:.3f} %; template {state}, peak "
        f"strain {tp.peak_strain:.3g} (limit {tp.strain_limit:g}, fillet "
        f"{1e3 * tp.fillet_length:.3g} mm); round trip {plan.round_trip:.1e}"
    )
    needed = tp.shortest_feasible_fillet
    fits = longest_fillet(plan.table.lengths)
    print(
        f"  as made (fillets included): error {100 * plan.as_made_error:.3f} %; the strain "
        f"limit needs a fillet of {1e3 * needed:.3g} mm"
        + ("" if needed < fits else f", more than fits ({1e3 * fits:.3g} mm)")
    )
    for problem in tp.problems:
        print(f"  infeasible: {problem}")


def _print_bonded(plan) -> None:
    """The export's lines on a bonded ``plan``: its steps and as-made error."""
    print(
        f"{plan.task.name}: error {100 * plan.derivatives.error:.3f} %; bonded: "
        f"{plan.magnetising_steps} magnetising step(s), {plan.bonding_steps} bonding step(s); "
        f"round trip {plan.round_trip:.1e}"
    )
    print(f"  as made (as designed): error {100 * plan.as_made_error:.3f} %")


# --- benchmark and report --------------------------------------------------------------------


class _OneLineParser(_Parser):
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
        "--tasks",
        nargs="+",
        default=None,
        help="paper tasks or task files (FILE.toml; default table3), or a suite's instances",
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
        "--symmetry",
        choices=SYMMETRIES,
        default=None,
        help="the tasks' physics: auto (realizable, the paper tasks' default), planar (the "
        "paper's idealisation), none (3-D); default: each task's own",
    )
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
    from .benchmark import run_sweep

    settings = benchmark_settings(argv)
    try:
        run_sweep(settings)
    except ValueError as exc:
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
    _force_option(p, "a race of more than 1,000,000 solves in all")
    return p


def _report(argv) -> int:
    from .benchmark import load_records, race, write_report

    args = report_parser().parse_args(argv)
    try:
        records = load_records(args.results)
        if args.race:  # refused before the report is written
            race.race_runs(records, args.race, args.force)
        with FolderLock(args.out):
            files = write_report(records, args.out)
            if args.race:
                files["race"] = race.record_race(
                    records, args.race, Path(args.out) / f"race-{args.race}.rrd", args.force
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
    p.add_argument(
        "--time-step",
        type=_ranged("time_step"),
        metavar="DT",
        help="explicit solver's time step, s (default 1e-5, the paper's; it must be below the "
        "stability limit, which the error message gives)",
    )
    _force_option(p, "more than 5,000,000 explicit time steps per field step")


def _template_options(parser, when: str, default: str) -> None:
    """``--process``, and ``--fillet-length`` and ``--strain-limit`` of a magnetising template
    (``when``: the help's prefix; ``default``: where the defaults come from)."""
    parser.add_argument(
        "--process", choices=PROCESSES,
        help=f"{when}how the beam is made: template (bent into one magnetising template, "
        "magnetised by one uniform field) or bonded (segments magnetised one by one, then "
        f"bonded end to end; made as designed) (default: {default}template)",
    )  # fmt: skip
    parser.add_argument(
        "--fillet-length", type=_ranged("length", 1e-3, "mm"), metavar="MM",
        help=f"{when}beam length over which each template corner is rounded, mm (default: "
        f"{default}half the shortest segment); template only",
    )  # fmt: skip
    parser.add_argument(
        "--strain-limit", type=_ranged("strain_limit"), metavar="X",
        help=f"{when}largest peak surface strain at a joint (default: {default}0.5); template "
        "only",
    )  # fmt: skip


def _force_option(parser, cost: str) -> None:
    parser.add_argument(
        "--force", action="store_true", help=f"run even a costly run ({cost}), refused otherwise"
    )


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
    parser = _Parser(prog="hmenv", description="Inverse design of hard-magnetic soft beams.")
    parser.add_argument("--version", action="version", version=f"hmenv {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser(
        "tasks",
        help="list the tasks with their domains and fields, or show one",
        description="List the registered tasks; `hmenv tasks show NAME` shows one (a name or a "
        "task file), and `--toml` prints it as a task file.",
    )
    p.add_argument("action", nargs="?", choices=["show"], help="show one task")
    p.add_argument("name", nargs="?", help="with show: a task name or a task file (.toml)")
    p.add_argument("--toml", action="store_true", help="with show: print it as a task file")
    p.add_argument("-v", "--verbose", action="store_true", help="also print each description")
    p.set_defaults(func=_tasks)

    p = sub.add_parser(
        "design",
        help="search a task for its best design; write it, its table, a PNG and a recording",
        description="Run a search with a progress bar and write OUT/design.json (SI units), "
        "OUT/magnetization.csv (per segment, for fabrication), OUT/shapes.png (target against "
        "achieved shape per step) and the Rerun recording.",
    )
    p.add_argument(
        "task",
        type=_task_argument,
        metavar="TASK",
        help="a task from `hmenv tasks`, or a task file (FILE.toml, docs/taskfile.md)",
    )
    p.add_argument("--agent", required=True, help="search agent name (agents.make), e.g. pso")
    p.add_argument(
        "--budget", type=_int_at_least(1), default=tasks.PAPER_BUDGET, help="forward solves"
    )
    p.add_argument("--seed", type=_int_at_least(0), default=0, help="random seed")
    p.add_argument(
        "--symmetry",
        choices=SYMMETRIES,
        default="auto",
        help="auto: what a real beam does (planar where stable in 3-D, else 3-D; the default); "
        "planar: the paper's planar idealisation; none: 3-D throughout. Saved in the design file",
    )
    p.add_argument(
        "-p",
        "--param",
        type=_hyperparameter,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="agent hyperparameter (VALUE read as JSON, else as a string); repeatable",
    )
    p.add_argument(
        "--init",
        metavar="PATH",
        help="warm start (the agent's x0): a design file of TASK (OUT/design.json), or an "
        "amortised designer's folder (with designer.json), whose proposal for TASK it takes",
    )
    p.add_argument(
        "--makeable",
        action="store_true",
        help="score every design as its process makes it (--process), and with the template "
        "only feasible templates (peak strain within the limit, no self-crossing); saved in the "
        "design file",
    )
    _template_options(p, "with --makeable: ", "")
    p.add_argument(
        "--robust", type=_ranged("angle_error", math.pi / 180, "deg"), metavar="SIGMA_DEG",
        help="minimise the mean error under independent N(0, SIGMA²) angle errors on every "
        "segment (a fixed sample, the same for every design); the budget counts evaluations, "
        "each --robust-draws solves",
    )  # fmt: skip
    p.add_argument(
        "--robust-draws", type=_int_at_least(1), default=16, metavar="N",
        help="with --robust: angle-error draws per evaluation (default 16)",
    )  # fmt: skip
    p.add_argument("--out", help="output directory (default results/TASK-AGENT-seedSEED)")
    p.add_argument("--rrd", help="recording file (default OUT/search.rrd)")
    _force_option(p, "a population, or another size, of more than 2 GiB")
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

    p = sub.add_parser(
        "export",
        help="fabrication files of a design: segment table, magnetising template, tolerances",
        description="Write OUT/segments.csv and .json (per segment: arc length, |M|, theta_M, "
        "particle fraction, Eq. 15 modulus, magnetising step, derivatives, tolerances), for "
        "the template process the magnetising template (SVG at 1:1 in mm, polyline CSV, PNG; "
        "named template-INFEASIBLE.* if infeasible), OUT/protocol.png, OUT/tolerance.png and "
        "OUT/summary.json (provenance, the process and its steps, feasibility, field "
        "protocol). Nothing is written if the design file is refused.",
    )
    p.add_argument("design", help="a design file (hmenv design writes OUT/design.json)")
    p.add_argument("--out", help="output directory (default: fabrication/ beside the design)")
    p.add_argument(
        "--field-angle",
        type=_degrees,
        metavar="DEG",
        help="direction of the magnetising field B_mag in the x-z plane, degrees from +x "
        "towards +z, reduced modulo 360 (default: the design file's fabrication, else 0)",
    )
    p.add_argument(
        "--field", type=_ranged("magnetising_field"), metavar="T",
        help="|B_mag|, T (default: the design file's fabrication, else 1.5)",
    )  # fmt: skip
    _template_options(p, "", "the design file's fabrication, else ")
    p.add_argument(
        "--allowed-increase", type=_ranged("allowed_increase", 1e-2, "pp"), default=1.0,
        metavar="PP",
        help="error increase the tolerances allow, percentage points (default 1)",
    )  # fmt: skip
    p.add_argument(
        "--sigmas", type=_ranged("angle_error", math.pi / 180, "deg"), nargs="+",
        default=[1.0, 2.0, 5.0], metavar="DEG",
        help="Monte Carlo angle errors, degrees (default 1 2 5)",
    )  # fmt: skip
    p.add_argument(
        "--draws", type=_int_at_least(0), default=200,
        help="Monte Carlo draws per sigma (0: skip; default 200)",
    )  # fmt: skip
    p.add_argument("--seed", type=_int_at_least(0), default=0, help="Monte Carlo seed")
    _force_option(p, "more than 100,000 Monte Carlo solves (draws x sigmas)")
    p.set_defaults(func=_export)

    p = sub.add_parser(
        "amortize",
        help="train a network from target shapes to designs, through the solver (torch extra)",
        description="Train an amortised designer for TASK by gradient descent on the solved "
        "error of its proposals (hmenv.amortized): checkpoints (a rerun resumes), the training "
        "curve (OUT/training.png, OUT/training.rrd) and the model (OUT/designer.json, "
        "OUT/designer.pt), which `hmenv design --init OUT` starts a search from.",
    )
    p.add_argument(
        "task", type=_task_argument, metavar="TASK",
        help="a task from `hmenv tasks`, or a task file (FILE.toml)",
    )  # fmt: skip
    p.add_argument(
        "--family", default="planted",
        help="training targets: planted (solved shapes of random designs; the default) or a "
        "curve family (parabola, cosine, sine, arc)",
    )  # fmt: skip
    p.add_argument(
        "--train-solves", type=_int_at_least(1), default=120_000,
        help="forward solves of the whole run, targets drawn included (default 120000)",
    )  # fmt: skip
    p.add_argument(
        "--batch", type=_int_at_least(1), default=64, help="targets per step (default 64)"
    )
    p.add_argument("--seed", type=_int_at_least(0), default=0, help="targets and weights seed")
    p.add_argument("--out", help="output directory (default results/TASK-designer)")
    _force_option(p, "more than 5,000,000 training solves")
    p.set_defaults(func=_amortize)

    p = sub.add_parser(
        "compile",
        help="compile every solver kernel into numba's cache (for images, CI and clusters)",
        description="Compile the kernel groups (default: all) into numba's on-disk cache, so "
        "that no later run compiles. The cache is each module's __pycache__, or NUMBA_CACHE_DIR "
        "if set. Cold: about two minutes on 2 cores; cached: seconds.",
    )
    p.add_argument(
        "groups", nargs="*", metavar="GROUP",
        help=f"kernel groups to compile, of {', '.join(KERNEL_GROUPS)} (default all)",
    )  # fmt: skip
    p.add_argument(
        "-j", "--jobs", type=_int_at_least(1), default=compile_jobs(),
        help="processes compiling side by side (default: 2 where there are 2 cores)",
    )  # fmt: skip
    p.set_defaults(func=_compile)

    # Listed for the help text only: main() hands "benchmark ..." and "report ..." to their
    # own parsers.
    sub.add_parser("benchmark", help="run a resumable sweep of agents x tasks x seeds")
    sub.add_parser("report", help="ERT, runtime ECDFs and a fight matrix of a sweep (offline)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``hmenv`` command with ``argv`` (default ``sys.argv[1:]``); returns the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    log = logging.getLogger("hmenv")
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("hmenv: %(levelname)s: %(message)s"))
    level = log.level
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    try:
        args: Any
        if argv[:1] in (["benchmark"], ["report"]):
            command, args = {"benchmark": _benchmark, "report": _report}[argv[0]], argv[1:]
        else:
            args = build_parser().parse_args(argv)
            command = args.func
        with _stop_signals_interrupt():
            code = command(args)
        sys.stdout.flush()  # a closed pipe shows here, not at exit
        return code
    except CommandError as exc:
        print(f"hmenv: error: {exc}", file=sys.stderr)
        return exc.code
    except FolderLockedError as exc:  # another command writes into the same --out
        print(f"hmenv: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM, SIGHUP
        print(f"hmenv: interrupted{_signal_name(exc)}", file=sys.stderr)
        return _exit_code(exc)
    except BrokenPipeError:
        # The reader stopped (``hmenv tasks | head``): point stdout at /dev/null so that the
        # interpreter's last flush does not fail again.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except OSError as exc:  # an unwritable --out or --rrd, a full disk
        print(f"hmenv: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    finally:
        log.removeHandler(handler)
        log.setLevel(level)


if __name__ == "__main__":
    sys.exit(main())
