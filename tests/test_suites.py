"""Planted tasks and the stored planted-v1 suite: known optimum, rejection rule, bit-identity."""

from __future__ import annotations

import json

import numpy as np
import pytest

import hmenv
from hmenv import planted as planted_module
from hmenv import suites
from hmenv.objective import relative_error
from hmenv.planted import planted

KINDS = [
    {"segments": 5},
    {"segments": 20},
    {"n_steps": 2, "fields": "designed"},
    {"domain": "free3d"},
    {"structure": "network-wall"},
    {"structure": "gripper", "n_steps": 2},
]


@pytest.fixture(scope="module")
def suite():
    return suites.make("planted-v1")


@pytest.mark.parametrize("kind", KINDS, ids=lambda k: "-".join(map(str, k.values())))
def test_a_planted_task_is_solved_exactly_by_its_planted_design(kind):
    task = planted(3, **kind)
    assert task.evaluate(task.planted_x[None])[0] < 1e-12
    # The target is the shape hmenv.simulate gives the planted design, solved on its own.
    result = hmenv.simulate(task.structure, task.space.decode(task.planted_x), record_path=False)
    assert result.converged.all() and result.stable.all()
    np.testing.assert_allclose(result.nodes, task.targets, rtol=0, atol=1e-12 * task.length)
    # ... and no other design is: a nudge of one coordinate costs error.
    nudge = 0.2 * np.random.default_rng(0).choice([-1.0, 1.0], task.dimension)
    x = np.clip(task.planted_x + nudge, -1.0, 1.0)
    assert task.evaluate(x[None])[0] > 1e-6


def test_planted_draws_obey_the_rejection_rule_and_the_keywords():
    task = planted(0, segments=5, n_steps=2, fields="designed", structure="network-wall")
    assert task.space.n_segments == 5 and task.n_steps == 2
    assert task.dimension == 5 * 2 + 2  # (|M|, θ) per segment, one B per step
    assert task.structure.n_elements == 20
    straight = task.structure.nodes
    assert np.all(relative_error(straight, task.targets) >= 0.2)  # not barely deformed
    assert relative_error(task.targets[0], task.targets[1]) >= 0.1  # the two steps differ
    free = planted(0, domain="free3d")
    assert np.abs(free.targets[..., 1]).max() > 1e-4 * free.length  # out of the x-z plane
    assert np.abs(planted(0).targets[..., 1]).max() == 0.0  # hybrid stays planar
    # Same seed, same draw; another seed, another one.
    assert np.array_equal(planted(7).planted_x, planted(7).planted_x)
    assert not np.array_equal(planted(7).planted_x, planted(8).planted_x)


def test_a_planar_wall_takes_the_cantilevers_shape_but_not_out_of_the_plane():
    """In the x-z plane the width cancels (bending, shear and extension stiffness and the
    magnetic couple all scale with it), which is why the suite's wall class is free 3-D."""
    for domain, low, high in (("hybrid", 0.0, 1e-9), ("free3d", 0.05, np.inf)):
        cantilever = planted(4, domain=domain)
        d = planted_module.to_dict(cantilever)
        d["spec"] = {**d["spec"], "structure": "network-wall"}
        wall = planted_module.from_dict(d)  # the cantilever's targets on the wall
        assert wall.structure is not cantilever.structure
        assert low <= wall.evaluate(cantilever.planted_x[None])[0] <= high, domain


def test_rejection_reasons():
    task = planted(0)
    straight = task.structure.nodes
    _, bent = task.evaluate_one(task.planted_x)
    assert planted_module.rejection(bent, straight, 0.2) is None
    flat = {**bent, "nodes": straight[None]}
    assert planted_module.rejection(flat, straight, 0.2) == "barely deformed"
    unstable = {**bent, "stable": np.array([False])}
    reason = "not stable in 3-D, or out of the plane"
    assert planted_module.rejection(unstable, straight, 0.2) == reason
    assert planted_module.rejection({**bent, "left_plane": np.array([True])}, straight, 0.2) == (
        reason
    )
    # In the planar idealisation only convergence counts.
    assert planted_module.rejection(unstable, straight, 0.2, planar=True) is None
    assert planted_module.rejection({**bent, "converged": np.array([False])}, straight, 0.2) == (
        "not converged"
    )
    twice = {"nodes": np.stack([bent["nodes"][0]] * 2), "stable": [True] * 2,
             "converged": [True] * 2, "left_plane": [False] * 2}  # fmt: skip
    assert planted_module.rejection(twice, straight, 0.2) == "two consecutive steps alike"


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"domain": "planar"}, "domain"),
        ({"fields": "free"}, "fields"),
        ({"structure": "plate"}, "structure"),
        ({"n_steps": 0}, "n_steps"),
        ({"min_deflection": 1.5}, "min_deflection"),
        ({"fields": [0, 0, 1]}, "fields"),
        ({"targets": None}, "overrides"),
        ({"n_segments": 3}, "overrides"),
    ],
)
def test_planted_bad_arguments_name_themselves(kwargs, name):
    with pytest.raises(ValueError, match=f"^{name}:"):
        planted(0, **kwargs)
    with pytest.raises(ValueError, match="^seed:"):
        planted(-1)


def test_the_suite_is_bit_identical_across_makes_and_to_its_file(suite):
    again = suites.make("planted-v1")
    stored = json.loads(suites.path("planted-v1").read_text())
    assert stored["suite"] == "planted-v1"
    assert list(suite.tasks) == list(again.tasks) == [r["name"] for r in stored["instances"]]
    assert len(suite.tasks) == 30 and suite.class_names() == (
        "seg5", "seg10", "seg20", "steps2", "free3d", "wall",
    )  # fmt: skip
    assert suite.digest == again.digest
    for row in stored["instances"]:
        a, b = suite.tasks[row["name"]], again.tasks[row["name"]]
        for task in (a, b):
            assert task.targets.tobytes() == np.array(row["targets"]).tobytes()
            assert task.planted_x.tobytes() == np.array(row["planted_x"]).tobytes()
        assert suite.classes[row["name"]] == row["class"]


def test_every_suite_instance_is_solved_by_its_planted_design(suite):
    for task in suite.tasks.values():
        assert task.evaluate(task.planted_x[None])[0] < 1e-12, task.name


def test_the_stored_draws_are_redrawn_from_their_seeds(suite):
    """The design vectors come from the generator alone: redrawn bit for bit. The solved
    targets are floating-point results: here, to 1e-12 L (bit for bit on the machine that
    wrote the file)."""
    classes = {cls: kw for cls, kw, _ in suites._SUITES["planted-v1"][0]}
    for name in ("seg5-3", "steps2-1", "free3d-0", "wall-104"):
        stored = suite.tasks[name]
        cls, seed = name.rsplit("-", 1)
        fresh = planted(int(seed), name=name, **classes[cls])
        assert fresh.planted_x.tobytes() == stored.planted_x.tobytes()
        assert fresh.spec == stored.spec
        np.testing.assert_allclose(fresh.targets, stored.targets, atol=1e-12 * stored.length)


def test_unknown_suite():
    with pytest.raises(ValueError, match=r"^suite: unknown suite 'planted-v0'; registered: "):
        suites.make("planted-v0")
