"""Makeable tasks (issue 38): the as-made objective, its gradient, the template's constraints,
the turn design space, the bonded process, and the fabrication settings in task files, design
files and exports."""

import dataclasses
import json

import numpy as np
import pytest

import hmenv
from hmenv import agents, cli, designio, fabrication, tasks
from hmenv.fabrication.plan import as_made_error, made_error
from hmenv.makeable import AsMade, Fabrication, TemplateMade, violation

TABLE3 = tasks.make("table3", symmetry="planar", fabrication=Fabrication())
PLAIN = dataclasses.replace(TABLE3, fabrication=None)


def random_designs(task, n, seed):
    """(n, d) random design vectors, every third segment of the first half unmagnetised."""
    X = np.random.default_rng(seed).uniform(-1, 1, (n, task.dimension))
    X[: n // 2, 0:-1:6] = -1.0  # |M| = 0
    return X


def exported_error(task, x) -> tuple[float, bool]:
    """The as-made error and feasibility ``hmenv export`` gives the design ``x`` of ``task``."""
    made = task.fabrication
    plain = dataclasses.replace(task, fabrication=None)
    design = task.space.decode(x)
    table = fabrication.segment_table(plain, design)
    template = fabrication.magnetising_template(
        table, fillet_length=made.fillet_length, strain_limit=made.strain_limit
    )
    return as_made_error(plain, design, table, template), template.feasible


@pytest.mark.parametrize("name", ["table3", "swimmer-parabola"])
def test_in_loop_error_is_the_exports_as_made_error(name):
    task = tasks.make(name, fabrication=Fabrication(fillet_length=1.2e-3))
    X = random_designs(task, 6, seed=3)
    errors, infos = task.evaluate_detailed(X)
    for x, error, info in zip(X, errors, infos, strict=True):
        want, feasible = exported_error(task, x)
        assert info["feasible"] is feasible
        if feasible:
            assert error == pytest.approx(want, abs=1e-9)
            assert task.solve(x, record_path=False).error == pytest.approx(want, abs=1e-9)
    assert np.array_equal(task.evaluate(X), errors)


def test_as_made_magnetization_is_the_exports():
    X = random_designs(TABLE3, 4, seed=5)
    made = TABLE3.as_made
    for x in X:
        design = TABLE3.space.decode(x)
        table = fabrication.segment_table(PLAIN, design)
        template = fabrication.magnetising_template(table, fillet_length=made.fillet_length)
        want = fabrication.template.as_made_magnetization(
            template, table, PLAIN.structure.element_lengths()
        )
        got = made.magnetization(design.magnetization[None, made.starts])[0]
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * np.abs(want).max())


def test_exports_monte_carlo_is_the_robust_searchs_mean():
    """The export's Monte Carlo is of the beam the template makes, with the robust search's
    draws: its mean is the in-loop robust error of the same sample."""
    sigma, draws = np.radians(5.0), 6
    robust = hmenv.robust.RobustTask(TABLE3, sigma, draws=draws, seed=2)
    compared = 0
    for x in random_designs(TABLE3, 3, seed=8):
        design = TABLE3.space.decode(x)
        table = fabrication.segment_table(PLAIN, design)
        template = fabrication.magnetising_template(
            table, fillet_length=TABLE3.fabrication.fillet_length
        )
        made = fabrication.template.as_made_magnetization(
            template, table, PLAIN.structure.element_lengths()
        )
        mc = fabrication.made_monte_carlo(PLAIN, design, made, [sigma], draws, seed=2)[0]
        if template.feasible:
            np.testing.assert_allclose(robust.errors(x[None])[0], mc, rtol=0, atol=1e-9)
            compared += 1
    assert compared >= 2


def test_the_turn_space_keeps_every_joint_within_the_strain_limit():
    space = TABLE3.space
    assert space.turn_limits == pytest.approx([1.0] * 9)  # 2 x 0.5 x 0.875 / 0.875 mm
    assert space.labels[:4] == ("seg0.|M|", "seg0.theta", "seg1.|M|", "seg1.turn")
    X = np.concatenate([random_designs(TABLE3, 40, seed=1), np.sign(np.ones((1, 20)))])
    g = TABLE3.constraint(X)
    assert g.shape == (41, 10) and np.all(g[:, :9] <= 0)
    # round trip: a design of the turn space encodes back to itself
    for x in X[::7]:
        design = space.decode(x)
        again = space.decode(space.encode(design))
        np.testing.assert_allclose(again.magnetization, design.magnetization, atol=1e-6)


def test_constraints_agree_with_the_template_and_infeasible_never_beats_feasible():
    task = tasks.make("table2", fabrication=Fabrication())  # ±x: a sign change turns by π
    X = np.random.default_rng(0).uniform(-1, 1, (6, task.dimension))
    X[0] = 0.9  # every segment +x: a straight template
    g = task.constraint(X)
    errors, infos = task.evaluate_detailed(X)
    for x, row, error, info in zip(X, g, errors, infos, strict=True):
        design = task.space.decode(x)
        template = fabrication.magnetising_template(
            fabrication.segment_table(PLAIN, design), fillet_length=task.fabrication.fillet_length
        )
        strain = template.strain / template.strain_limit - 1
        np.testing.assert_allclose(row[:-1], strain, atol=1e-12)
        assert row[-1] == len(template.crossings)
        assert info["feasible"] is template.feasible
        if not template.feasible:
            assert error == pytest.approx(task.infeasible_error(violation(row[None]))[0])
    worst_feasible = task.infeasible_error(np.zeros(1))[0]
    assert errors[0] < worst_feasible < errors[~np.array([i["feasible"] for i in infos])].min()
    assert np.isnan(task.value_and_grad(X[1:2])[1]).all()  # infeasible: no gradient


def test_gradient_is_exact_through_the_as_made_map():
    task = TABLE3.relaxed()
    x = np.random.default_rng(1).uniform(-0.5, 0.5, task.dimension)
    error, grad = task.value_and_grad(x[None])
    h = 1e-6
    steps = np.concatenate([x + h * np.eye(x.size), x - h * np.eye(x.size)])
    e = task.evaluate(steps)
    fd = (e[: x.size] - e[x.size :]) / (2 * h)
    np.testing.assert_allclose(grad[0], fd, atol=1e-6 * np.abs(fd).max())
    # the SI gradient of a Design is the same chain
    design = task.space.decode(x)
    si = task.gradient(design)
    assert np.allclose(task.space.decode_vjp(x, si.magnetization, si.fields), grad[0])


@pytest.mark.parametrize(
    "name",
    ["random", "ga", "pso", "sa", "de", "lbfgs",
     pytest.param("cmaes", marks=pytest.mark.slow),  # its first generations: seconds
     pytest.param("inverse", marks=pytest.mark.slow)],  # its gap's proposals: seconds
)  # fmt: skip
def test_no_agent_returns_an_infeasible_design(name):
    budget = 40
    if name in ("lbfgs", "inverse"):
        budget = 12
    run = agents.make(name).run(TABLE3, budget=budget, seed=2)
    _, info = TABLE3.evaluate_one(run.best_x)
    assert info["feasible"] and run.best_error < TABLE3.infeasible_error(np.zeros(1))[0]


def test_bad_fabrication_is_refused():
    with pytest.raises(ValueError, match="strain_limit"):
        Fabrication(strain_limit=-1)
    with pytest.raises(ValueError, match="process"):
        Fabrication(process="glue")
    with pytest.raises(ValueError, match="fabrication.fillet_length"):
        tasks.make("table3", fabrication=Fabrication(fillet_length=2e-3))
    with pytest.raises(ValueError, match="fabrication"):
        tasks.make("swimmer-robot-parabola", fabrication=Fabrication())
    with pytest.raises(ValueError, match="unknown key"):
        Fabrication.from_dict({"fillet": 1e-3})


def test_task_file_fabrication_round_trip(tmp_path):
    path = tmp_path / "t.toml"
    TABLE3.to_file(path)
    assert "[fabrication]" in path.read_text()
    back = tasks.load(path)
    assert back.fabrication == TABLE3.fabrication
    assert back.space.turn_limits == TABLE3.space.turn_limits


def made_design_file(tmp_path):
    """A design file of a makeable table3 (fillet 1.3 mm), and its error as made."""
    task = tasks.make("table3", fabrication=Fabrication(fillet_length=1.3e-3))
    design = task.space.decode(random_designs(task, 2, seed=4)[1])
    path = designio.save_design(tmp_path / "d.json", "table3", design,
                                fabrication=task.fabrication)  # fmt: skip
    return task, path, task.solve(design, record_path=False).error


def test_design_file_carries_the_fabrication(tmp_path):
    task, path, error = made_design_file(tmp_path)
    assert json.loads(path.read_text())["fabrication"]["fillet_length"] == 1.3e-3
    loaded, design, _ = designio.load_task_design(path)
    assert loaded.fabrication == task.fabrication
    assert loaded.solve(design, record_path=False).error == error  # scored as made again
    doc = json.loads(path.read_text())
    doc["fabrication"]["strain_limit"] = -1
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="fabrication: strain_limit"):
        designio.load_task_design(path)


@pytest.mark.slow  # the export's direct tolerances: some hundred solves
def test_export_uses_the_design_files_fabrication(tmp_path, capsys):
    _, path, error = made_design_file(tmp_path)
    out = tmp_path / "fab"
    assert cli.main(["export", str(path), "--out", str(out), "--draws", "0"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["template"]["fillet_length_mm"] == pytest.approx(1.3)
    assert summary["template"]["as_made_error_percent"] == pytest.approx(100 * error, abs=1e-7)
    assert summary["provenance"]["designed_for"]["fillet_length"] == 1.3e-3
    assert f"{100 * error:.3f} %" in capsys.readouterr().out


@pytest.mark.slow  # two searches through the command
def test_design_command_options(tmp_path, capsys):
    assert cli.main(["design", "table3", "--agent", "random", "--budget", "3",
                     "--strain-limit", "0.4", "--out", str(tmp_path / "a")]) == 2  # fmt: skip
    assert "--strain-limit: needs --makeable" in capsys.readouterr().err
    assert cli.main(["design", "table3", "--agent", "random", "--budget", "3", "--makeable",
                     "--fillet-length", "5", "--out", str(tmp_path / "b")]) == 2  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "fillet_length" in err[0]
    assert hmenv.tasks.make("table3").fabrication is None


# --- bonded segments: made as designed ------------------------------------------------------


BONDED = Fabrication(process="bonded")


def bonded_export_error(task, x) -> float:
    """The as-made error ``hmenv export`` gives the design ``x`` of a bonded ``task``: its
    strips magnetised in silico, bonded."""
    plain = dataclasses.replace(task, fabrication=None)
    design = task.space.decode(x)
    table = fabrication.segment_table(plain, design)
    strips = fabrication.bonding(table, field_angle=task.fabrication.field_angle)
    made = fabrication.magnetise_strips(strips, table, plain.structure.n_elements)
    return made_error(plain, design, made)


@pytest.mark.parametrize("name", ["table3", "swimmer-parabola"])
def test_bonded_in_loop_error_is_the_exports_and_the_designs(name):
    task = tasks.make(name, fabrication=Fabrication(process="bonded", field_angle=0.7))
    plain = dataclasses.replace(task, fabrication=None)
    assert type(task.as_made) is AsMade and task.space.turn_limits is None
    X = random_designs(task, 6, seed=3)
    errors, infos = task.evaluate_detailed(X)
    np.testing.assert_array_equal(errors, plain.evaluate(X))
    assert task.constraint(X).shape == (6, 0)
    for x, error, info in zip(X, errors, infos, strict=True):
        assert info["feasible"] is True and info["constraint"].shape == (0,)
        np.testing.assert_array_equal(info["as_made_magnetization"], info["magnetization"])
        assert error == pytest.approx(bonded_export_error(task, x), abs=1e-9)


def test_bonded_gradient_is_the_designs():
    task = tasks.make("table3", symmetry="planar", fabrication=BONDED).relaxed()
    plain = dataclasses.replace(task, fabrication=None)
    X = random_designs(task, 2, seed=6) * 0.5
    error, grad = task.value_and_grad(X)
    want_error, want_grad = plain.value_and_grad(X)
    np.testing.assert_array_equal(error, want_error)
    np.testing.assert_allclose(grad, want_grad, rtol=0, atol=1e-12 * np.abs(want_grad).max())
    # the map's VJP is the identity's: each segment sums its elements' dL/dM
    made, g = task.as_made, np.random.default_rng(0).normal(size=(task.structure.n_elements, 3))
    seg_m = task.space.decode(X[0]).magnetization[made.starts]
    want = np.array([g[made.element_segment == k].sum(axis=0) for k in range(made.n_segments)])
    np.testing.assert_allclose(made.vjp(seg_m, g), want, rtol=1e-12)


def test_a_bonded_task_frees_the_turns_a_template_limited():
    bonded = dataclasses.replace(TABLE3, fabrication=BONDED)
    assert TABLE3.space.turn_limits is not None and bonded.space.turn_limits is None
    assert bonded.space.labels[:4] == ("seg0.|M|", "seg0.theta", "seg1.|M|", "seg1.theta")
    assert isinstance(TABLE3.as_made, TemplateMade)
    back = dataclasses.replace(bonded, fabrication=Fabrication())
    assert back.space.turn_limits == TABLE3.space.turn_limits


def test_bonded_settings_refuse_the_templates():
    with pytest.raises(ValueError, match="strain_limit: applies to the template process only"):
        Fabrication(process="bonded", strain_limit=0.3)
    with pytest.raises(ValueError, match="fillet_length: applies to the template process only"):
        Fabrication(process="bonded", fillet_length=1e-3)
    with pytest.raises(ValueError, match="field"):
        Fabrication(process="bonded", field=-1.0)
    assert BONDED.to_dict() == {"process": "bonded", "field": 1.5, "field_angle": 0.0}
    assert Fabrication.from_dict(BONDED.to_dict()) == BONDED
    made = TABLE3.fabrication  # its fillet set by the task
    switched = made.replaced(process="bonded", field=1.2)
    assert switched == Fabrication(process="bonded", field=1.2)
    assert switched.replaced(process="template", strain_limit=None) == Fabrication(field=1.2)
    assert made.replaced(strain_limit=0.4).fillet_length == made.fillet_length


def test_a_bonded_search_returns_its_design_error():
    task = tasks.make("table3", symmetry="planar", fabrication=BONDED)
    run = agents.make("lbfgs").run(task, budget=12, seed=2)
    plain = dataclasses.replace(task, fabrication=None)
    assert run.best_error == plain.evaluate(run.best_x[None])[0]


def test_task_file_bonded_round_trip(tmp_path):
    task = tasks.make("table3", fabrication=Fabrication(process="bonded", field_angle=0.25))
    path = tmp_path / "t.toml"
    task.to_file(path)
    text = path.read_text()
    assert 'process = "bonded"' in text and "strain_limit" not in text
    back = tasks.load(path)
    assert back.fabrication == task.fabrication and back.space.turn_limits is None
    bad = text.replace('process = "bonded"', 'process = "bonded"\nstrain_limit = 0.3')
    path.write_text(bad)
    with pytest.raises(ValueError, match=r"t\.toml: fabrication: strain_limit: applies"):
        tasks.load(path)
    path.write_text(text.replace('"bonded"', '"glue"'))
    with pytest.raises(ValueError, match="fabrication.process"):
        tasks.load(path)


def test_design_command_process_refusals(tmp_path, capsys):
    base = ["design", "table3", "--agent", "random", "--budget", "3"]
    refused = [
        (["--process", "bonded"], "--process: needs --makeable"),
        (["--makeable", "--process", "bonded", "--fillet-length", "1"],
         "--fillet-length: applies to --process template only, not bonded"),
    ]  # fmt: skip
    for options, needle in refused:
        assert cli.main([*base, *options, "--out", str(tmp_path / "never")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0], err
    assert not (tmp_path / "never").exists()


@pytest.mark.slow  # a search and an export through the command
def test_design_command_bonded_and_its_export(tmp_path):
    base = ["design", "table3", "--agent", "random", "--budget", "3"]
    out = tmp_path / "b"
    assert cli.main([*base, "--makeable", "--process", "bonded", "--out", str(out)]) == 0
    doc = json.loads((out / "design.json").read_text())
    assert doc["fabrication"] == {"process": "bonded", "field": 1.5, "field_angle": 0.0}
    task, design, meta = designio.load_task_design(out / "design.json")
    plain = dataclasses.replace(task, fabrication=None)
    assert task.fabrication.process == "bonded"
    assert meta["error"] == pytest.approx(plain.solve(design, record_path=False).error, abs=1e-12)
    fab = tmp_path / "fab"
    assert cli.main(["export", str(out / "design.json"), "--out", str(fab), "--draws", "3"]) == 0
    summary = json.loads((fab / "summary.json").read_text())
    assert summary["bonded"]["as_made_error_percent"] == pytest.approx(100 * meta["error"])
    assert summary["provenance"]["designed_for"] == doc["fabrication"]
    assert (fab / "protocol.png").stat().st_size and (fab / "tolerance.png").stat().st_size
    assert not list(fab.glob("template*"))


# --- robust design ---------------------------------------------------------------------------


def test_robust_task_is_a_fixed_sample_with_an_exact_gradient():
    from hmenv.robust import RobustTask

    robust = RobustTask(TABLE3, np.radians(5.0), draws=2).relaxed()
    x = np.random.default_rng(1).uniform(-0.5, 0.5, robust.dimension)
    error, grad = robust.value_and_grad(x[None])
    assert np.array_equal(robust.evaluate(x[None]), error)  # the same draws every time
    h = 1e-6
    e = robust.evaluate(np.concatenate([x + h * np.eye(x.size), x - h * np.eye(x.size)]))
    fd = (e[: x.size] - e[x.size :]) / (2 * h)
    np.testing.assert_allclose(grad[0], fd, atol=1e-6 * np.abs(fd).max())
    mean, p90 = robust.statistics(x[None])
    assert mean == pytest.approx(error) and p90 >= mean
    still = RobustTask(TABLE3, 0.0, draws=2)
    assert still.evaluate(x[None]) == pytest.approx(TABLE3.evaluate(x[None]), abs=1e-12)
    with pytest.raises(ValueError, match="draws"):
        RobustTask(TABLE3, 0.1, draws=0)
    with pytest.raises(ValueError, match="sigma"):
        RobustTask(TABLE3, -0.1)


def test_design_command_robust(tmp_path, capsys):
    out = tmp_path / "r"
    assert cli.main(["design", "table3", "--agent", "random", "--budget", "4", "--makeable",
                     "--robust", "5", "--robust-draws", "2", "--out", str(out)]) == 0  # fmt: skip
    doc = json.loads((out / "design.json").read_text())
    assert doc["meta"]["robust"]["draws"] == 2 and "fabrication" in doc
    assert "90th percentile" in capsys.readouterr().out
