"""Property tests (issue 40, part 7): any input ends in success, or in one line with exit
code 2 (the CLI, run in-process) or a ValueError naming the argument (Python). Never a
traceback, never a write outside ``--out``, never a change to an existing output unless the
command succeeds.

Profiles: ``hmenv`` (seeded, 100 examples a property, the default run) and ``hmenv-slow``
(1,000 examples, the tests marked ``slow``, the same properties). The CLI properties run each
command in a folder that is also the working directory, with earlier outputs and a file of
the user's in ``--out``, and compare everything in the folder before and after
(:func:`check_cli`). Most stop each accepted command at its first solve (``_Accepted``), so
that they run no more than a few solves; the ``*_to_the_end`` ones and the replayed design
files run it to the end, with fewer examples (an export takes seconds).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import tempfile
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import hmenv
from hmenv import agents, cli, designio, tasks
from hmenv.physics.explicit import ExplicitOptions

# Whole-folder property runs through the commands take seconds an example: with the slow ones.
pytestmark = pytest.mark.slow

settings.register_profile(
    "hmenv",
    max_examples=100,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.register_profile("hmenv-slow", settings.get_profile("hmenv"), max_examples=1000)

# --- strategies -----------------------------------------------------------------------------

#: Edge numbers: subnormal, huge, negative zero, the float limits.
EDGES = [0.0, -0.0, 5e-324, 1e-310, 2.2e-308, 1e-300, 1e300, 1.6e308, -1.0, 1.0, 1e20, -1e20]
numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(EDGES),
    st.integers(-(10**20), 10**20),
)
#: Any JSON-like scalar: numbers, booleans, text, null.
scalars = st.one_of(numbers, st.booleans(), st.text(max_size=6), st.none())
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4), max_leaves=12)


def option_text(value) -> str:
    """How a user types ``value`` on the command line."""
    return value if isinstance(value, str) else json.dumps(value) if value is None else str(value)


option_values = st.one_of(
    numbers.map(option_text),
    st.sampled_from(["nan", "inf", "-inf", "1e-310", "-4.5e1", "True", "", "x", "0x10"]),
)


# --- design files ---------------------------------------------------------------------------

OVERRIDES = {"n_elements": 10, "segments": 5, "symmetry": "planar"}


@contextlib.contextmanager
def workdir():
    """A fresh folder, also the working directory, holding a valid table3 design file (10
    elements): (folder, file, doc)."""
    with tempfile.TemporaryDirectory() as tmp:
        task = tasks.make("table3", **OVERRIDES)
        design = task.space.decode(np.random.default_rng(0).uniform(-1, 1, task.dimension))
        path = designio.save_design(Path(tmp) / "d.json", "table3", design,
                                    task_overrides=OVERRIDES, agent="pso")  # fmt: skip
        cwd = os.getcwd()
        os.chdir(tmp)  # a write to a relative path lands in the folder too
        try:
            yield Path(tmp), path, json.loads(path.read_text())
        finally:
            os.chdir(cwd)


def snapshot(folder: Path) -> dict[str, bytes | None]:
    """Everything under ``folder``: relative path -> a file's bytes, or None for a folder."""
    return {
        str(p.relative_to(folder)): p.read_bytes() if p.is_file() else None
        for p in folder.rglob("*")
    }


edits = st.lists(
    st.one_of(
        st.tuples(st.just("set"), st.sampled_from([*designio.KEYS, "extra"]), values),
        st.tuples(st.just("entry"), st.sampled_from(["magnetization", "fields"]), values),
        st.tuples(st.just("override"), st.sampled_from([*OVERRIDES, "name", "graded"]), scalars),
        st.tuples(st.just("meta"), st.text(max_size=4), values),
    ),
    min_size=1,
    max_size=3,
)


def apply(doc: dict, edit) -> None:
    kind, key, value = edit
    if kind == "set":
        doc[key] = value
    elif kind == "entry" and isinstance(doc.get(key), list) and doc[key]:
        row = doc[key][0]
        if isinstance(row, list) and row:
            row[0] = value
    elif kind == "override" and isinstance(doc.get("task_overrides"), dict):
        doc["task_overrides"][key] = value
    elif kind == "meta" and isinstance(doc.get("meta"), dict):
        doc["meta"][key] = value


def named(exc: ValueError, names) -> bool:
    """Whether the message of ``exc`` starts with one of ``names`` (a key, or key.sub)."""
    head = str(exc).split(":")[0]
    return head.split(".")[0].split("[")[0] in set(names) and "\n" not in str(exc)


def _design_files(changes):
    with workdir() as (_, path, doc):
        for change in changes:
            apply(doc, change)
        path.write_text(json.dumps(doc))  # NaN and inf as JSON's bare literals
        try:
            designio.load_task_design(path)
        except ValueError as exc:
            assert named(exc, ["file", *designio.KEYS, *designio.UNITS]), exc


# --- task overrides, library objects, agent settings ----------------------------------------

TASK_KEYWORDS = ["n_elements", "segments", "length", "width", "thickness", "shear_modulus",
                 "graded", "budget", "symmetry", "torsion"]  # fmt: skip
overrides = st.dictionaries(st.sampled_from(TASK_KEYWORDS), scalars, max_size=3)


def _task_overrides(kwargs):
    try:
        tasks.make("table3", **kwargs)
    except ValueError as exc:
        assert named(exc, [*kwargs, "n_elements", "segments"]), exc


BEAM = ["length", "width", "thickness", "shear_modulus", "poisson_ratio"]
beam_value = st.one_of(numbers, st.booleans(), st.text(max_size=3))
beam_values = st.fixed_dictionaries({}, optional=dict.fromkeys(BEAM, beam_value))


def _physical_inputs(kwargs, b, m):
    beam = {"length": 0.0175, "width": 1e-3, "thickness": 1e-3, "shear_modulus": 303e3, **kwargs}
    try:
        hmenv.Beam.cantilever(n_elements=2, **beam)
    except ValueError as exc:
        assert named(exc, [*kwargs, "element lengths"]), exc
    try:
        hmenv.Design([[0.0, 0.0, m]] * 2, [[b, 0.0, 0.0]])
    except ValueError as exc:
        assert named(exc, ["magnetization", "fields"]), exc
    try:
        ExplicitOptions(time_step=b, duration=abs(m) if isinstance(m, float) else m)
    except ValueError as exc:
        assert named(exc, ["time_step", "duration"]), exc


AGENTS = [n for n in agents.names() if n not in ("sac", "ppo")]  # those need the rl extra


@st.composite
def agent_settings(draw):
    name = draw(st.sampled_from(AGENTS))
    keys = [f.name for f in dataclasses.fields(agents._AGENTS[name])]
    kwargs = draw(st.dictionaries(st.sampled_from(keys), values, max_size=3))
    return name, kwargs, draw(st.integers(-3, 40)), draw(st.integers(-1, 30))


def _agent_settings(case):
    name, kwargs, budget, dimension = case
    try:
        agents.make(name, budget=budget, dimension=dimension, **kwargs)
    except ValueError as exc:
        assert named(exc, [*kwargs, "budget", "dimension"]), exc


# --- the CLI --------------------------------------------------------------------------------


class _Accepted(Exception):
    """Raised at a command's first solve: every option was accepted."""


def accepted(*args, **kwargs):
    raise _Accepted


def run_cli(argv) -> tuple[int | None, list[str]]:
    """(exit code, stderr lines) of ``hmenv ARGV`` in-process; None if it reached a solve."""
    err = tempfile.TemporaryFile("w+")
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(err):
        try:
            code = cli.main(argv)
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 2
        except _Accepted:
            code = None
    err.seek(0)
    return code, [line for line in err.read().splitlines() if line.strip()]


EXPORT_OPTIONS = ["--field-angle", "--field", "--fillet-length", "--strain-limit",
                  "--allowed-increase", "--sigmas", "--draws", "--seed"]  # fmt: skip
cli_options = st.lists(
    st.one_of(
        st.tuples(st.sampled_from(EXPORT_OPTIONS), option_values),
        st.tuples(st.just("--process"), st.sampled_from(["template", "bonded", "glue"])),
    ),
    max_size=4,
)
DESIGN_OPTIONS = ["--budget", "--seed", "--symmetry", "--agent", "--param"]
param = st.tuples(st.sampled_from(["batch", "particles", "c1", "population", "x"]), values).map(
    lambda kv: f"{kv[0]}={json.dumps(kv[1]) if not isinstance(kv[1], str) else kv[1]}"
)
design_options = st.lists(
    st.one_of(
        st.tuples(st.sampled_from(["--budget", "--seed"]), option_values),
        st.tuples(st.just("--agent"), st.sampled_from(["random", "pso", "nope", ""])),
        st.tuples(st.just("--symmetry"), st.sampled_from(["planar", "auto", "x"])),
        st.tuples(st.just("--param"), param),
    ),
    max_size=4,
)


def check_cli(folder: Path, argv: list[str], out: Path) -> None:
    """``hmenv ARGV`` succeeds (exit code 0), reaches its first solve where a property stops it
    (None), or refuses in one line with exit code 2. Nothing outside ``out`` changes (``folder``
    is also the working directory), nor the user's own file in ``out``, nor anything in ``out``
    unless the command succeeds."""
    mine = out / "notes.txt"
    mine.write_text("the user's own")
    before = snapshot(folder)
    code, err = run_cli(argv)
    after = snapshot(folder)
    if code not in (0, None):
        assert code == 2 and len(err) == 1 and "error" in err[0], (argv, err)

    def kept(snap):
        return {k: v for k, v in snap.items() if not (folder / k).is_relative_to(out)}

    assert kept(after) == kept(before), (argv, err)
    assert mine.read_text() == "the user's own", argv
    assert code == 0 or after == before, (argv, err)


def _export(options, to_the_end):
    """Stopped at the first solve, or ``to_the_end`` (then with ``--draws 0`` after the
    options: a Monte Carlo among them is overridden, a bad value still refused)."""
    stop = mock.patch("hmenv.fabrication.plan.error_derivatives", accepted)
    with workdir() as (folder, path, _), contextlib.nullcontext() if to_the_end else stop:
        out = folder / "fab"
        out.mkdir()
        (out / "summary.json").write_text("{}")  # an earlier export's: kept unless it succeeds
        argv = ["export", str(path), "--out", str(out), *[x for kv in options for x in kv]]
        check_cli(folder, argv + ["--draws", "0"] * to_the_end, out)


def _design(options, to_the_end):
    """Stopped at the first solve, or ``to_the_end`` (then with ``--budget 4`` after the
    options)."""
    stop = mock.patch.object(cli, "_search_and_save", accepted)
    with workdir() as (folder, path, _), contextlib.nullcontext() if to_the_end else stop:
        out = folder / "run"
        out.mkdir()
        (out / "design.json").write_bytes(path.read_bytes())  # an earlier run's
        given_options = [x for kv in options for x in kv]
        if "--agent" not in given_options:
            given_options += ["--agent", "random"]
        argv = ["design", "table3", "--out", str(out), "--budget", "4", *given_options]
        check_cli(folder, argv + ["--budget", "4"] * to_the_end, out)


BEAM_KEYS = ["n_elements", "segments", "length", "width", "thickness", "shear_modulus",
             "graded", "torsion"]  # fmt: skip
task_files = st.tuples(
    st.dictionaries(st.sampled_from(["budget", "symmetry", "description"]), scalars, max_size=2),
    st.dictionaries(st.sampled_from(BEAM_KEYS), scalars, max_size=3),
)


def toml_value(value) -> str:
    """``value`` (not None) as TOML: nan, inf, true, 1e-310, a basic string."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and not np.isfinite(value):
        return "nan" if np.isnan(value) else "inf" if value > 0 else "-inf"
    return json.dumps(value) if isinstance(value, str) else repr(value)


def _task_files(keys):
    """A task file of base table3 with the keys (None: left out), designed (to the first
    solve)."""
    top, beam = ({k: v for k, v in d.items() if v is not None} for d in keys)
    lines = ['format = "hmenv-task/1"', 'name = "mine"', 'base = "table3"']
    lines += [f"{k} = {toml_value(v)}" for k, v in top.items()]
    lines += ["[beam]", *(f"{k} = {toml_value(v)}" for k, v in beam.items())]
    with workdir() as (folder, _, _), mock.patch.object(cli, "_search_and_save", accepted):
        task_file = folder / "mine.toml"
        task_file.write_text("\n".join(lines) + "\n")
        out = folder / "run"
        out.mkdir()
        argv = ["design", str(task_file), "--agent", "random", "--budget", "4", "--out", str(out)]
        check_cli(folder, argv, out)


def _export_options(options):
    _export(options, to_the_end=False)


def _export_to_the_end(options):
    _export(options, to_the_end=True)


def _design_options(options):
    _design(options, to_the_end=False)


def _design_to_the_end(options):
    _design(options, to_the_end=True)


def _design_files_replayed(changes):
    with workdir() as (folder, path, doc):
        for change in changes:
            apply(doc, change)
        path.write_text(json.dumps(doc))
        out = folder / "recordings"
        out.mkdir()
        rrd = out / "replay.rrd"
        rrd.write_bytes(b"an earlier recording")
        check_cli(folder, ["replay", str(path), "--rrd", str(rrd)], out)


# --- benchmark records ----------------------------------------------------------------------

RECORD = {"agent": "random", "task": "table3", "seed": 0, "budget": 4, "best_error": 0.5,
          "hyperparameters": {}, "class": "paper", "trace": [[4, 0.5]]}  # fmt: skip
records = st.lists(
    st.one_of(
        st.dictionaries(st.sampled_from(list(RECORD)), values, max_size=len(RECORD)),
        st.builds(lambda k, v: {**RECORD, k: v}, st.sampled_from(list(RECORD)), values),
    ),
    min_size=1,
    max_size=3,
)


def _benchmark_records(lines):
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        runs = folder / "runs.jsonl"
        runs.write_text("".join(json.dumps(r) + "\n" for r in lines))
        out = folder / "report"
        before = snapshot(folder)
        code, err = run_cli(["report", str(runs), "--out", str(out)])
        if code != 0:  # one error line (after any warning), no traceback
            assert code == 2 and len([e for e in err if "error:" in e]) == 1, err
            assert not any("Traceback" in e for e in err), err
            assert {k: v for k, v in snapshot(folder).items() if "report" not in k} == before


# --- the tests: each property in the default run and, with more examples, marked slow ------


def both(prop, examples: tuple[int, int] | None = None, **strategies):
    """(the default-profile test, the slow-profile test) of the property ``prop``; with
    ``examples``, their numbers of examples (for the properties that run commands to the end)."""
    fast, slow = settings.get_profile("hmenv"), settings.get_profile("hmenv-slow")
    if examples is not None:
        fast, slow = (
            settings(p, max_examples=n) for p, n in zip((fast, slow), examples, strict=True)
        )
    return (
        settings(fast)(given(**strategies)(prop)),
        pytest.mark.slow(settings(slow)(given(**strategies)(prop))),
    )


test_design_files, test_design_files_slow = both(_design_files, changes=edits)
test_task_overrides, test_task_overrides_slow = both(_task_overrides, kwargs=overrides)
test_physical_inputs, test_physical_inputs_slow = both(
    _physical_inputs, kwargs=beam_values, b=numbers, m=numbers
)
test_agent_settings, test_agent_settings_slow = both(_agent_settings, case=agent_settings())
test_export_options, test_export_options_slow = both(_export_options, options=cli_options)
test_design_options, test_design_options_slow = both(_design_options, options=design_options)
test_benchmark_records, test_benchmark_records_slow = both(_benchmark_records, lines=records)
test_task_files, test_task_files_slow = both(_task_files, (20, 500), keys=task_files)
# Run to the end: a success writes real files (an export about 3 s, a design 1 s, a replay 0.1).
test_design_files_replayed, test_design_files_replayed_slow = both(
    _design_files_replayed, (20, 300), changes=edits
)
test_export_to_the_end, test_export_to_the_end_slow = both(
    _export_to_the_end, (1, 40), options=cli_options
)
test_design_to_the_end, test_design_to_the_end_slow = both(
    _design_to_the_end, (5, 100), options=design_options
)


def test_the_profiles_are_seeded_and_sized():
    fast, slow = settings.get_profile("hmenv"), settings.get_profile("hmenv-slow")
    assert fast.derandomize and fast.deadline is None and fast.max_examples == 100
    assert slow.max_examples > fast.max_examples and slow.derandomize
