"""Exact adjoint sensitivities against central finite differences of re-solved equilibria.

The reference does not use the adjoint: each input of the Design is perturbed by +-h, the
problem is solved again (tightly), and the loss differenced.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import design_with_a_gradient, paper_beam

import hmenv
from hmenv import robots
from hmenv.physics.static import StaticOptions

TIGHT = StaticOptions(tolerance=1e-11, path_tolerance=1e-6)
#: Relative steps of the finite differences, per input kind (scale: a typical value).
STEPS = {"magnetization": 1e5 * 1e-5, "fields": 0.03 * 1e-5, "shear_modulus": 3e5 * 1e-5}


def _solve(structure, design, symmetry):
    return hmenv.simulate(structure, design, symmetry=symmetry, options=TIGHT, max_path_frames=0)


def _perturbed(structure, design, kind, index, step):
    mag, fields = design.magnetization.copy(), design.fields.copy()
    shear = np.broadcast_to(
        structure.shear_modulus if design.shear_modulus is None else design.shear_modulus,
        (structure.n_elements,),
    ).copy()
    {"magnetization": mag, "fields": fields, "shear_modulus": shear}[kind][index] += step
    return hmenv.Design(mag, fields, shear)


def _check(structure, design, symmetry, weights, rng, n_samples=4, rtol=1e-5, in_plane=False):
    """The adjoint of the loss sum(weights * nodes) against finite differences; ``in_plane``
    leaves out the y components of M and B."""
    res = _solve(structure, design, symmetry)
    assert res.all_converged and not res.jumped.any()
    grad = hmenv.adjoint(structure, design, res, weights)
    assert grad.defined
    for kind, step in STEPS.items():
        analytic = getattr(grad, kind)
        assert np.isfinite(analytic).all()
        entries = np.arange(analytic.size)
        if in_plane and kind != "shear_modulus":
            entries = entries[entries % 3 != 1]
        for flat in rng.choice(entries, min(n_samples, entries.size), replace=False):
            index = np.unravel_index(flat, analytic.shape)
            loss = [
                float((weights * _solve(structure, d, symmetry).nodes).sum())
                for d in (
                    _perturbed(structure, design, kind, index, step),
                    _perturbed(structure, design, kind, index, -step),
                )
            ]
            fd = (loss[0] - loss[1]) / (2 * step)
            # Entries far below the largest one are compared at 1e-3 of it: the finite
            # differences carry the solver's tolerance over the step, about 1e-8 of it.
            scale = max(abs(fd), abs(analytic[index]), np.abs(analytic).max() * 1e-3)
            assert abs(analytic[index] - fd) <= rtol * scale, (kind, index, analytic[index], fd)


@pytest.mark.parametrize("name", ["table1", "table2", "table3", "swimmer-parabola"])
@pytest.mark.parametrize("symmetry", ["planar", "none"])
def test_adjoint_matches_finite_differences(name, symmetry):
    # Continuous graded (table1), discrete (table2), hybrid (table3) and two designed field
    # steps (swimmer), solved in the plane and in full 3-D; a loss with and without y parts.
    rng = np.random.default_rng(7)
    task = hmenv.tasks.make(name)
    for _ in range(20):  # the first random design whose path has no jump
        design = task.space.decode(rng.uniform(-1, 1, task.dimension))
        res = _solve(task.structure, design, symmetry)
        if res.all_converged and not res.jumped.any():
            break
    if symmetry == "planar":
        weights = rng.normal(size=(task.n_steps, task.structure.n_nodes, 3)) * [1, 0, 1]
    else:
        weights = rng.normal(size=(task.n_steps, task.structure.n_nodes, 3))
    _check(task.structure, design, symmetry, weights, rng)


def test_adjoint_matches_finite_differences_in_3d_with_a_free_magnetization():
    rng = np.random.default_rng(3)
    beam = paper_beam()
    mag = rng.normal(size=(20, 3)) * 6e4
    design = hmenv.Design(mag, [[0.01, 0.004, 0.012], [-0.006, 0.0, 0.015]])
    _check(beam, design, "auto", rng.normal(size=(2, 21, 3)), rng)


def test_adjoint_matches_finite_differences_past_a_loss_of_planar_stability():
    # A swimmer design whose second step leaves the plane smoothly: its equilibrium is 3-D. The
    # y components of M and B are left out: the sign of a perturbation of them picks one of
    # the two mirror branches, so their finite differences straddle the pitchfork.
    rng = np.random.default_rng(5)
    task = hmenv.tasks.make("swimmer-parabola")
    x = np.random.default_rng(0).uniform(-1, 1, (6, task.dimension))[5]
    design = task.space.decode(x)
    assert list(_solve(task.structure, design, "auto").left_plane) == [False, True]
    weights = rng.normal(size=(2, task.structure.n_nodes, 3))
    _check(task.structure, design, "auto", weights, rng, in_plane=True)


def test_adjoint_matches_finite_differences_on_a_network():
    rng = np.random.default_rng(11)
    beam = hmenv.tasks.make("network-1", n_elements=10).structure
    designs = [
        hmenv.Design(np.tile([6e4 * (-1) ** k, 0.0, 3e4], (10, 1)), [[0.0, 0.0, 0.02]])
        for k in range(4)
    ]
    net = robots.chiral_network(designs, fields=[[0.0, 0.0, 0.02]], beam=beam, cells=(1, 1))
    weights = rng.normal(size=(1, net.structure.n_nodes, 3))
    _check(net.structure, net.design, "auto", weights, rng, n_samples=3)


def test_a_jumped_step_has_no_gradient_and_says_why():
    # The reversal of test_static_references: step 3 snaps through a limit point.
    from hmenv.materials import young_modulus

    ei = young_modulus(303e3) * 0.875e-3**4 / 12.0
    area = 0.875e-3**2

    def at(q, deg):
        b = q * ei / (area * 100e3 * 17.5e-3**2)
        return b * np.array([np.cos(np.radians(deg)), 0.0, np.sin(np.radians(deg))])

    mag = np.tile([100e3, 0.0, 0.0], (40, 1))
    design = hmenv.Design(mag, [at(2.0, 175.0), at(12.0, 185.0), at(2.0, 185.0)])
    res = hmenv.simulate(paper_beam(40), design, symmetry="planar")
    assert list(res.jumped) == [False, False, True]
    grad = hmenv.adjoint(paper_beam(40), design, res, np.ones((3, 41, 3)) * [1, 0, 1])
    assert not grad.defined and grad.reason[:2] == ("", "") and "jumped" in grad.reason[2]
    assert np.isfinite(grad.fields[:2]).all() and np.isnan(grad.fields[2]).all()
    assert np.isnan(grad.magnetization).all() and np.isnan(grad.shear_modulus).all()


def test_bad_input_is_refused_with_the_argument_named():
    beam = paper_beam()
    design = hmenv.Design(np.tile([1e5, 0.0, 0.0], (20, 1)), [[0.0, 0.0, 0.01]])
    res = hmenv.simulate(beam, design)
    with pytest.raises(ValueError, match="dloss_dnodes"):
        hmenv.adjoint(beam, design, res, np.ones((1, 20, 3)))
    bad = np.ones((1, 21, 3))
    bad[0, 3, 1] = np.nan
    with pytest.raises(ValueError, match="dloss_dnodes"):
        hmenv.adjoint(beam, design, res, bad)
    with pytest.raises(ValueError, match="result"):
        hmenv.adjoint(beam, design, "not a result", np.ones((1, 21, 3)))
    failed = hmenv.simulate(beam, design, options=StaticOptions(max_total_iterations=1))
    assert not failed.converged[0]
    with pytest.raises(ValueError, match="result: field step 0 did not converge"):
        hmenv.adjoint(beam, design, failed, np.ones((1, 21, 3)))


def _free_3d_task():
    from hmenv.spaces import Free3D, FreeField

    return hmenv.tasks.Task.custom(
        [lambda x: 0.02 * x**2], [FreeField(0.03)], Free3D(), segments=5, name="free-3d"
    )


@pytest.mark.parametrize(
    "make",
    [
        lambda: hmenv.tasks.make("table1"),  # continuous |M|, graded G
        lambda: hmenv.tasks.make("table2").relaxed(),  # discrete M_x, relaxed
        lambda: hmenv.tasks.make("table3"),  # hybrid: the angles move, the levels do not
        lambda: hmenv.tasks.make("table3").relaxed(),  # |M| continuous too
        lambda: hmenv.tasks.make("swimmer-sine"),  # two designed field steps
        _free_3d_task,  # free 3-D direction of M and of B
    ],
    ids=[
        "continuous-graded",
        "discrete-relaxed",
        "hybrid",
        "hybrid-relaxed",
        "two-step",
        "free-3d",
    ],
)
def test_value_and_grad_matches_finite_differences_of_evaluate(make):
    task = make()
    rng = np.random.default_rng(2)
    x, errors, grads = design_with_a_gradient(task, rng)  # no jump: a gradient
    assert errors[0] == pytest.approx(task.evaluate(x[None])[0], rel=1e-12)
    h = 1e-6
    fd = np.empty(task.dimension)
    for j in range(task.dimension):
        step = np.zeros(task.dimension)
        step[j] = h
        fd[j] = (task.evaluate((x + step)[None])[0] - task.evaluate((x - step)[None])[0]) / (2 * h)
    np.testing.assert_allclose(grads[0], fd, rtol=0, atol=1e-5 * np.abs(fd).max())


def test_set_coordinates_have_no_derivative_until_relaxed():
    task = hmenv.tasks.make("table3")
    levels = task.space.levels > 0
    _, grads = task.value_and_grad(np.zeros((1, task.dimension)))
    assert (grads[0, levels] == 0).all() and (grads[0, ~levels] != 0).any()
    relaxed = task.relaxed()
    assert (relaxed.space.levels == 0).all()
    _, grads = relaxed.value_and_grad(relaxed.space.encode(task.space.decode(np.zeros(20)))[None])
    assert (grads[0, levels] != 0).any()
