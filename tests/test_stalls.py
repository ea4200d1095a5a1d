"""Regression test of issue 20: random designs whose full 3-D static solve used to stall.

tests/data/stalled_designs.json holds their design vectors (robots built whole from a task's
decoded beam, lone beams solved with ``symmetry="none"``). Each must now converge, and its end
state must be a stable equilibrium, checked outside the continuation: a Newton step computed
here from the sparse tangent is negligible and the Jacobi-scaled tangent is positive definite.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse.linalg as sla

import hmenv
from hmenv.physics.static import tangent_stiffness

DESIGNS = json.loads((Path(__file__).parent / "data" / "stalled_designs.json").read_text())[
    "designs"
]
BEAMS = [d for d in DESIGNS if d["robot"] is None]
ROBOTS = [d for d in DESIGNS if d["robot"] is not None]
#: A few robots of each kind on the default run, every one of them under -m slow.
QUICK_ROBOTS = [d for d in ROBOTS if d["robot"] == "gripper"][:2] + [
    d for d in ROBOTS if d["robot"] == "swimmer"
][:2]


def _case(record):
    """(structure, design, symmetry) of a stored record."""
    task = hmenv.tasks.make(record["task"])
    design = task.space.decode(np.asarray(record["vector"], float))
    if record["robot"] is None:
        return task.structure, design, "none"
    build = hmenv.robots.swimmer if record["robot"] == "swimmer" else hmenv.robots.gripper
    robot = build(design)
    return robot.structure, robot.design, "auto"


def _check_stable_equilibrium(structure, design, result):
    """Each step's end state: Newton step below 1e-5 (rad, fraction of the element length)
    and a positive definite tangent, from a sparse solve and a dense eigensolver used here."""
    shortest = structure.element_lengths().min()
    for k in range(design.n_steps):
        grad, tangent, dofs = tangent_stiffness(
            structure, design, result.nodes[k], result.rotations[k], design.fields[k]
        )
        scale = 1.0 / np.sqrt(tangent.diagonal())
        scaled = tangent.toarray() * scale[:, None] * scale[None, :]
        lowest = np.linalg.eigvalsh(scaled)[0]
        assert lowest > 0.0, f"step {k}: tangent not positive definite ({lowest:.2e})"
        step = -sla.spsolve(tangent.tocsc(), grad)
        translation = dofs.index[:, :3][dofs.index[:, :3] >= 0]
        rotation = dofs.index[:, 3:][dofs.index[:, 3:] >= 0]
        assert np.abs(step[translation]).max() / shortest < 1e-5
        assert np.abs(step[rotation]).max() < 1e-5


def _solve_and_check(record):
    structure, design, symmetry = _case(record)
    result = hmenv.simulate(structure, design, record_path=False, symmetry=symmetry)
    assert result.converged.all(), result.reason
    _check_stable_equilibrium(structure, design, result)
    return result


def test_data_holds_the_stalled_designs():
    assert len(BEAMS) == 21 and len(ROBOTS) == 134
    for record in DESIGNS:
        task = hmenv.tasks.make(record["task"])
        assert len(record["vector"]) == task.dimension
        assert np.all(np.abs(record["vector"]) <= 1.0)


@pytest.mark.parametrize("index", range(len(BEAMS)))
def test_stalled_beams_reach_a_stable_equilibrium(index):
    _solve_and_check(BEAMS[index])


@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(QUICK_ROBOTS)))
def test_stalled_robots_reach_a_stable_equilibrium(index):
    _solve_and_check(QUICK_ROBOTS[index])


@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(ROBOTS)))
def test_every_stalled_robot_reaches_a_stable_equilibrium(index):
    _solve_and_check(ROBOTS[index])


def test_a_3d_path_keeps_its_branch_where_two_pass_close():
    """tests/data/branch_switch.json: a swimmer robot whose second ramp passes close to another
    stable branch. Damped dynamics (the explicit solver's end states, stored) stays on its own;
    so does the static solver, by cutting back the increments where the path's tangent turns
    (StaticOptions.max_tangent_turn). Without that check it crosses to the other branch."""
    case = json.loads((Path(__file__).parent / "data" / "branch_switch.json").read_text())
    structure, design, symmetry = _case(case)
    tilt = 1e-4 * np.linalg.norm(design.fields, axis=1)  # the explicit run's imperfection
    imperfect = hmenv.Design(design.magnetization, design.fields + tilt[:, None] * [0, 1, 0])
    length = structure.element_lengths().sum()
    explicit = np.asarray(case["explicit_nodes"])

    def distance(**options):
        res = hmenv.simulate(
            structure,
            imperfect,
            record_path=False,
            symmetry=symmetry,
            options=hmenv.physics.StaticOptions(**options),
        )
        assert res.converged.all(), res.reason
        return np.abs(res.nodes - explicit).max() / length

    assert distance() < 1e-6
    assert distance(max_tangent_turn=np.pi) > 0.03
