"""The equilibrium gap (inverse statics at the target shape) and the agent built on it."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from helpers import planted_cantilever_task
from hypothesis import given, settings
from hypothesis import strategies as st

import hmenv
from hmenv import agents
from hmenv.agents.inverse import (
    _magnitude_scale,
    aligned_proposals,
    best_lattice_points,
    equilibrium_gap,
    least_squares_proposal,
)
from hmenv.paper import published_design
from hmenv.physics.gap import EquilibriumGap, kirchhoff_state
from hmenv.physics.kernels import Rod, assemble, element_workspace
from hmenv.physics.prepare import prepared_model
from hmenv.planted import planted_targets
from hmenv.spaces import Discrete, Hybrid

SEVEN_LEVELS = Discrete((-114e3, -76e3, -38e3, 0, 38e3, 76e3, 114e3))  # Table 2's M_x


@pytest.fixture(scope="module")
def solved_table3():
    """Table 3's beam, the paper's PSO design and its planar equilibrium."""
    beam = hmenv.paper.beam()
    design = published_design("table3-pso")
    return beam, design, hmenv.simulate(beam, design, symmetry="planar")


def test_the_kirchhoff_state_of_an_equilibrium_is_the_solved_state(solved_table3):
    # A uniform field loads no part of the beam with a net force, so the solver's equilibrium
    # carries no stretch or shear: its rotations follow from its nodes alone.
    beam, _, result = solved_table3
    nodes, rotations = kirchhoff_state(beam, result.nodes[0])
    length = beam.element_lengths().sum()
    assert np.abs(nodes - result.nodes[0]).max() < 1e-9 * length
    assert np.abs(rotations - result.rotations[0]).max() < 1e-7


def test_the_gap_vanishes_at_a_designs_own_equilibrium(solved_table3):
    beam, design, result = solved_table3
    gap = EquilibriumGap(beam, result.nodes)
    value, *_ = gap.value_and_grad(design.magnetization, design.fields)
    assert value < 1e-24
    predicted = gap.predicted_nodes(design.magnetization, design.fields)
    assert np.abs(predicted - result.nodes).max() < 1e-9 * beam.element_lengths().sum()


def test_the_gap_is_the_elastic_newton_step_from_the_target(solved_table3):
    # Its bilinear decomposition against the step itself: the whole gradient of another
    # design at the target state, solved densely with the elastic tangent.
    beam, design, result = solved_table3
    gap = EquilibriumGap(beam, result.nodes)
    rng = np.random.default_rng(2)
    magnetization = design.magnetization * rng.uniform(0.5, 1.5, (beam.n_elements, 1))
    fields = np.array([[0.021, 0.0, 0.013]])
    shear = beam.shear_modulus * rng.uniform(0.7, 1.3, beam.n_elements)
    model, _ = prepared_model(beam, True)
    x, r = kirchhoff_state(beam, result.nodes[0])
    props = beam.element_properties(shear)
    n, ws = model.n, element_workspace()

    def gradient(mag, field, properties):
        g = np.zeros(n)
        rod = Rod(beam.elements, beam.frames, properties, mag, model.dof, True, False)
        assemble(x, r, rod, field, 1, g, np.empty((0, model.bw + 1)), ws)
        return g

    band = np.zeros((n, model.bw + 1))
    rod = Rod(beam.elements, beam.frames, beam.element_properties(), 0 * magnetization,
              model.dof, True, False)  # fmt: skip
    assemble(x, r, rod, np.zeros(3), 2, np.zeros(n), band, ws)
    dense = np.zeros((n, n))
    for k in range(model.bw + 1):
        i = np.arange(k, n)
        dense[i, i - k] = dense[i - k, i] = band[i, k]
    step = np.linalg.solve(dense, gradient(magnetization, fields[0], props))
    expected = x - result.nodes[0]
    for c in (0, 2):
        free = model.dof[:, c] >= 0
        expected[free, c] -= step[model.dof[free, c]]
    offsets = gap.offsets(magnetization, fields, shear)[0]
    # (the tangent has a stiff shear penalty: a condition number near 1e9)
    np.testing.assert_allclose(offsets, expected, rtol=0, atol=1e-9 * np.abs(expected).max())


def test_the_gaps_gradient_matches_central_differences(solved_table3):
    beam, design, result = solved_table3
    gap = EquilibriumGap(beam, result.nodes)
    rng = np.random.default_rng(5)
    m = design.magnetization * rng.uniform(0.5, 1.5, (beam.n_elements, 1))
    b = np.array([[0.025, 0.0, 0.01]])
    g = beam.shear_modulus * rng.uniform(0.8, 1.2, beam.n_elements)
    _, d_m, d_b, d_g = gap.value_and_grad(m, b, g)
    for array, grad, index, h in ((m, d_m, (4, 2), 10.0), (b, d_b, (0, 0), 1e-6),
                                  (g, d_g, (7,), 10.0)):  # fmt: skip
        up, down = array.copy(), array.copy()
        up[index] += h
        down[index] -= h
        plus = [up if a is array else a for a in (m, b, g)]
        minus = [down if a is array else a for a in (m, b, g)]
        fd = (gap.value_and_grad(*plus)[0] - gap.value_and_grad(*minus)[0]) / (2 * h)
        assert grad[index] == pytest.approx(fd, rel=1e-6)


def test_the_lattice_search_finds_the_best_points_of_a_brute_force_enumeration():
    rng = np.random.default_rng(0)
    basis = rng.normal(size=(12, 4))
    a = rng.normal(size=12) * 3.0
    levels = np.array([-2.0, -1.0, 0.0, 1.0, 2.0])
    every = np.array(list(itertools.product(levels, repeat=4)))
    values = ((a - every @ basis.T) ** 2).sum(axis=1)
    order = np.argsort(values, kind="stable")[:30]
    found_values, found = best_lattice_points(a, basis, levels, 30)
    np.testing.assert_allclose(found_values, values[order], rtol=1e-10)
    np.testing.assert_array_equal(found, every[order])


def test_the_inverse_agent_proposes_a_planted_discrete_optimum_first():
    # The planted design holds the target exactly: its gap is 0, the least of all 16,807.
    task, planted = planted_cantilever_task(SEVEN_LEVELS, 5, 100)
    run = agents.make("inverse").run(task, budget=40, seed=0)
    np.testing.assert_array_equal(run.best_x, planted)
    assert run.history.n_evaluations[0] <= 24  # found in the first batch of proposals


def _planar_planted(name: str, n: int):
    """(task with the target, planted x) for the first ``n`` planted targets of the task
    ``name`` that lie in the x-z plane (the gap's scope)."""
    task = hmenv.tasks.make(name)
    planted = planted_targets(task, 3 * n, seed=11)
    out = []
    for x, target in zip(planted.x, planted.targets, strict=True):
        if np.abs(target[..., 1]).max() == 0.0 and len(out) < n:
            out.append((task.with_targets(target), x))
    return out


@pytest.mark.parametrize("name", ["table3", "swimmer-parabola"])
def test_the_least_squares_proposal_recovers_a_planted_hybrid_design(name):
    # The planted design holds its solved shape exactly, so its gap is 0. Table 3's field is
    # fixed (a linear least-squares problem); the swimmer's two field magnitudes are designed
    # (variable projection), and only the product of M and B is fixed by the shape: the levels
    # of |M| pick the scale.
    for one, planted in _planar_planted(name, 4):
        proposal = least_squares_proposal(one, equilibrium_gap(one))
        assert one.evaluate(proposal[None])[0] < 1e-6  # the planted design's shape, solved
        made, truth = one.space.decode(proposal), one.space.decode(planted)
        torque = [np.einsum("ei,kj->keij", d.magnetization, d.fields) for d in (made, truth)]
        np.testing.assert_allclose(torque[0], torque[1], atol=1e-6 * np.abs(torque[1]).max())


def test_the_least_squares_proposal_recovers_planted_designs_with_signed_fields():
    # planted-v1's steps2: two designed fields of either sign along drawn x-z directions, so
    # that reversing both M and B is the same design too (the scale may be negative).
    suite = hmenv.suites.make("planted-v1")
    for i in range(5):
        task = suite.tasks[f"steps2-{i}"]
        proposal = least_squares_proposal(task, equilibrium_gap(task))
        assert task.evaluate(proposal[None])[0] < 1e-6


@settings(max_examples=200, derandomize=True, deadline=None)
@given(
    levels=st.lists(st.integers(0, 3), min_size=1, max_size=10).filter(any),
    scale=st.floats(0.3, 3.0),
    negative=st.booleans(),
    signed=st.booleans(),
    fractions=st.lists(st.floats(0.05, 1.0), min_size=2, max_size=2),
)
def test_the_magnitude_scale_puts_every_segment_on_a_level(
    levels, scale, negative, signed, fractions
):
    # A design on the levels, seen only through the product of M and B: |M| * c and B / c for
    # an unknown c of either sign. The factor found must
    # take every |M| back onto a level with every field within its bounds (not necessarily c:
    # |M| all in {0, 38} kA/m is also {0, 76} kA/m at half the field).
    domain = Hybrid()
    true_m = np.asarray(domain.magnitudes)[levels]
    if signed:  # planted-v1's steps2: either sign on each step
        low, high = np.full(2, -0.03), np.full(2, 0.03)
    else:  # the swimmer's: up, then down
        low, high = np.array([0.0, -0.03]), np.array([0.03, 0.0])
    true_b = np.asarray(fractions) * np.where(high > 0, 0.03, -0.03)
    c = -scale if negative else scale  # the least squares may land on either sign
    found = _magnitude_scale(domain, true_m * abs(c), true_b / c, low, high)
    magnitudes = true_m * abs(c) / abs(found)
    misfit = np.abs(magnitudes[:, None] - np.asarray(domain.magnitudes)).min(axis=1)
    assert misfit.max() < 1e-6 * domain.max_magnitude
    fields = true_b / c * found
    assert np.all(fields >= low - 1e-12) and np.all(fields <= high + 1e-12)


def test_the_inverse_agent_takes_the_least_squares_proposal_after_its_warm_start():
    # A warm start far from the planted design: the proposal is the second solve, and wins.
    (one, _), *_ = _planar_planted("swimmer-parabola", 1)
    run = agents.make("inverse", x0=tuple(np.zeros(one.dimension))).run(one, budget=5, seed=0)
    assert run.history.n_evaluations[0] == 1 and run.history.best_error[0] > 0.01
    assert run.history.evaluations_to(1e-6) == 2


def test_the_inverse_agent_beats_the_papers_best_on_table2_in_300_solves():
    task = hmenv.tasks.make("table2")
    run = agents.make("inverse").run(task, budget=300, seed=0)
    assert run.n_evaluations <= 300
    assert run.best_error < task.published_error  # 0.34 %; measured 0.18 %


def test_the_field_aligned_starts_lie_at_their_offsets_from_the_field_in_the_target_shape():
    # The element's angle in the target shape from the Kirchhoff state's node rotations (a
    # rotation about +y turns x towards -z), not from the chords the proposals are built on.
    task = hmenv.tasks.make("table3")
    proposals = aligned_proposals(task, (10.0, 30.0))
    assert proposals.shape == (4, task.dimension)
    _, rot = kirchhoff_state(task.structure, task.targets[0])
    node_angle = np.unwrap(np.arctan2(rot[:, 2, 0], rot[:, 0, 0]))  # the turned x axis
    element_angle = 0.5 * (node_angle[:-1] + node_angle[1:])
    segment = task.space.element_segment()
    for u, offset in zip(proposals, (10.0, 30.0, -10.0, -30.0), strict=True):
        m = task.relaxed().space.decode(u).magnetization
        assert np.all(np.linalg.norm(m, axis=1) > 0.99 * 114e3)  # the largest |M|
        world = np.degrees(np.arctan2(m[:, 2], m[:, 0]) + element_angle)  # field along +x
        world = (world + 180.0) % 360.0 - 180.0
        per_segment = np.array([world[segment == s].mean() for s in range(task.space.n_segments)])
        np.testing.assert_allclose(per_segment, offset, atol=1e-9)
    designed = hmenv.tasks.make("swimmer-parabola")  # its fields are design coordinates
    assert aligned_proposals(designed, (10.0,)) is None


@pytest.mark.slow
def test_the_inverse_agent_beats_the_papers_best_on_table3_in_300_solves():
    # The gap's minima are not reached by the ramp here: the field-aligned starts are.
    task = hmenv.tasks.make("table3")
    run = agents.make("inverse").run(task, budget=300, seed=0)
    assert run.n_evaluations <= 300
    assert run.best_error < task.published_error  # 0.40 % (planar); measured 0.246 %
    _, (info,) = task.evaluate_detailed(run.best_x[None])
    assert info["stable"].all() and not info["left_plane"].any()  # realizable in 3-D


@pytest.mark.slow
@pytest.mark.parametrize("name", ["table3", "swimmer-parabola", "gripper-robot-sine", "free3d"])
def test_the_inverse_agent_keeps_the_budget_and_is_deterministic(name):
    # Table 3 and the swimmer: the gap's proposals over a relaxation; the gripper robot (whose
    # arms are compared in their own frames) and a free 3-D magnetization have no gap:
    # multi-start L-BFGS-B alone.
    if name == "free3d":
        from hmenv import suites

        task = suites.make("planted-v1").tasks["free3d-0"]
    else:
        task = hmenv.tasks.make(name)
    first = agents.make("inverse").run(task, budget=25, seed=3)
    again = agents.make("inverse").run(task, budget=25, seed=3)
    assert first.n_evaluations <= 25
    assert first.best_error == again.best_error
    assert first.best_error == pytest.approx(task.evaluate(first.best_x[None])[0], rel=1e-12)


@pytest.mark.parametrize(
    "bad",
    [
        {"candidates": 0},
        {"starts": 0},
        {"share": 0.0},
        {"refined": 0},
        {"trust": 0.5},
        {"offsets": ()},
        {"offsets": (0.0, 10.0)},
        {"offsets": (90.0,)},
        {"offsets": "10"},
    ],
)
def test_the_inverse_agent_refuses_bad_hyperparameters(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        agents.make("inverse", **bad)


def test_the_gap_refuses_what_it_cannot_predict(solved_table3):
    beam, design, result = solved_table3
    with pytest.raises(ValueError, match="structure"):
        EquilibriumGap(hmenv.tasks.make("chiral-network").structure, result.nodes)
    lifted = result.nodes.copy()
    lifted[0, 3, 1] = 1e-4
    with pytest.raises(ValueError, match="targets"):
        EquilibriumGap(beam, lifted)
    gap = EquilibriumGap(beam, result.nodes)
    with pytest.raises(ValueError, match="magnetization"):
        gap.value_and_grad(design.magnetization[:5], design.fields)
    with pytest.raises(ValueError, match="fields"):
        gap.value_and_grad(design.magnetization, np.full((1, 3), np.nan))


@pytest.mark.slow
def test_the_table3_reach_script_prints_its_figures(capsys):
    from experiments import table3_reach

    table3_reach.main(["--budget", "300", "--iterations", "2"])
    out = capsys.readouterr().out
    assert "inverse agent, 300 solves: 0.246 %" in out
    assert out.count("per-element |M|") == 2
