"""Tasks: the registry of the paper's cases, target sampling, custom tasks and Eq. 17 scoring."""

import numpy as np
import pytest

from hmenv import objective, paper, targets, tasks
from hmenv.design import Design
from hmenv.objective import total_error
from hmenv.physics.simulate import simulate_batch
from hmenv.spaces import FieldAlong, Free3D, FreeField
from hmenv.targets import Arc, Graph, Parametric, Points
from hmenv.tasks import Task

L = 17.5e-3
N = 20
# name: (steps, d, W (m), published error)
CASES = {
    "table1": (1, 10, 0.875e-3, 0.0017),
    "table2": (1, 10, 0.875e-3, 0.0034),
    "table3": (1, 20, 0.875e-3, 0.0040),
    "swimmer-parabola": (2, 22, 0.875e-3, 0.0352),
    "swimmer-sine": (2, 22, 0.875e-3, 0.0285),
    "gripper-sine": (2, 22, 0.4375e-3, 0.0617),
    "gripper-quarter": (2, 22, 0.4375e-3, 0.0174),
    "network-1": (1, 20, 8.75e-3, 0.0095),
    "network-2": (1, 20, 8.75e-3, 0.0100),
    "network-3": (1, 20, 8.75e-3, 0.0110),
    "network-4": (1, 20, 8.75e-3, 0.0112),
}


def _assert_chords_of_equal_arcs(nodes):
    """Chords between nodes L/N apart along a smooth curve: a little under L/N, never over."""
    chords = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
    assert np.all(chords <= L / N * (1 + 1e-9)) and np.all(chords > 0.99 * L / N)


WHOLE_STRUCTURE = (
    "chiral-network",
    "chiral-network-per-wall",
    "swimmer-robot-parabola",
    "swimmer-robot-sine",
    "gripper-robot-sine",
    "gripper-robot-quarter",
)


def test_registry_lists_the_paper_cases():
    assert tasks.names() == (*CASES, *WHOLE_STRUCTURE)


@pytest.mark.parametrize("name", CASES)
def test_registered_task_parameters(name):
    steps, d, width, published = CASES[name]
    task = tasks.make(name)
    assert (task.name, task.n_steps, task.dimension, task.budget) == (name, steps, d, 5000)
    assert task.published_error == pytest.approx(published)
    assert task.length == pytest.approx(L)
    assert task.structure.n_elements == N and task.space.segments == (2,) * 10
    np.testing.assert_allclose(task.structure.width, width)
    assert task.targets.shape == (steps, N + 1, 3)
    for nodes in task.targets:
        _assert_chords_of_equal_arcs(nodes)


def test_paper_fields_and_domains():
    t1 = tasks.make("table1")
    d = t1.space.decode(np.ones(10))
    np.testing.assert_allclose(d.magnetization[:, 0], 114e3)
    np.testing.assert_allclose(d.fields, [[0, 0, 0.01]])
    assert d.shear_modulus is not None  # graded, Eq. 15
    t3 = tasks.make("table3")
    np.testing.assert_allclose(t3.space.decode(np.zeros(20)).fields, [[0.03, 0, 0]])
    sw = tasks.make("swimmer-parabola").space
    lo, hi = sw.decode(-np.ones(22)).fields, sw.decode(np.ones(22)).fields
    np.testing.assert_allclose(lo, [[0, 0, 0], [0, 0, -0.03]])
    np.testing.assert_allclose(hi, [[0, 0, 0.03], [0, 0, 0]])
    gr = tasks.make("gripper-quarter").space
    np.testing.assert_allclose(gr.decode(np.ones(22)).fields, [[0.1, 0, 0], [0.1, 0, 0]])


def test_target_formulas():
    mm = tasks.make("swimmer-sine").targets / 1e-3
    x1, z1 = mm[0, :, 0], mm[0, :, 2]
    np.testing.assert_allclose(z1, 3 * (1 - np.cos(0.06 * np.pi * x1)), atol=1e-6)
    x2, z2 = mm[1, :, 0], mm[1, :, 2]
    np.testing.assert_allclose(z2, -6 * (1 - np.cos(0.07 * np.pi * x2)), atol=1e-6)
    # network-3: x = -3 sin(0.062 π z) along +z, in the beam's frame z = 3 sin(0.062 π x), B +x
    net3 = tasks.make("network-3")
    x3, z3 = net3.targets[0, :, 0] / 1e-3, net3.targets[0, :, 2] / 1e-3
    np.testing.assert_allclose(z3, 3 * np.sin(0.062 * np.pi * x3), atol=1e-6)
    np.testing.assert_allclose(net3.space.decode(np.zeros(20)).fields, [[0.03, 0, 0]])


@pytest.mark.parametrize(
    ("name", "step", "centre", "radius"),
    [
        ("table3", 0, (0.0, L / np.pi), L / np.pi),  # x = sqrt(R² - (z - R)²)
        ("gripper-quarter", 0, (2 * L / np.pi, 0.0), 2 * L / np.pi),  # z = sqrt(R1² - (x - R1)²)
        ("gripper-quarter", 1, (L / np.pi, 0.0), L / np.pi),  # z = sqrt(R2² - (x - R2)²)
    ],
)
def test_circle_targets_sit_at_equal_arc_length(name, step, centre, radius):
    nodes = tasks.make(name).targets[step]
    rel = nodes[:, [0, 2]] - np.array(centre)
    np.testing.assert_allclose(np.linalg.norm(rel, axis=1), radius, rtol=1e-7)
    angle = np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))
    np.testing.assert_allclose(np.abs(np.diff(angle)) * radius, L / N, rtol=1e-6)
    assert abs(angle[-1] - angle[0]) * radius == pytest.approx(L, rel=1e-6)


def test_parabola_target_sits_at_equal_arc_length():
    x = tasks.make("table1").targets[0, :, 0] / 1e-3
    u = 2 * 0.03 * x  # z = c x², arc length s(x) = (u sqrt(1 + u²) + asinh u) / (4 c)
    s = (u * np.sqrt(1 + u**2) + np.arcsinh(u)) / (4 * 0.03) * 1e-3
    np.testing.assert_allclose(s, np.arange(N + 1) * L / N, rtol=1e-6, atol=1e-12)


def test_make_overrides_and_errors():
    task = tasks.make("table3", n_elements=40, segments=20, budget=100)
    assert (task.structure.n_elements, task.space.n_segments, task.budget) == (40, 20, 100)
    short = tasks.make("table3", length=10e-3)  # the semicircle's R = L/π follows L
    assert np.linalg.norm(short.targets[0, -1]) == pytest.approx(2 * 10e-3 / np.pi, rel=1e-6)
    with pytest.raises(ValueError, match="unknown task"):
        tasks.make("table9")
    with pytest.raises(ValueError, match="overrides"):
        tasks.make("table3", n_segmnts=5)


def test_custom_task_from_any_curve_steps_and_segments():
    task = Task.custom(
        targets=[
            lambda x: 0.02 * x**2,
            Parametric(lambda t: (t, -0.5 * t), t_end=20.0),
            Points([[0, 0], [10, 2], [20, 0]]),
        ],
        fields=[FieldAlong(0, 0.02), FreeField(0.03), (0.01, 0, 0)],
        magnetization=Free3D(),
        segments=5,
        name="mine",
    )
    assert (task.n_steps, task.space.n_segments, task.dimension) == (3, 5, 5 * 3 + 1 + 3)
    np.testing.assert_allclose(
        task.targets[1, -1], [L / np.sqrt(1.25), 0, -0.5 * L / np.sqrt(1.25)]
    )
    x = np.random.default_rng(0).uniform(-1, 1, (4, task.dimension))
    errors = task.evaluate(x)
    assert errors.shape == (4,) and np.all(np.isfinite(errors))
    one = Task.custom(Arc(-5.0, start_angle=90), [(0.02, 0, 0)])  # a single curve, one step
    assert one.targets.shape == (1, N + 1, 3)
    with pytest.raises(ValueError, match="targets: expected 2 curves"):
        Task.custom([Graph(np.sin)], [(0, 0, 0.01)] * 2)
    with pytest.raises(ValueError, match="shorter than the beam"):
        Task.custom(Points([[0, 0], [5, 0]]), [(0, 0, 0.01)])
    with pytest.raises(ValueError, match="targets"):
        one.with_targets(one.targets + 1e-3)  # does not start at the clamp


def test_evaluate_is_eq17_over_one_batch_solve():
    task = tasks.make("swimmer-parabola")
    x = np.random.default_rng(3).uniform(-1, 1, (6, task.dimension))
    res = simulate_batch(task.structure, task.space.decode_batch(x))
    assert res.converged.all()
    np.testing.assert_allclose(task.evaluate(x), total_error(res.nodes, task.targets), rtol=1e-12)
    err, info = task.evaluate_one(x[2])
    assert err == pytest.approx(info["shape_error"]) and info["penalty"] == 0.0
    assert err == pytest.approx(info["step_errors"].sum())
    design = Design(info["magnetization"], info["fields"], info["shear_modulus"])
    np.testing.assert_allclose(design.fields, task.space.decode(x[2]).fields)
    with pytest.raises(ValueError, match="X: contains NaN"):
        task.evaluate(np.full((2, task.dimension), np.nan))


@pytest.mark.parametrize(
    ("name", "published"),
    [("table3", "table3-ga"), ("swimmer-parabola", "parabola-pso")],
)
def test_published_designs_reproduce(name, published):
    # docs/model.md, "The paper's cases": the independent planar solver's error of the design
    design = paper.published_design(published)
    expected = paper.PUBLISHED_DESIGNS[published].independent_error
    task = tasks.make(name)
    error, info = task.evaluate_one(task.space.encode(design))
    assert info["converged"].all()
    assert error == pytest.approx(expected, abs=0.003)


def test_nonconverged_steps_get_the_documented_penalty(monkeypatch):
    task = tasks.make("swimmer-sine")
    x = np.random.default_rng(4).uniform(-1, 1, (3, task.dimension))
    real = tasks.simulate_batch

    def failing(structure, designs, solver="static", **options):
        res = real(structure, designs, solver=solver, **options)
        res.converged[1, 0] = False  # design 1: step 1 did not converge
        res.nodes[2, 1] = np.nan  # design 2: step 2 blew up
        return res

    monkeypatch.setattr(tasks, "simulate_batch", failing)
    errors, infos = task.evaluate_detailed(x)
    bound = objective.nonconverged_error(task.targets, task.length)
    assert np.all(np.isfinite(errors))
    assert infos[0]["converged"].all() and infos[0]["penalty"] == 0
    assert infos[1]["converged"].tolist() == [False, True]
    assert infos[1]["step_errors"][0] == infos[1]["penalty"] == bound[0]
    assert infos[2]["converged"].tolist() == [True, False]
    assert infos[2]["penalty"] == bound[1]
    for e, info in zip(errors, infos, strict=True):
        assert e == info["error"] == info["shape_error"] + info["penalty"]


def test_penalty_exceeds_any_shape_of_the_beam():
    task = tasks.make("table3")
    rng = np.random.default_rng(5)
    # random planar shapes of the inextensible beam, from straight to curled up
    curvature = rng.normal(0, 3, (200, N)) / task.length
    angle = np.cumsum(curvature * task.length / N, axis=1)
    seg = task.length / N * np.stack([np.cos(angle), 0 * angle, np.sin(angle)], -1)
    nodes = np.concatenate([np.zeros((200, 1, 3)), np.cumsum(seg, axis=1)], axis=1)
    worst = total_error(nodes[:, None], task.targets).max()
    assert worst < objective.nonconverged_error(task.targets, task.length)[0]


def test_sample_targets_is_seeded_and_well_formed():
    a, fam_a = targets.sample_targets(np.random.default_rng(7), 2, L, N)
    b, fam_b = targets.sample_targets(np.random.default_rng(7), 2, L, N)
    np.testing.assert_array_equal(a, b)
    assert fam_a == fam_b and set(fam_a) <= set(targets.FAMILIES)
    seen = set()
    rng = np.random.default_rng(8)
    for _ in range(40):
        nodes, fams = targets.sample_targets(rng, 1, L, N)
        seen |= set(fams)
        _assert_chords_of_equal_arcs(nodes[0])
        assert np.all(nodes[0, 0] == 0)
    assert seen == set(targets.FAMILIES)
    with pytest.raises(ValueError, match="families"):
        targets.sample_targets(rng, 1, L, N, families=("spiral",))


def test_solve_returns_the_score_and_the_path_of_one_solve():
    task = tasks.make("swimmer-parabola")
    x = np.random.default_rng(4).uniform(-1, 1, task.dimension)
    error, info = task.evaluate_one(x)
    solved = task.solve(x)
    assert solved.error == pytest.approx(error, rel=1e-12)
    np.testing.assert_allclose(solved.info["step_errors"], info["step_errors"], rtol=1e-12)
    np.testing.assert_allclose(solved.result.nodes, info["nodes"], rtol=0, atol=1e-15)
    assert solved.result.path is not None and solved.result.path.n_frames > 2
    # the same from the decoded Design, and without the path
    again = task.solve(task.space.decode(x), record_path=False)
    assert again.error == solved.error and again.result.path is None
    with pytest.raises(ValueError, match="x: task 'swimmer-parabola' has 2 field step"):
        task.solve(Design(info["magnetization"], info["fields"][:1]))
    with pytest.raises(ValueError, match="x: expected shape"):
        task.solve(np.zeros(3))
