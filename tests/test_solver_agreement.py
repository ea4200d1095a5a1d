"""The explicit and static solvers agree by default (docs/model.md, "The explicit scheme").

Under ``symmetry="auto"`` (both solvers' default) a beam symmetric about the x-z plane stays in
it where the plane is stable in 3-D and leaves it where it is not: the static solver by its
out-of-plane certificate, the explicit one through a small out-of-plane field imperfection
(``explicit.DEFAULT_IMPERFECTION``, 1e-4 |B|) from the field step where that certificate finds
the plane lost, signed towards the static solve's side of the mirror pair. Compared as returned,
mirror images not identified. ``python -m experiments.bench_explicit_agreement`` measures the
same on 50 random designs of each of table3 and swimmer-parabola.
"""

from __future__ import annotations

import numpy as np
import pytest

import hmenv
from hmenv.paper import beam as paper_beam
from hmenv.paper import published_design
from hmenv.physics.explicit import (
    DEFAULT_IMPERFECTION,
    ExplicitOptions,
    resolve_imperfection,
    solve_explicit,
)

#: Mean node distance (fraction of L) within which the two defaults agree (the issue's bound).
AGREEMENT = 2e-3


def mean_distance(a, b, length):
    """(k,) mean node distance of a and b (k, n, 3), as a fraction of ``length``."""
    return np.linalg.norm(a - b, axis=-1).mean(axis=-1) / length


def random_design(name, index, seed=0):
    """Design ``index`` of ``experiments.bench_explicit_agreement``'s random designs."""
    task = hmenv.tasks.make(name)
    vectors = np.random.default_rng(seed).uniform(-1.0, 1.0, (index + 1, task.space.dimension))
    return task, task.space.decode(vectors[index])


@pytest.fixture(scope="module")
def pso():
    return paper_beam(20), published_design("table3-pso", 20)


@pytest.mark.slow
def test_the_table3_pso_design_leaves_the_plane_in_both_solvers_by_default(pso):
    # Before the default imperfection the explicit solver stayed in the plane (error 0.41 %)
    # and the static one left it (15.1 %): 6.04 % of L apart.
    beam, design = pso
    static = hmenv.simulate(beam, design, record_path=False)
    explicit = hmenv.simulate(beam, design, solver="explicit", record_path=False)
    assert static.left_plane.all() and explicit.left_plane.all()
    assert explicit.converged.all()
    assert (mean_distance(explicit.nodes, static.nodes, beam.length) < AGREEMENT).all()
    # The same side of the mirror pair: the tips agree in y, not only up to its sign.
    assert np.sign(explicit.nodes[-1, -1, 1]) == np.sign(static.nodes[-1, -1, 1]) != 0


@pytest.mark.slow
@pytest.mark.parametrize(("name", "index"), [("table3", 22), ("swimmer-parabola", 1)])
def test_random_designs_that_leave_the_plane_agree_by_default(name, index):
    # table3 22 leaves the plane at 72 % of its ramp through a static jump (result.jumped);
    # swimmer-parabola 1 leaves it in its second field step, at 70 % of the ramp.
    task, design = random_design(name, index)
    static = hmenv.simulate(task.structure, design, record_path=False)
    explicit = hmenv.simulate(task.structure, design, solver="explicit", record_path=False)
    assert static.left_plane.any() and explicit.converged.all()
    np.testing.assert_array_equal(explicit.left_plane, static.left_plane)
    assert (mean_distance(explicit.nodes, static.nodes, task.length) < AGREEMENT).all()


@pytest.mark.slow
def test_a_design_whose_plane_stays_stable_stays_planar_and_agrees():
    task, design = random_design("table3", 0)
    static = hmenv.simulate(task.structure, design, record_path=False)
    assert not static.left_plane.any() and np.isnan(static.exit_load).all()
    explicit = hmenv.simulate(task.structure, design, solver="explicit", record_path=False)
    assert explicit.converged.all() and not explicit.left_plane.any()
    assert (mean_distance(explicit.nodes, static.nodes, task.length) < AGREEMENT).all()
    # No imperfection there: the paper's planar scheme, bit for bit.
    planar = solve_explicit(task.structure, design, record_path=False, symmetry="planar")
    np.testing.assert_array_equal(explicit.nodes, planar.nodes)


def test_the_imperfection_follows_symmetry_unless_given(pso):
    beam, design = pso
    default = ExplicitOptions()
    assert default.imperfection is None

    def resolved(structure, design, options, symmetry):
        return resolve_imperfection(structure, design, options, symmetry).tolist()

    # The static solve goes to +y; a field part along -y favours that side here.
    assert resolved(beam, design, default, "auto") == [-DEFAULT_IMPERFECTION]
    assert resolved(beam, design, default, "none") == [-DEFAULT_IMPERFECTION]
    assert resolved(beam, design, default, "planar") == [0.0]
    given = ExplicitOptions(imperfection=3e-5)
    for symmetry in ("auto", "planar", "none"):
        assert resolved(beam, design, given, symmetry) == [3e-5]
    task, stable = random_design("table3", 0)
    assert resolved(task.structure, stable, default, "auto") == [0.0]
    assert np.abs(resolved(task.structure, stable, default, "none")).tolist() == [1e-4]
    # From the step where the static certificate finds the plane lost (the second here).
    swimmer, late = random_design("swimmer-parabola", 1)
    steps = resolved(swimmer.structure, late, default, "auto")
    assert steps[0] == 0.0 and abs(steps[1]) == DEFAULT_IMPERFECTION
    # A problem without the plane's symmetry has no plane to leave: no imperfection.
    tilted = hmenv.Design(design.magnetization, design.fields + [0.0, 1e-3, 0.0])
    assert resolved(beam, tilted, default, "auto") == [0.0]
    with pytest.raises(ValueError, match="symmetry"):
        resolve_imperfection(beam, design, default, "mirror")
    with pytest.raises(ValueError, match="imperfection"):
        ExplicitOptions(imperfection=-1e-4)
