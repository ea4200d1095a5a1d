"""Whole-structure tasks (issue 14): the split registry, the element map, the network and robots."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from helpers import design_with_a_gradient

from hmenv import robots, targets, tasks
from hmenv.objective import Aligned, Arms, kabsch, score
from hmenv.spaces import DesignSpace, Hybrid
from hmenv.structure import rotation_about

REFERENCE = Path(__file__).parent / "data" / "tasks_reference.npz"
CANTILEVERS = (
    "table1", "table2", "table3", "swimmer-parabola", "swimmer-sine", "gripper-sine",
    "gripper-quarter", "network-1", "network-2", "network-3", "network-4",
)  # fmt: skip


def test_the_registry_builds_every_old_task_as_before_the_split():
    # tasks_reference.npz: targets and decoded random vectors computed by the registry of
    # main before the split (a dict of lambdas and Task.custom).
    ref = np.load(REFERENCE)
    for name in CANTILEVERS:
        task = tasks.make(name)
        np.testing.assert_allclose(task.targets, ref[f"{name}/targets"], rtol=0, atol=1e-12)
        mag, fields, g = task.space.decode_arrays(ref[f"{name}/X"])
        np.testing.assert_allclose(mag, ref[f"{name}/magnetization"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(fields, ref[f"{name}/fields"], rtol=0, atol=1e-12)
        if f"{name}/shear_modulus" in ref:
            np.testing.assert_allclose(g, ref[f"{name}/shear_modulus"], rtol=1e-12)


def test_tasks_exports_its_own_names_and_the_curves_live_in_targets():
    assert all(hasattr(tasks, name) for name in tasks.__all__)
    moved = {"Arc", "Graph", "Parametric", "Points", "FAMILIES", "sample_targets", "score"}
    assert not moved & set(tasks.__all__)
    assert not hasattr(tasks, "planted") and not hasattr(tasks, "PlantedTask")
    assert all(hasattr(targets, name) for name in moved - {"score"})


def test_unknown_names_and_overrides_are_refused_by_name():
    with pytest.raises(ValueError, match="'chiral-netwrk'"):
        tasks.make("chiral-netwrk")
    with pytest.raises(ValueError, match="n_elements"):
        tasks.make("chiral-network", n_elements=40)
    with pytest.raises(ValueError, match="segments"):
        tasks.make("gripper-robot-quarter", segments=5)
    with pytest.raises(ValueError, match="frobnicate"):
        tasks.make("table3", frobnicate=1)
    with pytest.raises(ValueError, match="cells"):
        tasks.make("chiral-network", cells=(0, 2))
    with pytest.raises(ValueError, match="per_wall"):
        tasks.make("chiral-network", per_wall="yes")


def test_an_element_map_that_misses_or_repeats_elements_is_refused_naming_them():
    with pytest.raises(ValueError, match=r"missing \[3\], repeated \[\]"):
        DesignSpace.mapped([[0, 1], [2]], 4, Hybrid(), [(0, 0, 0.01)])
    with pytest.raises(ValueError, match=r"missing \[\], repeated \[1\]"):
        DesignSpace.mapped([[0, 1], [1, 2]], 3, Hybrid(), [(0, 0, 0.01)])
    with pytest.raises(ValueError, match=r"out of range \[7\]"):
        DesignSpace.mapped([[0, 1, 2], [7]], 3, Hybrid(), [(0, 0, 0.01)])
    with pytest.raises(ValueError, match="repeated \\[2\\]"):
        DesignSpace.mapped([[0, 1], [2]], 3, Hybrid(), [(0, 0, 0.01)], inert=[2])


def test_a_mapped_space_decodes_each_segment_onto_its_elements_turned():
    q = rotation_about((0, 0, 1), np.pi)
    rotations = np.stack([np.eye(3), q, np.eye(3), q, np.eye(3)])
    space = DesignSpace.mapped(
        [[0, 3], [1, 2]], 5, Hybrid(), [(0, 0, 0.01)], inert=[4], rotations=rotations
    )
    u = np.array([1.0, -0.5, 0.0, 0.5])  # |M| 114 kA/m at 90 deg; |M| 76 kA/m at 270 deg
    m = space.decode(u).magnetization
    np.testing.assert_allclose(m[0], [0, 0, 114e3], atol=1e-9)
    np.testing.assert_allclose(m[3], [0, 0, 114e3], atol=1e-9)  # a turn about z keeps +z
    np.testing.assert_allclose(m[2], [0, 0, -76e3], atol=1e-9)
    np.testing.assert_allclose(m[4], 0.0)
    assert space.element_segment().tolist() == [0, 1, 1, 0, -1]
    np.testing.assert_allclose(space.decode(space.encode(space.decode(u))).magnetization, m,
                               atol=1e-9)  # fmt: skip


def test_a_robot_task_decodes_as_the_builder_assembles_the_beam_design():
    # The builders of hmenv.robots turn each arm's copy of the beam design themselves.
    beam = tasks.make("swimmer-sine")
    whole = tasks.make("swimmer-robot-sine")
    x = np.random.default_rng(3).uniform(-1, 1, beam.dimension)
    built = robots.swimmer(beam.space.decode(x)).design
    decoded = whole.space.decode(x)
    np.testing.assert_allclose(decoded.magnetization, built.magnetization, atol=1e-9)
    np.testing.assert_allclose(decoded.fields, built.fields, atol=1e-15)
    network = tasks.make("chiral-network")
    xs = np.random.default_rng(4).uniform(-1, 1, (4, 20))
    designs = [tasks.make(f"network-{k + 1}").space.decode(xs[k]) for k in range(4)]
    built = robots.chiral_network(designs, clamp="corner").design
    np.testing.assert_allclose(network.space.decode(xs.ravel()).magnetization,
                               built.magnetization, atol=1e-9)  # fmt: skip


def test_the_network_target_has_the_table6_walls_and_closed_joints():
    task = tasks.make("chiral-network")
    robot = tasks.case("chiral-network").robot([(0, 0, 0.03)], (2, 2))
    target = task.targets[0]
    assert np.abs(target[task.structure.clamped[0]]).max() < 1e-15
    walls = Arms(robot.arm_nodes, robot.arm_rotations, 1.0).parts(target, target)[0]
    assert walls.shape == (12, 21, 3)  # each wall in its own frame, from its root
    for shape, kind in zip(walls, robot.arm_kinds, strict=True):
        sign = -1.0 if kind in (0, 3) else 1.0  # beams 1 and 4 (own frame): z = -3 sin
        z_formula = sign * 3e-3 * np.sin(0.062 * np.pi * shape[:, 0] * 1e3)
        # on the Table 6 curve up to the closure (0.4 % of L a cell) spread along the walls
        assert np.abs(shape[:, 2] - z_formula).max() < 3e-3 * 17.5e-3
        assert np.abs(shape[:, 1]).max() == 0.0
    # the cell contracts: each wall's chord is the curve's, ~16.2 mm of its 17.5 mm
    chords = np.linalg.norm(walls[:, -1], axis=-1)
    assert np.all(np.abs(chords - 16.19e-3) < 0.1e-3)


@pytest.fixture(scope="module")
def small_network():
    return tasks.make("chiral-network", cells=(1, 1))


def test_a_planted_design_s_own_shape_is_reached_with_error_zero(small_network):
    task = small_network
    x = np.random.default_rng(5).uniform(-1, 1, task.dimension)
    planted = task.solve(x)
    assert planted.info["converged"].all()
    moved = planted.result.nodes @ rotation_about((0, 1, 0), 0.4).T + [1e-3, 0, -2e-3]
    own = dataclasses.replace(task, targets=moved)
    error, info = own.evaluate_one(x)
    assert error < 1e-12 and info["converged"].all()
    assert task.evaluate(x[None])[0] > 0.01  # the lattice target is another shape


def test_the_aligned_error_is_invariant_to_a_rigid_motion_of_the_result(small_network):
    task = small_network
    x = np.random.default_rng(6).uniform(-1, 1, task.dimension)
    nodes = task.solve(x).result.nodes
    q = rotation_about((0.3, 1.0, -0.2), 2.1)
    base = score(nodes[None], [[True]], task.targets, task.length, Aligned())
    moved = score((nodes @ q.T + [0.01, -0.02, 0.005])[None], [[True]], task.targets,
                  task.length, Aligned())  # fmt: skip
    assert base.error[0] > 0.01
    assert moved.error[0] == pytest.approx(base.error[0], rel=1e-10)


def test_kabsch_recovers_a_known_rigid_motion():
    rng = np.random.default_rng(7)
    pts = rng.normal(size=(30, 3))
    q = rotation_about((1.0, 2.0, 3.0), 2.5)  # a turn by more than 90 degrees
    np.testing.assert_allclose(kabsch(pts, pts @ q.T + [1, 2, 3]), pts @ q.T + [1, 2, 3],
                               atol=1e-12)  # fmt: skip
    mirrored = pts * [1, 1, -1]  # a reflection is not a rigid motion: not undone
    assert np.abs(kabsch(pts, mirrored) - mirrored).max() > 0.1


def test_the_arm_error_is_the_mean_of_each_arm_in_its_own_frame():
    # Two arms of a swimmer: the left one turned by 180 degrees about z. Put arm 0 on its
    # target and shift arm 1's tip by 1 mm: the mean is half that arm's Eq. 14.
    task = tasks.make("swimmer-robot-parabola")
    comparison = task.comparison
    assert isinstance(comparison, Arms)
    nodes = np.array(task.targets[None], copy=True)
    arm = comparison.nodes[2]
    nodes[0, 0, arm[-1], 1] += 1e-3
    sc = score(nodes, [[True, True]], task.targets, task.length, comparison)
    beam_target = tasks.make("swimmer-parabola").targets[0]
    expected = 1e-3 / np.linalg.norm(beam_target, axis=-1).sum() / 4
    assert sc.step_errors[0, 0] == pytest.approx(expected, rel=1e-9)
    assert sc.step_errors[0, 1] == 0.0


@pytest.mark.slow
def test_robot_tasks_solve_the_whole_robot_in_3d():
    task = tasks.make("gripper-robot-quarter")
    assert task.symmetry == "auto" and task.structure.n_elements == 120
    assert task.dimension == tasks.make("gripper-quarter").dimension
    err = task.evaluate(np.zeros((1, task.dimension)))
    assert np.isfinite(err).all() and err[0] > 0


def test_the_magnetization_table_of_a_mapped_space_lists_each_segment_s_elements(tmp_path):
    from hmenv import designio

    task = tasks.make("chiral-network")
    robot = tasks.case("chiral-network").robot([(0, 0, 0.03)], (2, 2))
    x = np.random.default_rng(8).uniform(-1, 1, task.dimension)
    path = designio.write_magnetization_table(tmp_path / "m.csv", task, task.space.decode(x))
    rows = [line.split(",") for line in path.read_text().splitlines()[1:]]
    assert len(rows) == 40
    walls = np.flatnonzero(robot.arm_kinds == 3)  # type 4, its segment 0 is row 31
    assert rows[30][1] == ";".join(f"{e[0] + 1}-{e[1] + 1}" for e in robot.arm_elements[walls])
    beam = tasks.make("network-4").space.decode(x[60:80]).magnetization[0]  # in its own frame
    np.testing.assert_allclose([float(v) for v in rows[30][4:7]], beam, rtol=1e-5, atol=1e-3)


def _central_difference_gradient(comparison, nodes, targets, h=1e-7):
    """d(step error)/d(nodes) of ``score``'s step error, by central differences (n, 3)."""

    def error(x):
        return score(x[None, None], [[True]], targets[None], 1.0, comparison).step_errors[0, 0]

    grad = np.zeros_like(nodes)
    for idx in np.ndindex(nodes.shape):
        step = np.zeros_like(nodes)
        step[idx] = h
        grad[idx] = (error(nodes + step) - error(nodes - step)) / (2 * h)
    return grad


@pytest.mark.parametrize("turned", [False, True])
def test_the_aligned_error_gradient_matches_central_differences(turned):
    # A random shape against a target, and a target that is a turned, shifted and perturbed
    # copy of the shape (the case met near an optimum, where the alignment matters most).
    rng = np.random.default_rng(11)
    nodes = rng.normal(size=(14, 3))
    if turned:
        q = rotation_about((0.2, -1.0, 0.7), 2.4)
        targets = nodes @ q.T + [0.5, -1.0, 2.0] + 0.05 * rng.normal(size=nodes.shape)
    else:
        targets = rng.normal(size=(14, 3))
    grad = Aligned().gradient(nodes, targets)
    fd = _central_difference_gradient(Aligned(), nodes, targets)
    np.testing.assert_allclose(grad, fd, rtol=0, atol=1e-6 * np.abs(fd).max())


def test_the_per_arm_error_gradient_matches_central_differences():
    rng = np.random.default_rng(12)
    rotations = np.stack([rotation_about(rng.normal(size=3), a) for a in (0.4, 2.0, 3.0)])
    arms = Arms(np.array([[0, 1, 2, 3], [0, 4, 5, 6], [7, 8, 9, 10]]), rotations, 1.0)
    nodes, targets = rng.normal(size=(12, 3)), rng.normal(size=(12, 3))
    grad = arms.gradient(nodes, targets)
    fd = _central_difference_gradient(arms, nodes, targets)
    np.testing.assert_allclose(grad, fd, rtol=0, atol=1e-6 * np.abs(fd).max())
    assert (grad[11] == 0).all()  # node 11 is on no arm


@pytest.mark.parametrize("name", ["chiral-network", "gripper-robot-sine", "swimmer-robot-parabola"])
def test_value_and_grad_of_whole_structures_matches_directional_differences(name):
    # The Kabsch-aligned network and the per-arm robots, chained through the adjoint and the
    # mapped design space, against central differences of evaluate along random directions.
    task = tasks.make(name)
    rng = np.random.default_rng(3)
    x, errors, grads = design_with_a_gradient(task, rng, 10)  # no jump: a gradient
    assert errors[0] == pytest.approx(task.evaluate(x[None])[0], rel=1e-12)
    h = 1e-6
    for _ in range(2):
        v = rng.normal(size=task.dimension)
        v /= np.linalg.norm(v)
        fd = (task.evaluate((x + h * v)[None])[0] - task.evaluate((x - h * v)[None])[0]) / (2 * h)
        assert grads[0] @ v == pytest.approx(fd, rel=1e-5, abs=1e-5 * np.abs(grads[0]).max())
