"""The public API of the forward model: inputs, results, field steps, batches, failures."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import LENGTH, hybrid_magnetization, published_design

import hmenv
from hmenv.physics import ExplicitOptions, StaticOptions
from hmenv.physics.static import tangent_stiffness


def _design(fields=((0.0, 0.0, 5e-3),)):
    return hmenv.Design(np.tile([100e3, 0.0, 0.0], (20, 1)), fields)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"length": -1.0}, "length"),
        ({"length": np.nan}, "length"),
        ({"width": 0.0}, "width"),
        ({"thickness": np.inf}, "thickness"),
        ({"n_elements": 0}, "n_elements"),
        ({"n_elements": 2.5}, "n_elements"),
        ({"shear_modulus": [1.0, 2.0]}, "shear_modulus"),
        ({"shear_modulus": -3.0}, "shear_modulus"),
        ({"poisson_ratio": 0.7}, "poisson_ratio"),
        ({"torsion": "exact"}, "torsion"),
    ],
)
def test_bad_beam_arguments_raise_value_errors_naming_them(kwargs, name):
    args = {"length": LENGTH, "width": 1e-3, "thickness": 1e-3, "n_elements": 4,
            "shear_modulus": 303e3} | kwargs  # fmt: skip
    with pytest.raises(ValueError, match=name):
        hmenv.Beam.cantilever(**args)


def test_per_element_shear_modulus_is_accepted():
    beam = hmenv.Beam.cantilever(LENGTH, 1e-3, 1e-3, 4, shear_modulus=[1e5, 2e5, 3e5, 4e5])
    assert beam.element_properties()[:, 1].tolist() == pytest.approx(
        [3e5 * 1e-6 * k for k in (1, 2, 3, 4)]
    )


@pytest.mark.parametrize(
    ("mag", "fields", "name"),
    [
        (np.full((20, 3), np.nan), [[0, 0, 1e-3]], "magnetization"),
        (np.zeros((20, 2)), [[0, 0, 1e-3]], "magnetization"),
        (np.zeros((20, 3)), [[0, 0, np.inf]], "fields"),
        (np.zeros((20, 3)), [0, 0, 1e-3], "fields"),
        (np.zeros((20, 3)), np.zeros((0, 3)), "fields"),
    ],
)
def test_bad_designs_raise_value_errors_naming_the_argument(mag, fields, name):
    with pytest.raises(ValueError, match=name):
        hmenv.Design(mag, fields)


def test_a_design_that_does_not_fit_the_structure_is_refused(beam):
    with pytest.raises(ValueError, match="magnetization"):
        hmenv.simulate(beam, hmenv.Design(np.zeros((10, 3)), [[0, 0, 1e-3]]))
    with pytest.raises(ValueError, match="solver"):
        hmenv.simulate(beam, _design(), solver="implicit")
    with pytest.raises(ValueError, match="tolerance"):
        hmenv.simulate(beam, _design(), options=StaticOptions(tolerance=-1.0))
    with pytest.raises(ValueError, match="symmetry"):
        hmenv.simulate(beam, _design(), symmetry="mirror")


def test_solver_options_are_one_typed_object_not_loose_keywords(beam):
    design = _design()
    with pytest.raises(TypeError, match="tolerance"):
        hmenv.simulate(beam, design, tolerance=1e-8)
    with pytest.raises(TypeError, match="duration"):
        hmenv.simulate(beam, design, solver="explicit", duration=0.2)
    with pytest.raises(TypeError, match="tolerance"):
        hmenv.simulate_batch(beam, [design], tolerance=1e-8)
    with pytest.raises(TypeError):
        hmenv.simulate(beam, design, "static", False)  # record_path is keyword-only
    with pytest.raises(ValueError, match="options: solver 'static' takes StaticOptions or None"):
        hmenv.simulate(beam, design, options=ExplicitOptions())
    with pytest.raises(ValueError, match="options: solver 'explicit' takes ExplicitOptions"):
        hmenv.simulate(beam, design, solver="explicit", options=StaticOptions())
    with pytest.raises(ValueError, match="options: .* got dict"):
        hmenv.simulate(beam, design, options={"tolerance": 1e-8})
    with pytest.raises(ValueError, match="options: solver 'explicit'"):
        hmenv.simulate_batch(beam, [design], solver="explicit", options=StaticOptions())
    with pytest.raises(ValueError, match="options: solver 'static'"):
        hmenv.simulate_batch(beam, [design], options=ExplicitOptions())
    with pytest.raises(ValueError, match="max_path_frames"):
        hmenv.simulate(beam, design, solver="explicit", max_path_frames=10)


def test_the_typed_keywords_reach_the_static_solver(beam):
    fields = [[0, 0, 5e-3], [0, 0, -5e-3]]
    assert hmenv.simulate(beam, _design(fields)).path.n_frames > 3
    assert hmenv.simulate(beam, _design(fields), max_path_frames=3).path.n_frames == 3
    planar = hmenv.simulate(beam, _design(fields), symmetry="planar", record_path=False)
    assert planar.path is None and planar.converged.all()


def test_a_failed_solve_reports_why_and_returns_finite_nodes(beam):
    mag = published_design("table3-pso").magnetization
    design = hmenv.Design(mag, [[0.03, 0, 0], [0.0, 0, 0]])
    res = hmenv.simulate(beam, design, options=StaticOptions(max_total_iterations=3))
    assert not res.converged.any()
    assert "iteration limit" in res.reason[0]
    assert "earlier field step failed" in res.reason[1]
    assert np.isfinite(res.nodes).all() and not res.stable.any()


def test_result_holds_nodes_frames_path_and_counts(beam):
    fields = [[0, 0, 5e-3], [0, 0, -5e-3]]
    res = hmenv.simulate(beam, _design(fields))
    assert res.nodes.shape == (2, 21, 3) and res.rotations.shape == (2, 21, 3, 3)
    assert res.converged.all() and res.stable.all() and (res.iterations > 0).all()
    assert res.reason == ("", "")
    eye = np.einsum("snij,snkj->snik", res.rotations, res.rotations)
    np.testing.assert_allclose(eye, np.broadcast_to(np.eye(3), eye.shape), atol=1e-12)
    path = res.path
    assert path.step[0] == 0 and path.load[0] == 0.0
    np.testing.assert_array_equal(path.nodes[0], beam.nodes)  # starts straight
    for k in range(2):  # each step's last frame is its equilibrium, at the full field
        last = np.nonzero(path.step == k)[0][-1]
        assert path.load[last] == 1.0
        np.testing.assert_allclose(path.nodes[last], res.nodes[k])
        np.testing.assert_allclose(path.fields[last], fields[k])
    assert np.all(np.diff(path.step) >= 0)
    assert hmenv.simulate(beam, _design(), record_path=False).path is None


def test_each_field_step_starts_from_the_previous_equilibrium(beam):
    twice = hmenv.simulate(beam, _design([[0, 0, 5e-3], [0, 0, 5e-3]]))
    np.testing.assert_allclose(twice.nodes[1], twice.nodes[0], atol=1e-12)
    assert twice.iterations[1] <= 2  # nothing left to do
    back = hmenv.simulate(beam, _design([[0, 0, 5e-3], [0, 0, 0]]))
    np.testing.assert_allclose(back.nodes[1], beam.nodes, atol=1e-12)


def test_converged_tangent_is_within_reach(beam):
    design = _design()
    res = hmenv.simulate(beam, design)
    grad, k, dofs = tangent_stiffness(beam, design, res.nodes[0], res.rotations[0],
                                      design.fields[0], planar=True)  # fmt: skip
    assert k.shape == (dofs.n_dofs, dofs.n_dofs)
    assert np.abs(grad).max() < 1e-9 * np.abs(k).max() * 1e-3
    dense = k.toarray()
    np.testing.assert_allclose(dense, dense.T, atol=1e-12 * np.abs(dense).max())
    assert np.linalg.eigvalsh(dense)[0] > 0


def test_batch_matches_single_solves(beam):
    rng = np.random.default_rng(0)
    designs = [
        hmenv.Design(hybrid_magnetization(rng.choice([0, 38, 76, 114], 10),
                                          rng.uniform(0, 360, 10)), [[0.02, 0, 0], [0, 0, 0.01]])
        for _ in range(6)
    ]  # fmt: skip
    batch = hmenv.simulate_batch(beam, designs)
    assert len(batch) == 6 and batch.nodes.shape == (6, 2, 21, 3)
    for i, d in enumerate(designs):
        single = hmenv.simulate(beam, d, record_path=False)
        np.testing.assert_array_equal(batch.nodes[i], single.nodes)
        np.testing.assert_array_equal(batch.converged[i], single.converged)
    with pytest.raises(ValueError, match="designs"):
        hmenv.simulate_batch(beam, [designs[0], _design()])
    with pytest.raises(ValueError, match="designs"):
        hmenv.simulate_batch(beam, [])


def test_graded_shear_modulus_stiffens_the_beam(beam):
    mag = np.tile([100e3, 0.0, 0.0], (20, 1))
    soft = hmenv.simulate(beam, hmenv.Design(mag, [[0, 0, 5e-3]]))
    g = hmenv.materials.graded_shear_modulus(np.full(20, 100e3))
    stiff = hmenv.simulate(beam, hmenv.Design(mag, [[0, 0, 5e-3]], shear_modulus=g))
    assert g[0] == pytest.approx(137e3 * np.exp(2.5 * (100 / 513) / (1 - 3.5 * 100 / 513)))
    assert 0 < stiff.nodes[0, -1, 2] < soft.nodes[0, -1, 2]
    with pytest.raises(ValueError, match="magnetization_magnitude"):
        hmenv.materials.graded_shear_modulus(200e3)


def test_simulate_batch_takes_stacked_arrays_as_it_takes_designs():
    from hmenv.design import DesignBatch

    task = hmenv.tasks.make("table1")  # graded: a shear modulus per design
    x = np.random.default_rng(5).uniform(-1, 1, (4, task.dimension))
    batch = DesignBatch(*task.space.decode_arrays(x))
    designs = task.space.decode_batch(x)
    from_arrays = hmenv.simulate_batch(task.structure, batch)
    from_designs = hmenv.simulate_batch(task.structure, designs)
    np.testing.assert_array_equal(from_arrays.nodes, from_designs.nodes)
    assert len(batch) == 4 and batch[2].shear_modulus is not None
    np.testing.assert_array_equal(DesignBatch.of(designs).magnetization, batch.magnetization)
    with pytest.raises(ValueError, match="fields"):
        DesignBatch(batch.magnetization, batch.fields[:2])
    with pytest.raises(ValueError, match="designs: either every design sets shear_modulus"):
        DesignBatch.of([designs[0], hmenv.Design(designs[1].magnetization, designs[1].fields)])


def test_a_batch_row_is_the_design_of_its_arrays_and_owns_them():
    """batch[i] skips the checks its arrays passed with the batch's: it must still be what
    Design(...) of the same rows makes, hold copies, and refuse a slice."""
    from hmenv.design import DesignBatch

    task = hmenv.tasks.make("table1")  # graded: a shear modulus per design
    batch = DesignBatch(
        *task.space.decode_arrays(np.random.default_rng(6).uniform(-1, 1, (3, task.dimension)))
    )
    row = batch[-1]
    checked = hmenv.Design(batch.magnetization[2], batch.fields[2], batch.shear_modulus[2])
    for name in ("magnetization", "fields", "shear_modulus"):
        got, want = getattr(row, name), getattr(checked, name)
        np.testing.assert_array_equal(got, want)
        assert got.dtype == want.dtype and got.flags.c_contiguous and got.flags.owndata
    batch.magnetization[2] += 1.0
    np.testing.assert_array_equal(row.magnetization, checked.magnetization)
    with pytest.raises(TypeError):
        batch[0:2]


@pytest.mark.parametrize(
    "options, name",
    [
        ({"tolerance": -1.0}, "tolerance"),
        ({"path_tolerance": float("nan")}, "path_tolerance"),
        ({"max_tangent_turn": 4.0}, "max_tangent_turn"),
        ({"max_tangent_turn": 0.0}, "max_tangent_turn"),
    ],
)
def test_bad_static_options_raise_value_errors_naming_them(beam, options, name):
    design = hmenv.Design(np.zeros((beam.n_elements, 3)), [[0.0, 0.0, 0.01]])
    with pytest.raises(ValueError, match=name):
        hmenv.simulate(beam, design, options=StaticOptions(**options))
