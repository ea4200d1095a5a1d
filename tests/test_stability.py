"""Realizable physics: planar solves certified stable out of the plane, 3-D answers where not.

References the code did not produce: the smallest eigenvalue of the dense full 3-D tangent
(numpy.linalg.eigvalsh) at the same state, and the full 3-D solve from the start
(``symmetry="none"``), which finds the same states by another path.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import paper_beam
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import hmenv
from hmenv.paper import PUBLISHED_DESIGNS
from hmenv.physics import newton
from hmenv.physics.static import tangent_stiffness

LENGTH = 17.5e-3
#: Random designs of the square-section paper beams, both stable and unstable out of plane.
TASKS = ("table3", "swimmer-parabola", "gripper-sine")


def _designs(name, n, seed=0):
    task = hmenv.tasks.make(name)
    x = np.random.default_rng(seed).uniform(-1, 1, (n, task.dimension))
    return task, task.space.decode_batch(x)


def _mirror_distance(a, b):
    """Largest node distance (fraction of L) between a and b or b's mirror image in y."""
    mirrored = b * np.array([1.0, -1.0, 1.0])
    return (
        min(np.linalg.norm(a - b, axis=-1).max(), np.linalg.norm(a - mirrored, axis=-1).max())
        / LENGTH
    )


@pytest.mark.parametrize("name", TASKS)
def test_certificate_agrees_with_the_smallest_eigenvalue_of_the_full_3d_tangent(name):
    task, designs = _designs(name, 40)
    seen = set()
    for design in designs:
        res = hmenv.simulate(task.structure, design, symmetry="planar", record_path=False)
        assert res.all_converged
        for k in range(design.n_steps):
            _, tangent, _ = tangent_stiffness(
                task.structure, design, res.nodes[k], res.rotations[k], design.fields[k]
            )
            smallest = np.linalg.eigvalsh(tangent.toarray()).min()
            assert bool(res.stable[k]) == (smallest > 0), (k, smallest)
            seen.add(bool(res.stable[k]))
    assert seen == {True, False}  # both kinds were met


@pytest.mark.parametrize("name", TASKS)
def test_designs_that_leave_the_plane_match_the_full_3d_solve(name):
    task, designs = _designs(name, 30, seed=1)
    batch = hmenv.simulate_batch(task.structure, designs)
    left = 0
    for i, design in enumerate(designs):
        auto = hmenv.simulate(task.structure, design, record_path=False)
        full = hmenv.simulate(task.structure, design, symmetry="none", record_path=False)
        # A 3-D path that stalls (test_stalls.py) stalls in both.
        assert list(auto.converged) == list(full.converged)
        if not auto.all_converged:
            continue
        assert auto.stable.all() and list(auto.left_plane) == list(full.left_plane)
        for k in range(design.n_steps):
            assert _mirror_distance(auto.nodes[k], full.nodes[k]) < 1e-5
        # simulate_batch follows the same rules, design by design.
        np.testing.assert_array_equal(batch.left_plane[i], auto.left_plane)
        np.testing.assert_allclose(batch.nodes[i], auto.nodes, rtol=0, atol=1e-12 * LENGTH)
        left += auto.left_plane.any()
    assert left > 0


def test_the_3d_solve_leaves_the_plane_at_the_exit_load_along_its_unstable_mode():
    # Random design 55 of swimmer-parabola loses the plane at 98.5 % of its second step's ramp.
    # There the planar state is a saddle in 3-D: the solve leaves it along the unstable mode at
    # once, in place of load increments that fail at the saddle and are cut back to the least
    # one (before, 108 Newton iterations in that step, 60 of them in five failed increments;
    # now 41).
    task, designs = _designs("swimmer-parabola", 56)
    design = designs[55]
    auto = hmenv.simulate(task.structure, design, record_path=False)
    full = hmenv.simulate(task.structure, design, symmetry="none", record_path=False)
    assert auto.all_converged and auto.stable.all() and list(auto.left_plane) == [False, True]
    assert auto.exit_load[1] == pytest.approx(0.985, abs=2e-3) and not auto.jumped.any()
    assert auto.iterations[1] <= 50
    # The same state as the full 3-D solve from the start, which takes another path.
    assert _mirror_distance(auto.nodes[1], full.nodes[1]) < 1e-8


def test_a_3d_path_that_meets_the_plane_again_returns_to_it():
    # Random design 51 of table3 loses the plane at 31 % of its ramp, swings out of it and
    # meets it again before the ramp's end, past which the planar state is stable again. The
    # continuation used to follow the vanishing branch into the meeting in ever smaller
    # increments (585 Newton iterations); it now returns to the plane there (423).
    task, designs = _designs("table3", 52)
    design = designs[51]
    auto = hmenv.simulate(task.structure, design, record_path=False)
    full = hmenv.simulate(task.structure, design, symmetry="none", record_path=False)
    assert auto.all_converged and auto.stable.all() and not auto.jumped.any()
    assert auto.exit_load[0] == pytest.approx(0.308, abs=2e-3) and not auto.left_plane[0]
    assert auto.iterations[0] <= 450
    # Back on the plane exactly, in the state that the full 3-D solve from the start reaches
    # by following the branch to its end.
    assert np.abs(auto.nodes[0, :, 1]).max() == 0.0
    assert _mirror_distance(auto.nodes[0], full.nodes[0]) < 1e-8


@settings(max_examples=100, derandomize=True, deadline=None)
@given(
    angles=st.lists(st.floats(-3.1, 3.1), min_size=1, max_size=6),
    tilt=st.floats(0.0, 0.3),
    seed=st.integers(0, 2**16),
)
def test_a_state_put_on_the_plane_keeps_its_in_plane_turns(angles, tilt, seed):
    # Node frames turned about y by `angles`, then tilted out of the plane by rotations of size
    # up to `tilt` about axes in the x-z plane (scipy builds both, not the kernels' code).
    rng = np.random.default_rng(seed)
    n = len(angles)
    axes = rng.standard_normal((n, 3)) * np.array([1.0, 0.0, 1.0])
    axes /= np.maximum(np.linalg.norm(axes, axis=1, keepdims=True), 1e-12)
    out = tilt * rng.uniform(0.0, 1.0, (n, 1)) * axes
    in_plane = Rotation.from_rotvec(np.outer(angles, [0.0, 1.0, 0.0]))
    r = (Rotation.from_rotvec(out) * in_plane).as_matrix()
    x = rng.standard_normal((n, 3))
    inv_len = np.ones(n)
    assert newton._off_plane(x, r, inv_len) > 0.0
    newton._project_on_plane(x, r)
    assert np.all(x[:, 1] == 0.0) and newton._off_plane(x, r, inv_len) == 0.0
    np.testing.assert_allclose(r @ np.swapaxes(r, 1, 2), np.tile(np.eye(3), (n, 1, 1)), atol=1e-14)
    # Each node keeps its turn about y to second order in its tilt (no first-order part).
    turned = Rotation.from_matrix(r).as_rotvec()
    np.testing.assert_allclose(turned[:, [0, 2]], 0.0, atol=1e-15)
    change = np.angle(np.exp(1j * (turned[:, 1] - np.array(angles))))
    assert np.all(np.abs(change) <= np.sum(out**2, axis=1) + 1e-14)
    # And a planar state stays as it is.
    again = r.copy()
    newton._project_on_plane(x, again)
    np.testing.assert_allclose(again, r, atol=1e-15)


def test_the_published_table3_pso_design_leaves_the_plane_in_3d():
    published = PUBLISHED_DESIGNS["table3-pso"]
    beam, design = paper_beam(), published.design()
    planar = hmenv.simulate(beam, design, symmetry="planar")
    real = hmenv.simulate(beam, design)
    # The planar idealisation reproduces the paper, but is unstable in 3-D at the end.
    assert planar.all_converged and not planar.stable[0] and not planar.left_plane[0]
    assert np.isnan(planar.exit_load[0])  # the planar idealisation checks the end state only
    assert real.all_converged and real.stable[0] and real.left_plane[0]
    assert 0.3 < real.exit_load[0] < 0.4
    # An independent planar-plus-3-D check put it 0.10 L out of the plane.
    assert np.abs(real.nodes[0, :, 1]).max() / LENGTH == pytest.approx(0.10, abs=0.01)
    # The recorded morph runs through the departure, with loads that keep rising.
    assert np.all(np.diff(real.path.load) >= 0) and np.abs(real.path.nodes[-1, :, 1]).max() > 0


def test_the_exit_load_is_located_to_its_tolerance():
    published = PUBLISHED_DESIGNS["table3-pso"]
    beam, design = paper_beam(), published.design()
    exit_load = hmenv.simulate(beam, design).exit_load[0]
    field = design.fields[0]
    for load, stable in ((exit_load - 2e-3, True), (exit_load, False)):
        at = hmenv.Design(design.magnetization, field[None] * load)
        res = hmenv.simulate(beam, at, symmetry="planar", record_path=False)
        _, tangent, _ = tangent_stiffness(beam, at, res.nodes[0], res.rotations[0], at.fields[0])
        assert (np.linalg.eigvalsh(tangent.toarray()).min() > 0) == stable


def test_tasks_score_the_realizable_state_and_keep_the_planar_option():
    task = hmenv.tasks.make("table3")
    planar = hmenv.tasks.make("table3", symmetry="planar")
    published = PUBLISHED_DESIGNS["table3-pso"].design()
    real = task.solve(published, record_path=False)
    ideal = planar.solve(published, record_path=False)
    assert ideal.error == pytest.approx(0.0041, abs=5e-4)  # the paper's 0.40 %
    assert real.error > 0.1 and real.info["left_plane"].all()
    assert not ideal.info["left_plane"].any() and not ideal.info["stable"].any()


@pytest.mark.parametrize("bad", ["3d", "", None, "Planar"])
def test_symmetry_takes_only_its_three_values(bad):
    beam = paper_beam()
    design = hmenv.Design(np.tile([1e5, 0, 0], (20, 1)), [[0, 0, 0.01]])
    for call in (
        lambda: hmenv.simulate(beam, design, symmetry=bad),
        lambda: hmenv.simulate_batch(beam, [design, design], symmetry=bad),
        lambda: hmenv.simulate(beam, design, solver="explicit", symmetry=bad),
        lambda: hmenv.tasks.make("table3", symmetry=bad),
    ):
        with pytest.raises(ValueError, match="symmetry: expected one of .*auto.*planar.*none"):
            call()


def test_a_problem_without_the_symmetry_never_reports_leaving_the_plane():
    design = hmenv.Design(np.tile([1e5, 2e4, 0], (20, 1)), [[0, 0, 0.02]])
    res = hmenv.simulate(paper_beam(), design)
    assert res.all_converged and not res.left_plane.any() and np.isnan(res.exit_load).all()
