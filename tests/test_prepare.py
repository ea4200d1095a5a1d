"""hmenv.prepare: a structure checked once, whose solves equal simulate's to the bit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers import published_design

import hmenv
from hmenv.physics import ExplicitOptions, StaticOptions


def _same(a, b):
    """Every field of two results (SimulationResult, BatchResult or Path) equal to the bit."""
    assert type(a) is type(b)
    for field in dataclasses.fields(a):
        x, y = getattr(a, field.name), getattr(b, field.name)
        if dataclasses.is_dataclass(x):
            _same(x, y)
        elif isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape, field.name
            assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), field.name
        else:
            assert x == y, field.name


def _designs(name, n=3, seed=0):
    task = hmenv.tasks.make(name)
    x = np.random.default_rng(seed).uniform(-1, 1, (n, task.dimension))
    return task, [task.space.decode(u) for u in x]


@pytest.mark.parametrize("symmetry", ["auto", "planar", "none"])
def test_a_prepared_solve_is_simulate_to_the_bit(beam, symmetry):
    design = published_design("table3-pso")
    prepared = hmenv.prepare(beam, symmetry=symmetry)
    for record_path in (False, True):
        want = hmenv.simulate(beam, design, symmetry=symmetry, record_path=record_path)
        _same(prepared.solve(design, record_path=record_path), want)


def test_a_design_that_leaves_the_plane_and_its_recorded_path(beam):
    """Table 3 PSO under "auto": the planar path loses out-of-plane stability and the solve
    goes on in 3-D, its path in two parts."""
    design = published_design("table3-pso")
    got = hmenv.prepare(beam).solve(design, max_path_frames=50)
    assert np.isfinite(got.exit_load).any() and got.left_plane.any()
    _same(got, hmenv.simulate(beam, design, max_path_frames=50))


@pytest.mark.parametrize(
    "name", ["table1", "swimmer-parabola", "network-1", "gripper-robot-quarter"]
)
def test_task_designs_solve_as_simulate_solves_them(name):
    task, designs = _designs(name)
    prepared = hmenv.prepare(task.structure, symmetry=task.symmetry)
    for design in designs:
        _same(
            prepared.solve(design, record_path=False),
            hmenv.simulate(task.structure, design, symmetry=task.symmetry, record_path=False),
        )
    _same(
        prepared.solve_batch(designs),
        hmenv.simulate_batch(task.structure, designs, symmetry=task.symmetry),
    )


def test_a_single_solves_per_step_fields_are_the_batch_solves():
    """A single solve makes its per-step fields when they are first read (the result's
    ``lazy``); a batch makes them at once, from its own outputs: both agree, on designs that
    stay in the plane and on designs that leave it."""
    task, designs = _designs("swimmer-parabola", n=10, seed=3)
    batch = hmenv.simulate_batch(task.structure, designs, symmetry=task.symmetry)
    assert batch.left_plane.any() and not batch.left_plane.all()
    for i, design in enumerate(designs):
        one = hmenv.simulate(task.structure, design, symmetry=task.symmetry, record_path=False)
        for name in ("left_plane", "stable", "converged", "jumped", "iterations"):
            assert np.array_equal(getattr(one, name), getattr(batch, name)[i]), (i, name)
        assert np.array_equal(one.nodes, batch.nodes[i])


def test_a_single_solves_empty_outputs_have_the_batch_outputs_layout(beam):
    """A single solve makes its kernel outputs from shapes kept per step count (three arrays
    of pairs, for speed); each must have the dtype, shape and C layout of the batch's, or the
    kernel would compile a second signature."""
    from hmenv.physics import newton
    from hmenv.physics.static import _outputs, static_solver

    solver = static_solver(beam)
    for n_steps in (1, 3, 1):
        made = newton.Outputs(*solver._single_outputs(n_steps))
        want = _outputs((1,), n_steps, beam.n_nodes)
        for name, a, b in zip(newton.Outputs._fields, made, want, strict=True):
            assert (a.dtype, a.shape, a.flags.c_contiguous) == (b.dtype, b.shape, True), name


def test_options_and_a_batch_of_one(beam):
    design = published_design("table3-pso")
    options = StaticOptions(max_rotation_increment=0.1)
    prepared = hmenv.prepare(beam, options=options, symmetry="planar")
    _same(prepared.solve(design), hmenv.simulate(beam, design, options=options, symmetry="planar"))
    _same(
        prepared.solve_batch([design]),
        hmenv.simulate_batch(beam, [design], options=options, symmetry="planar"),
    )


def test_prepare_is_made_once_and_tasks_use_it(beam, monkeypatch):
    assert hmenv.prepare(beam) is hmenv.prepare(beam)
    assert hmenv.prepare(beam) is not hmenv.prepare(beam, symmetry="planar")
    task = hmenv.tasks.make("table3")
    x = np.random.default_rng(1).uniform(-1, 1, (4, task.dimension))
    errors = task.evaluate(x)
    prepared = hmenv.prepare(task.structure, symmetry=task.symmetry)
    solved = []
    real = hmenv.PreparedModel.solve_batch

    def counting(self, designs):
        solved.append(self)
        return real(self, designs)

    monkeypatch.setattr(hmenv.PreparedModel, "solve_batch", counting)
    assert errors.tolist() == task.evaluate(x).tolist()
    assert solved == [prepared]


def test_the_explicit_solver_prepares_too(beam):
    options = ExplicitOptions(duration=2e-3, time_step=1e-5)
    design = published_design("table3-pso")
    prepared = hmenv.prepare(beam, "explicit", options=options)
    _same(
        prepared.solve(design, record_path=False),
        hmenv.simulate(beam, design, "explicit", options=options, record_path=False),
    )
    with pytest.raises(ValueError, match="max_path_frames"):
        prepared.solve(design, max_path_frames=10)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"structure": "beam"}, "structure"),
        ({"solver": "implicit"}, "solver"),
        ({"symmetry": "mirror"}, "symmetry"),
        ({"symmetry": ["auto"]}, "symmetry"),
        ({"options": ExplicitOptions()}, "options"),
        ({"options": {"tolerance": 1e-8}}, "options"),
        ({"solver": "explicit", "options": StaticOptions()}, "options"),
    ],
)
def test_bad_arguments_to_prepare_raise_value_errors_naming_them(beam, kwargs, name):
    args = {"structure": beam} | kwargs
    with pytest.raises(ValueError, match=name):
        hmenv.prepare(args.pop("structure"), **args)


def test_bad_designs_raise_value_errors_naming_the_argument(beam):
    prepared = hmenv.prepare(beam)
    with pytest.raises(ValueError, match="design"):
        prepared.solve(np.zeros((20, 3)))
    with pytest.raises(ValueError, match="magnetization"):
        prepared.solve(hmenv.Design(np.zeros((10, 3)), [[0, 0, 1e-3]]))
    nan = hmenv.Design(np.zeros((20, 3)), [[0, 0, 1e-3]])
    nan.magnetization[3, 0] = np.nan  # a Design checks its values when made, not after
    with pytest.raises(ValueError, match="magnetization"):
        prepared.solve(nan, record_path=False)
    with pytest.raises(ValueError, match="magnetization"):
        hmenv.simulate(beam, nan, record_path=False)
    inf = hmenv.Design(np.zeros((20, 3)), [[0, 0, 1e-3]])
    inf.fields[0, 2] = np.inf
    with pytest.raises(ValueError, match="fields"):
        prepared.solve(inf, record_path=False)
    with pytest.raises(ValueError, match="designs"):
        prepared.solve_batch(published_design("table3-pso"))
    with pytest.raises(ValueError, match="designs"):
        prepared.solve_batch([hmenv.Design(np.zeros((10, 3)), [[0, 0, 1e-3]])] * 2)
