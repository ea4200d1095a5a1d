"""The explicit solver out of the plane (issues 12 and 20): damped dynamics against the static
solver, whose algorithm (continuation and Newton's method) it does not share.

The explicit solver's default internal forces are the rod model's (``element="rod"``). The
paper's incremental element (``element="paper"``) is exact in the plane but keeps a
path-dependent error in 3-D: on these designs it lands 2 to 22 % of L away (docs/model.md,
"The explicit scheme").
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import eigh

import hmenv
from hmenv.paper import PUBLISHED_DESIGNS
from hmenv.physics.explicit import ExplicitOptions, _lumped, critical_time_step, solve_explicit
from hmenv.physics.static import tangent_stiffness

# 3-D dynamics take seconds a check: with the slow ones (the default run keeps
# test_solver_agreement's and the env's explicit checks).
pytestmark = pytest.mark.slow

#: y -> -y: the mirror image in the x-z plane.
MIRROR = np.array([1.0, -1.0, 1.0])
STALLED = Path(__file__).parent / "data" / "stalled_designs.json"


def mean_distance(a, b, length):
    """(k,) mean node distance of a and b (k, n, 3), as a fraction of ``length``."""
    return np.linalg.norm(a - b, axis=-1).mean(axis=-1) / length


def imperfect(design, fraction):
    """``design`` with the explicit solver's ``imperfection`` added to its fields."""
    tilt = fraction * np.linalg.norm(design.fields, axis=1)
    return hmenv.Design(design.magnetization, design.fields + tilt[:, None] * [0.0, 1.0, 0.0])


@pytest.fixture(scope="module")
def table3():
    return hmenv.tasks.make("table3")


def twisted(task, amplitude=0.5, scale=1.0):
    """A table3 design with an out-of-plane magnetization part: a 3-D problem that has no
    plane to leave (no bifurcation), bent and twisted by ``scale`` of the task's field."""
    design = task.space.decode(np.random.default_rng(1).uniform(-1, 1, task.dimension))
    mag = design.magnetization.copy()
    n = mag.shape[0]
    mag[:, 1] = amplitude * np.linalg.norm(mag, axis=1) * np.sin(np.linspace(0.0, 3.0, n))
    return hmenv.Design(mag, design.fields * scale)


@pytest.mark.slow
def test_a_genuinely_3d_design_settles_on_the_static_equilibrium(table3):
    design = twisted(table3)
    static = hmenv.simulate(table3.structure, design, symmetry="none", record_path=False)
    four_seconds = ExplicitOptions(duration=4.0)
    dynamic = solve_explicit(table3.structure, design, four_seconds, record_path=False)
    assert static.converged.all() and dynamic.converged.all()
    assert np.abs(static.nodes[0, -1, 1]) > 0.5 * table3.length  # far out of the plane
    assert mean_distance(dynamic.nodes, static.nodes, table3.length).max() < 1e-6
    # The paper's incremental element keeps its path-dependent error in 3-D (was the cause).
    paper_element = ExplicitOptions(duration=4.0, element="paper")
    paper = solve_explicit(table3.structure, design, paper_element, record_path=False)
    assert mean_distance(paper.nodes, static.nodes, table3.length).max() > 0.05


@pytest.mark.slow
def test_the_critical_time_step_bounds_the_exact_one(table3):
    # The exact limit 2 / omega_max: the dense tangent at the straight state against the lumped
    # mass matrix.
    design = twisted(table3)
    structure = table3.structure
    straight = np.repeat(np.eye(3)[None], structure.n_nodes, 0)
    _, k, dofs = tangent_stiffness(structure, design, structure.nodes, straight, design.fields[0])
    mass, inertia = _lumped(structure, structure.element_properties(), 2000.0)
    m = np.zeros((dofs.n_dofs, dofs.n_dofs))
    for node in range(structure.n_nodes):
        idx = dofs.index[node]
        if (idx >= 0).all():
            m[idx[:3], idx[:3]] = mass[node]
            m[np.ix_(idx[3:], idx[3:])] = inertia[node]
    exact = 2.0 / np.sqrt(eigh(k.toarray(), m, eigvals_only=True).max())
    bound = critical_time_step(structure, design)
    assert 0.7 * exact < bound <= exact
    assert bound == pytest.approx(critical_time_step(structure, design, element="paper"), rel=0.05)


def left_plane_designs():
    """Three designs that leave the plane: the paper's Table 3 PSO (a snap out of the plane
    at 36 % of its ramp) and two random two-step swimmer-parabola designs (smooth departures
    in step 2)."""
    table3 = hmenv.tasks.make("table3")
    swimmer = hmenv.tasks.make("swimmer-parabola")
    x = np.random.default_rng(0).uniform(-1, 1, (12, swimmer.dimension))
    return {
        "table3-pso": (table3, PUBLISHED_DESIGNS["table3-pso"].design()),
        "swimmer-1": (swimmer, swimmer.space.decode(x[1])),
        "swimmer-5": (swimmer, swimmer.space.decode(x[5])),
    }


@pytest.mark.parametrize(
    "name",
    ["table3-pso", pytest.param("swimmer-1", marks=pytest.mark.slow),
     pytest.param("swimmer-5", marks=pytest.mark.slow)],
)  # fmt: skip
@pytest.mark.slow
def test_explicit_lands_on_the_static_default_where_the_plane_is_left(name):
    # Issue 12: mean node distance <= 0.5 % of L, mirror images identified (the imperfection
    # picks +y, the static sign rule may pick the other side).
    task, design = left_plane_designs()[name]
    static = hmenv.simulate(task.structure, design, record_path=False)
    assert static.left_plane.any()
    imperfect_field = ExplicitOptions(imperfection=1e-4, duration=4.0)
    dynamic = hmenv.simulate(
        task.structure, design, solver="explicit", options=imperfect_field, record_path=False
    )
    assert dynamic.converged.all() and dynamic.left_plane.any()
    dist = np.minimum(
        mean_distance(dynamic.nodes, static.nodes, task.length),
        mean_distance(dynamic.nodes, static.nodes * MIRROR, task.length),
    )
    assert dist.max() < 5e-4


def stalled(robot):
    designs = json.loads(STALLED.read_text())["designs"]
    return [d for d in designs if (d["robot"] is None) == (robot is None)]


def stalled_case(record):
    task = hmenv.tasks.make(record["task"])
    u = np.asarray(record["vector"])
    if record["robot"] is None:
        return task.structure, task.space.decode(u), "none"
    build = hmenv.robots.swimmer if record["robot"] == "swimmer" else hmenv.robots.gripper
    robot = build(task.space.decode(u))
    return robot.structure, robot.design, "auto"


def check_stalled(record, duration):
    # Issue 20: the formerly stalled design, static and explicit with the same imperfection,
    # within 1 % of L (largest node distance).
    structure, design, symmetry = stalled_case(record)
    length = float(structure.element_lengths().sum())
    static = hmenv.simulate(
        structure, imperfect(design, 1e-4), symmetry=symmetry, record_path=False
    )
    imperfect_field = ExplicitOptions(imperfection=1e-4, duration=duration)
    dynamic = hmenv.simulate(
        structure, design, solver="explicit", options=imperfect_field, record_path=False
    )
    assert static.converged.all() and dynamic.converged.all()
    assert np.abs(static.nodes - dynamic.nodes).max() < 1e-2 * length


@pytest.mark.slow
@pytest.mark.parametrize("index", [0, 1])
def test_formerly_stalled_lone_beams_agree_with_damped_dynamics(index):
    check_stalled(stalled(None)[index], duration=2.0)


@pytest.mark.slow
@pytest.mark.parametrize("index", [0, 40])
def test_formerly_stalled_robots_agree_with_damped_dynamics(index):
    check_stalled(stalled("robot")[index], duration=2.0)


def test_the_axial_magnetic_force_belongs_to_the_paper_element(table3):
    design = twisted(table3)
    with pytest.raises(ValueError, match="axial_magnetic_force"):
        solve_explicit(table3.structure, design, ExplicitOptions(axial_magnetic_force=True))
    with pytest.raises(ValueError, match="element"):
        solve_explicit(table3.structure, design, ExplicitOptions(element="beam"))
