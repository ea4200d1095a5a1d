"""Issue 40, parts 4 and 5: physical inputs have documented finite ranges, refused where they
enter with a ValueError naming the argument (the CLI: one line, exit code 2), and runs whose
cost an option multiplies are refused above a documented bound unless forced. One test per
listed case."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from helpers import record

import hmenv
from hmenv import agents, cli, designio, tasks
from hmenv.benchmark import race
from hmenv.physics import explicit
from hmenv.planted import planted
from hmenv.spaces import DesignSpace, Hybrid
from hmenv.validation import COSTS, RANGES, reduced_angle


def one_line_refusal(capsys, argv, needle) -> None:
    """``hmenv ARGV`` exits 2 (parser or command) with one line on stderr holding ``needle``."""
    try:
        code = cli.main(argv)
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and needle in err[0], err


@pytest.fixture
def table3_file(tmp_path):
    task = tasks.make("table3", n_elements=10, segments=5, symmetry="planar")
    design = task.space.decode(np.random.default_rng(0).uniform(-1, 1, task.dimension))
    overrides = {"n_elements": 10, "segments": 5, "symmetry": "planar"}
    return designio.save_design(tmp_path / "d.json", "table3", design, task_overrides=overrides)


@pytest.mark.parametrize(
    "option, value",
    [
        ("--fillet-length", "1e-310"),
        ("--strain-limit", "5e-324"),
        ("--sigmas", "1.6e308"),
        ("--field-angle", "1e20"),
        ("--field", "1e300"),
        ("--allowed-increase", "nan"),
    ],
)
def test_subnormal_or_huge_export_options_are_one_line(table3_file, tmp_path, capsys,
                                                       option, value):  # fmt: skip
    out = tmp_path / "fab"
    one_line_refusal(capsys, ["export", str(table3_file), "--out", str(out), option, value],
                     f"argument {option}: expected")  # fmt: skip
    assert not out.exists()


def test_a_tiny_time_step_is_one_line(table3_file, capsys):
    argv = ["simulate", str(table3_file), "--solver", "explicit", "--time-step", "1e-300"]
    one_line_refusal(capsys, argv, "argument --time-step: expected a number in [1e-12, 1] s")


def test_a_negative_angle_in_exponent_form_parses():
    args = cli.build_parser().parse_args(["export", "d.json", "--field-angle", "-4.5e1"])
    assert args.field_angle == 315.0
    assert cli.build_parser().parse_args(["export", "d.json", "--field-angle=725"]).field_angle == 5


def test_an_angle_is_reduced_modulo_a_turn_or_refused():
    assert reduced_angle("a", -45.0) == 315.0
    assert reduced_angle("a", 3 * np.pi, 2 * np.pi) == pytest.approx(np.pi)
    with pytest.raises(ValueError, match="field_angle: expected a number in"):
        hmenv.fabrication.magnetising_template(None, field_angle=1e20)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"shear_modulus": 1e-300}, "shear_modulus"),
        ({"shear_modulus": 1e300}, "shear_modulus"),
        ({"length": 1e-310}, "length"),
        ({"width": 5e-324}, "width"),
        ({"thickness": 1e200}, "thickness"),
        ({"length": True}, "length"),
    ],
)
def test_moduli_and_lengths_outside_their_ranges_name_the_argument(kwargs, name):
    beam = {"length": 0.0175, "width": 1e-3, "thickness": 1e-3, "n_elements": 4,
            "shear_modulus": 303e3, **kwargs}  # fmt: skip
    with pytest.raises(ValueError, match=f"^{name}: expected"):
        hmenv.Beam.cantilever(**beam)


@pytest.mark.parametrize(
    "magnetization, fields, shear_modulus, name",
    [
        ([[0, 0, 1e5]], [[0, 0, 1e300]], None, "fields"),
        ([[0, 0, 1e5]], [[0, 0, 5e-324]], None, "fields"),
        ([[0, 0, 1e300]], [[0, 0, 0.01]], None, "magnetization"),
        ([[0, 0, 1e5]], [[0, 0, 0.01]], [1e-300], "shear_modulus"),
        ([[True, False, 0]], [[0, 0, 0.01]], None, "magnetization"),
    ],
)
def test_fields_magnetization_and_moduli_outside_their_ranges(magnetization, fields,
                                                              shear_modulus, name):  # fmt: skip
    with pytest.raises(ValueError, match=f"^{name}: "):
        hmenv.Design(magnetization, fields, shear_modulus)


def test_the_ranges_are_finite_and_documented():
    for key, span in RANGES.items():
        assert np.isfinite([span.low, span.high]).all() and span.low < span.high, key
    assert set(COSTS) == {"explicit_steps", "monte_carlo_solves", "race_solves",
                          "planted_solves", "target_solves", "train_solves",
                          "search_bytes"}  # fmt: skip


def edit(path, **changes):
    doc = json.loads(path.read_text())
    doc.update(changes)
    path.write_text(json.dumps(doc))


def test_a_boolean_magnetization_row_is_refused(table3_file):
    doc = json.loads(table3_file.read_text())
    doc["magnetization"][0] = [True, False, 0.0]
    table3_file.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="magnetization: expected numbers, got booleans"):
        designio.load_task_design(table3_file)


def test_a_string_is_not_a_boolean():
    with pytest.raises(ValueError, match="graded: expected true or false, got 'no'"):
        DesignSpace(4, 2, Hybrid(), [(0.0, 0.0, 0.01)], graded="no")  # type: ignore[arg-type]


def test_nan_in_meta_is_refused_before_the_task_is_built(table3_file):
    text = table3_file.read_text().replace('"meta": {}', '"meta": {"error": NaN}')
    table3_file.write_text(text)
    with pytest.raises(ValueError, match="meta.error: nan is not finite"):
        designio.load_task_design(table3_file)


@pytest.fixture
def table1_file(tmp_path):
    task = tasks.make("table1", n_elements=10, segments=5)
    design = task.space.decode(np.random.default_rng(1).uniform(-1, 1, task.dimension))
    overrides = {"n_elements": 10, "segments": 5}
    return designio.save_design(tmp_path / "g.json", "table1", design, task_overrides=overrides)


def test_a_graded_design_files_modulus_is_eq15_of_its_magnetization(table1_file):
    designio.load_task_design(table1_file)
    doc = json.loads(table1_file.read_text())
    edit(table1_file, shear_modulus=[2 * g for g in doc["shear_modulus"]])
    with pytest.raises(ValueError, match=r"shear_modulus: element 1 has G = .* \(Eq. 15 of its"):
        designio.load_task_design(table1_file)
    edit(table1_file, shear_modulus=None)
    with pytest.raises(ValueError, match="shear_modulus: missing; task 'table1' is graded"):
        designio.load_task_design(table1_file)


def test_an_ungraded_design_files_modulus_is_the_tasks(table3_file):
    edit(table3_file, shear_modulus=[1e5] * 10)
    with pytest.raises(ValueError, match=r"shear_modulus: .* gives 303000 Pa \(the structure's\)"):
        designio.load_task_design(table3_file)
    edit(table3_file, shear_modulus=[303e3] * 10)
    designio.load_task_design(table3_file)


# --- costs ----------------------------------------------------------------------------------


def test_a_tiny_explicit_time_step_states_its_cost_before_any_step():
    task = tasks.make("table3", n_elements=10, segments=5, symmetry="planar")
    design = task.space.decode(np.zeros(task.dimension))
    start = time.process_time()
    with pytest.raises(ValueError, match=r"time_step: this run costs 200,000,000 time steps"):
        explicit.solve_explicit(task.structure, design, explicit.ExplicitOptions(time_step=1e-8))
    assert time.process_time() - start < 5


def test_the_papers_explicit_runs_are_within_the_bound():
    task = tasks.make("table3", n_elements=10, segments=5, symmetry="planar")
    design = task.space.decode(np.zeros(task.dimension))
    options = explicit.ExplicitOptions()
    _, n_time = explicit._time_stepping(task.structure, design, options, "paper")
    assert n_time == 200_000 <= COSTS["explicit_steps"]
    forced = explicit.ExplicitOptions(time_step=1e-8, force=True)
    assert explicit._time_stepping(task.structure, design, forced, "paper")[1] == 200_000_000


def test_monte_carlo_draws_state_their_cost_and_write_nothing(table3_file, tmp_path, capsys):
    out = tmp_path / "fab"
    argv = ["export", str(table3_file), "--out", str(out), "--draws", "20000000"]
    one_line_refusal(capsys, argv, "draws: this run costs 60,000,000 solves (20000000 draws x 3")
    assert not out.exists()


def test_a_race_of_a_huge_budget_is_refused_unless_forced(tmp_path):
    record = {"task": "table3", "budget": 10**8, "agent": "random", "seed": 0}
    with pytest.raises(ValueError, match="race: this run costs 100,000,000 solves"):
        race.record_race([record], "table3", tmp_path / "r.rrd")
    assert not (tmp_path / "r.rrd").exists()


@pytest.mark.parametrize("task", ["table3", "table1"])
def test_report_refuses_its_race_before_writing_the_report(tmp_path, capsys, task):
    # the report's files were written, then the race was refused (exit code 2)
    runs = tmp_path / "runs.jsonl"
    runs.write_text(json.dumps(record(budget=10**8)) + "\n")
    out = tmp_path / "report"
    needle = "race: this run costs" if task == "table3" else "race: no run of task 'table1'"
    one_line_refusal(capsys, ["report", str(runs), "--out", str(out), "--race", task], needle)
    assert not out.exists()


def test_planted_with_many_steps_is_refused_at_once():
    start = time.process_time()
    with pytest.raises(ValueError, match=r"n_steps: this run costs 4,000 field-step solves"):
        planted(0, n_steps=20)
    assert time.process_time() - start < 1
    with pytest.raises(ValueError, match="segments: expected an int >= 1, got 2.7"):
        planted(0, segments=2.7)  # type: ignore[arg-type]


def test_a_population_beyond_the_memory_bound_is_refused_unless_forced():
    with pytest.raises(ValueError, match=r"population: this run costs 8,000,000,000 bytes"):
        agents.make("ga", population=10**6, budget=10**6, dimension=1000)
    agents.make("ga", population=10**6, budget=10**6, dimension=1000, force=True)
    with pytest.raises(ValueError, match=r"particles: this run costs"):
        agents.make("pso", particles=10**6).check_run(1000, 10**6)
