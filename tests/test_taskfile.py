"""Task files (TOML, ``hmenv-task/1``): the format loads, round-trips and refuses bad input."""

from __future__ import annotations

import dataclasses
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

import hmenv
from hmenv import taskfile, tasks
from hmenv.formula import Formula
from hmenv.targets import MM, Arc

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
#: The paper's cantilever tasks of Tables 1-5.
PAPER_CANTILEVERS = ("table1", "table2", "table3", "swimmer-parabola", "swimmer-sine",
                     "gripper-sine", "gripper-quarter")  # fmt: skip

MINIMAL = """\
format = "hmenv-task/1"
name = "mine"

[[steps]]
field = { fixed = [0.0, 0.0, 0.01] }
target = { graph = "0.03 * x**2" }
"""


def write(folder: Path, text: str, name: str = "task.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


# --- formulas --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "python"),
    [
        ("0.03 * x**2", lambda x: 0.03 * x**2),
        ("3 * (1 - cos(0.06 * pi * x))", lambda x: 3 * (1 - np.cos(0.06 * np.pi * x))),
        ("-6 * (1 - cos(0.07 * pi * x))", lambda x: -6 * (1 - np.cos(0.07 * np.pi * x))),
        ("5.69 * sin(0.0306 * pi * x)", lambda x: 5.69 * np.sin(0.0306 * np.pi * x)),
        ("sqrt(x) / (1 + exp(-x)) - e", lambda x: np.sqrt(x) / (1 + np.exp(-x)) - np.e),
    ],
)
def test_a_formula_is_the_python_expression_to_the_bit(text, python):
    x = np.linspace(0.0, 40.0, 4001)
    assert np.array_equal(Formula(text, "x")(x), python(x))


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("y * 2", "unknown name 'y'"),
        ("open(1)", "unknown function 'open'"),
        ("x.real", "not allowed"),
        ("__import__('os')", "not allowed"),
        ("x if x else 1", "not allowed"),
        ("x < 2", "not allowed"),
        ("sin(x, out=x)", "not allowed"),
        ("1 +", "not a formula"),
        ("9**9**9", "cannot be evaluated"),
        ("", "expected a formula"),
    ],
)
def test_a_formula_refuses_what_is_not_arithmetic(text, match):
    with pytest.raises(ValueError, match=match):
        Formula(text, "x", "graph")


# --- loading ---------------------------------------------------------------------------------


def test_the_minimal_file_is_the_paper_beam_with_a_hybrid_domain(tmp_path):
    task = tasks.load(write(tmp_path, MINIMAL))
    reference = tasks.make("table1")
    assert task.name == "mine" and task.budget == tasks.PAPER_BUDGET
    assert task.structure.n_elements == 20 and task.length == pytest.approx(17.5e-3)
    assert isinstance(task.space.magnetization, hmenv.spaces.Hybrid)
    np.testing.assert_array_equal(task.targets, reference.targets)  # table 1's z = 0.03 x^2
    assert task.source.text == MINIMAL and len(task.source.sha256) == 64


def test_every_command_path_takes_a_file_where_it_takes_a_name(tmp_path):
    path = write(tmp_path, MINIMAL)
    for task in (tasks.make(str(path)), tasks.make(path), hmenv.tasks.Task.from_file(path)):
        assert task.name == "mine"
    assert tasks.make(str(path), symmetry="planar").symmetry == "planar"


def test_the_example_files_load_with_their_targets():
    measured = tasks.load(EXAMPLES / "measured-hook.toml")
    drawn = tasks.load(EXAMPLES / "drawn-hook.toml")
    formulas = tasks.load(EXAMPLES / "two-step-formulas.toml")
    assert measured.n_steps == 1 and formulas.n_steps == 2 and drawn.n_steps == 1
    # The drawing: 4.575 mm straight, a quarter turn of radius 6 mm, 3.5 mm up (the arc read as
    # chords comes out 0.2 um short, and is extended along its last chord).
    np.testing.assert_allclose(drawn.targets[0, -1], [10.575e-3, 0.0, 9.5e-3], atol=5e-7)
    assert list(measured.source.files) == ["hook-measured.csv"]
    assert formulas.space.segment_sizes == (2,) * 10


def test_an_svg_target_is_the_drawn_curve(tmp_path):
    """A semicircle of radius R drawn as an SVG arc is Table 3's target ``Arc(R)``."""
    r = 17.5 / np.pi
    svg = f"""<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 50 50">
      <path id="c" d="M 10 40 A {r} {r} 0 0 0 10 {40 - 2 * r}"/>
      <path id="other" d="M 0 0 L 5 5"/></svg>"""
    (tmp_path / "c.svg").write_text(svg)
    text = MINIMAL.replace('{ graph = "0.03 * x**2" }', '{ svg = "c.svg", path_id = "c" }')
    task = tasks.load(write(tmp_path, text))
    expected = Arc(r).nodes(17.5e-3, 20)
    # An SVG arc read as 2001 chords: within a chord's sagitta of the circle's nodes.
    np.testing.assert_allclose(task.targets[0], expected, atol=5e-8)


def test_a_parametric_target_is_the_arc_it_draws(tmp_path):
    r = 17.5 / np.pi
    text = MINIMAL.replace(
        '{ graph = "0.03 * x**2" }',
        f'{{ parametric = {{ x = "{r} * sin(t / {r})", z = "{r} * (1 - cos(t / {r}))", '
        f"t_end = 18.0 }} }}",
    )
    task = tasks.load(write(tmp_path, text))
    np.testing.assert_allclose(task.targets[0], Arc(r).nodes(17.5e-3, 20), atol=1e-10)


def test_a_solved_beams_own_nodes_are_a_target_of_it(tmp_path):
    """The nodes of a solved 25 mm beam as points: their chords are a little shorter than its
    arc, so the polyline is extended along its last chord, not refused."""
    kappa = 0.04  # 1/mm: a circular arc of 25 mm through 1 rad
    theta = kappa * np.linspace(0.0, 25.0, 25)
    nodes = np.stack([np.sin(theta) / kappa, (1 - np.cos(theta)) / kappa], axis=1)
    assert np.linalg.norm(np.diff(nodes, axis=0), axis=1).sum() < 25.0
    np.savetxt(tmp_path / "nodes.csv", nodes, delimiter=",", header="x,z", comments="")
    text = MINIMAL.replace('{ graph = "0.03 * x**2" }', '{ points = "nodes.csv", unit = "mm" }')
    text += "\n[beam]\nlength = 0.025\nn_elements = 24\nsegments = 8\n"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        task = tasks.load(write(tmp_path, text))
    tip = task.targets[0, -1] / MM
    np.testing.assert_allclose(tip, [np.sin(1.0) / 0.04, 0.0, (1 - np.cos(1.0)) / 0.04], atol=2e-3)


def test_a_base_task_takes_the_files_keys_as_overrides(tmp_path):
    text = """\
format = "hmenv-task/1"
name = "quarter-40"
base = "gripper-quarter"
budget = 300

[beam]
n_elements = 40
segments = 20
"""
    task = tasks.load(write(tmp_path, text))
    reference = tasks.make("gripper-quarter", n_elements=40, segments=20)
    assert task.name == "quarter-40" and task.budget == 300
    np.testing.assert_array_equal(task.targets, reference.targets)
    assert task.dimension == reference.dimension
    robot = write(tmp_path, 'format = "hmenv-task/1"\nname = "r"\nbase = "swimmer-robot-sine"\n')
    assert (
        tasks.load(robot).structure.n_elements
        == tasks.make("swimmer-robot-sine").structure.n_elements
    )


# --- round trips ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name",
    [pytest.param(n, marks=pytest.mark.slow) if n.startswith("gripper") else n
     for n in PAPER_CANTILEVERS],
)  # fmt: skip
def test_a_paper_task_round_trips_to_the_bit(name, tmp_path):
    registered = tasks.make(name)
    path = tmp_path / f"{name}.toml"
    registered.to_file(path)
    text = path.read_text()
    assert "nodes" not in text  # formulas and arcs, not their samples
    loaded = tasks.load(path)
    x = np.random.default_rng(7).uniform(-1.0, 1.0, (100, registered.dimension))
    np.testing.assert_array_equal(loaded.evaluate(x), registered.evaluate(x))
    for field in ("name", "budget", "symmetry", "description"):
        assert getattr(loaded, field) == getattr(registered, field)


def test_a_task_without_formulas_is_written_as_its_exact_nodes(tmp_path):
    registered = tasks.make("table3")
    custom = hmenv.tasks.Task.custom(registered.targets, [(0.03, 0.0, 0.0)], name="nodes-only")
    custom.to_file(tmp_path / "n.toml")
    assert "nodes = [[0.0, 0.0, 0.0]" in (tmp_path / "n.toml").read_text()
    np.testing.assert_array_equal(tasks.load(tmp_path / "n.toml").targets, registered.targets)


# --- bad input --------------------------------------------------------------------------------

BAD_FILES = {
    "unknown key": (MINIMAL + "colour = 1\n", "colour: unknown key"),
    "unknown beam key": (MINIMAL + "[beam]\nlenght = 0.02\n", "beam.lenght: unknown key"),
    "wrong type": (MINIMAL + "budget = 2.5\n", "budget"),
    "string for bool": (MINIMAL + '[beam]\ngraded = "no"\n', "beam.graded"),
    "bool for int": (MINIMAL + "budget = true\n", "budget"),
    "no steps": (MINIMAL.split("[[steps]]")[0], "steps"),
    "non-finite": (MINIMAL + "[beam]\nlength = inf\n", "beam.length"),
    "nan field": (MINIMAL.replace("0.01]", "nan]"), "steps.0.field.fixed"),
    "two target kinds": (
        MINIMAL.replace(
            'target = { graph = "0.03 * x**2" }', 'target = { graph = "x", arc = { radius = 5.0 } }'
        ),
        "steps.0.target",
    ),  # fmt: skip
    "unknown formula name": (MINIMAL.replace("0.03 * x**2", "0.03 * y**2"), "unknown name 'y'"),
    "wrong format": (MINIMAL.replace("hmenv-task/1", "hmenv-task/9"), "format"),
    "not toml": ("format = \n", "not TOML"),
    "domain key of another kind": (
        MINIMAL + '[magnetization]\nkind = "hybrid"\nhigh = 1e5\n',
        "magnetization",
    ),
    "bad domain value": (
        MINIMAL + '[magnetization]\nkind = "continuous"\nlow = 2e5\nhigh = 1e5\n',
        "magnetization",
    ),
    "unknown base": (
        MINIMAL.replace('name = "mine"', 'name = "mine"\nbase = "table99"'),
        "table99",
    ),
    "missing csv": (
        MINIMAL.replace('{ graph = "0.03 * x**2" }', '{ points = "no.csv" }'),
        "no.csv",
    ),  # fmt: skip
}


@pytest.mark.parametrize("case", BAD_FILES, ids=list(BAD_FILES))
def test_a_bad_file_is_refused_naming_the_file_and_the_key(case, tmp_path):
    text, key = BAD_FILES[case]
    path = write(tmp_path, text)
    with pytest.raises(ValueError) as info:
        tasks.load(path)
    message = str(info.value)
    assert str(path) in message and key in message and "\n" not in message


@pytest.mark.parametrize(
    ("content", "match"),
    [
        ("x,z\n0,0\n", "at least 2 rows"),
        ("x,z\n0,0\n1,nan\n2,0\n", "non-finite"),
        ("0,0,0,0\n1,1,1,1\n", "at least 2 rows of x,z or x,y,z"),
        ("a,b\nc,d\n", "not a CSV of numbers"),
    ],
)
def test_a_bad_csv_is_refused(content, match, tmp_path):
    (tmp_path / "p.csv").write_text(content)
    text = MINIMAL.replace('{ graph = "0.03 * x**2" }', '{ points = "p.csv" }')
    with pytest.raises(ValueError, match=match):
        tasks.load(write(tmp_path, text))


@pytest.mark.parametrize(
    ("svg", "path_id", "match"),
    [
        ('<svg xmlns="http://www.w3.org/2000/svg"><rect/></svg>', None, "no path"),
        ('<svg xmlns="http://www.w3.org/2000/svg"><path id="a" d="M0 0 L1 1"/></svg>', "b",
         "no path with id 'b'"),
        ("<svg", None, "not an SVG"),
    ],
)  # fmt: skip
def test_a_bad_svg_is_refused(svg, path_id, match, tmp_path):
    (tmp_path / "s.svg").write_text(svg)
    target = '{ svg = "s.svg"' + (f', path_id = "{path_id}"' if path_id else "") + " }"
    text = MINIMAL.replace('{ graph = "0.03 * x**2" }', target)
    with pytest.raises(ValueError, match=match):
        tasks.load(write(tmp_path, text))


def test_a_file_over_a_megabyte_is_refused(tmp_path):
    path = write(tmp_path, MINIMAL + "#" * taskfile.MAX_FILE_BYTES + "\n")
    with pytest.raises(ValueError, match="over 1000000"):
        tasks.load(path)


def test_a_target_much_shorter_than_the_beam_warns_with_both_lengths(tmp_path):
    (tmp_path / "p.csv").write_text("0,0\n5,0\n10,1\n")
    text = MINIMAL.replace('{ graph = "0.03 * x**2" }', '{ points = "p.csv" }')
    with pytest.raises(ValueError, match="shorter than the beam"):  # 10 mm: cannot be reached
        tasks.load(write(tmp_path, text))
    (tmp_path / "p.csv").write_text("0,0\n10,0\n30,1\n")  # 30 mm for a 17.5 mm beam
    with pytest.warns(UserWarning, match=r"30\.02 mm long and the beam 17\.5 mm"):
        tasks.load(write(tmp_path, text))


def test_a_recorded_source_rebuilds_the_task_without_its_files(tmp_path):
    task = tasks.load(EXAMPLES / "measured-hook.toml")
    record = task.source.to_dict()
    again = tasks.load(taskfile.TaskSource.from_dict(record))
    np.testing.assert_array_equal(again.targets, task.targets)
    tampered = {**record, "text": record["text"].replace("2000", "3000")}
    with pytest.raises(ValueError, match="sha256"):
        taskfile.TaskSource.from_dict(tampered)
    missing = dataclasses.replace(task.source, files={})
    with pytest.raises(ValueError, match="not in the record"):
        tasks.load(missing)


def test_a_design_file_of_a_task_file_rebuilds_it_without_the_originals(tmp_path):
    from hmenv.designio import load_task_design, save_design

    folder = tmp_path / "mine"
    folder.mkdir()
    for name in ("measured-hook.toml", "hook-measured.csv"):
        (folder / name).write_text((EXAMPLES / name).read_text())
    task = tasks.load(folder / "measured-hook.toml")
    design = task.space.decode(np.zeros(task.dimension))
    path = save_design(tmp_path / "design.json", task.name, design, task_file=task.source)
    for name in ("measured-hook.toml", "hook-measured.csv"):
        (folder / name).unlink()
    again, loaded, _ = load_task_design(path)
    assert again.name == "measured-hook" and again.source.sha256 == task.source.sha256
    np.testing.assert_array_equal(again.targets, task.targets)
    np.testing.assert_array_equal(loaded.magnetization, design.magnetization)


def test_the_format_pages_task_files_are_valid():
    """Every task file shown in the docs parses (the files it names need not exist)."""
    import re

    docs = Path(__file__).resolve().parents[1] / "docs"
    blocks = [
        block
        for page in ("taskfile.md", "tutorials/own-problem.md")
        for block in re.findall(r"```toml\n(.*?)```", (docs / page).read_text(), flags=re.S)
    ]
    assert len(blocks) >= 3
    for block in blocks:
        taskfile.parse(block, "docs")


# --- the command line -------------------------------------------------------------------------


def hmenv_command(*argv: str, cwd: Path):
    import subprocess
    import sys

    return subprocess.run(
        [sys.executable, "-m", "hmenv.cli", *argv], cwd=cwd, capture_output=True, text=True
    )


@pytest.mark.slow
def test_a_task_file_goes_through_design_replay_and_export(tmp_path):
    """The tutorial's commands on a copy of the example, the replay and the export run from
    the design file alone after the task file and its CSV are gone."""
    for name in ("measured-hook.toml", "hook-measured.csv"):
        (tmp_path / name).write_text((EXAMPLES / name).read_text())
    done = hmenv_command("design", "measured-hook.toml", "--agent", "random", "--budget", "8",
                         "--out", "out", cwd=tmp_path)  # fmt: skip
    assert done.returncode == 0, done.stderr
    doc = json.loads((tmp_path / "out" / "design.json").read_text())
    assert doc["task"] == "measured-hook" and "hook-measured.csv" in doc["task_file"]["files"]
    for name in ("measured-hook.toml", "hook-measured.csv"):
        (tmp_path / name).unlink()
    replay = hmenv_command("replay", "out/design.json", "--rrd", "out/replay.rrd", cwd=tmp_path)
    assert replay.returncode == 0, replay.stderr
    assert (tmp_path / "out" / "replay.rrd").stat().st_size > 0
    export = hmenv_command("export", "out/design.json", "--out", "fab", cwd=tmp_path)
    assert export.returncode == 0, export.stderr  # an infeasible template is written too
    assert (tmp_path / "fab" / "summary.json").exists()


@pytest.mark.slow
def test_a_bad_task_file_on_the_command_line_is_one_line_and_rc_2(tmp_path):
    write(tmp_path, MINIMAL + "[beam]\nlenght = 0.02\n", "bad.toml")
    done = hmenv_command("design", "bad.toml", "--agent", "random", "--budget", "4",
                         "--out", "out", cwd=tmp_path)  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == ["hmenv: error: bad.toml: beam.lenght: unknown key"]
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_tasks_show_toml_prints_a_file_that_loads_back(tmp_path):
    done = hmenv_command("tasks", "show", "swimmer-sine", "--toml", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    path = write(tmp_path, done.stdout)
    np.testing.assert_array_equal(tasks.load(path).targets, tasks.make("swimmer-sine").targets)


def test_the_env_takes_a_task_file(tmp_path):
    import gymnasium as gym

    env = gym.make("HardMagBeam-v0", task=str(write(tmp_path, MINIMAL)))
    assert env.unwrapped.task.name == "mine"
    assert env.action_space.shape == (tasks.load(tmp_path / "task.toml").dimension,)


@pytest.mark.parametrize("case", BAD_FILES, ids=list(BAD_FILES))
def test_each_bad_file_is_one_line_and_rc_2_on_the_command_line(case, tmp_path, capsys):
    from hmenv.cli import main

    text, key = BAD_FILES[case]
    path = write(tmp_path, text, "bad.toml")
    out = tmp_path / "out"
    code = main(["design", str(path), "--agent", "random", "--budget", "4", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and key in err[0] and str(path) in err[0]
    assert not out.exists()


@pytest.mark.parametrize("name", ["measured-hook", "drawn-hook", "two-step-formulas"])
def test_each_example_file_runs_a_search(name):
    from hmenv import agents

    task = tasks.load(EXAMPLES / f"{name}.toml")
    run = agents.make("random").run(task, budget=6, seed=0)
    assert run.n_evaluations == 6 and 0.0 < run.best_error < 1.0
