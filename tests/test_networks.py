"""Networks of rods and the paper's robots (hmenv.structure.network, hmenv.robots).

References: the single cantilever (a network of one beam, and each arm of a star, swimmer or
gripper whose field is unchanged by the turn between its arms), the small-deflection theory of
a two-member frame (closed form, derived below by the unit-load method), rigid rotations of a
whole network, and the explicit solver against the static one on the chiral network.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from helpers import (
    LENGTH,
    PUBLISHED_DESIGNS,
    SHEAR_MODULUS,
    SIDE,
    hybrid_magnetization,
    paper_beam,
    published_design,
)

import hmenv
from hmenv import robots
from hmenv.materials import young_modulus
from hmenv.physics.explicit import critical_time_step
from hmenv.physics.rotations import exp_map
from hmenv.structure import RIGID, Rod, network, rotation_about
from hmenv.tasks import make

# Table 6 PSO rows (|M| kA/m, theta_M deg), used as test designs of the 4 network beams in
# their tasks' frames (the paper's own errors are not reproduced: docs/model.md, "The paper's
# cases").
TABLE6_PSO = [
    ([114, 114, 114, 76, 0, 38, 38, 76, 38, 38],
     [183.6, 182.6, 102.6, 100.4, 0, 84.2, 73.9, 66.7, 55.5, 32.7]),
    ([114, 76, 114, 0, 0, 76, 76, 38, 76, 38],
     [328.2, 298.1, 64.4, 0, 0, 109.2, 94.5, 109.7, 141.7, 114.4]),
    ([114, 114, 0, 114, 38, 38, 38, 114, 0, 0],
     [12.2, 5.0, 0, 82.4, 102.5, 71.6, 106.4, 130.4, 0, 0]),
    ([114, 76, 0, 0, 76, 0, 38, 0, 0, 76],
     [188.6, 173.5, 0, 0, 104.9, 0, 303.6, 0, 0, 56.1]),
]  # fmt: skip


def network_designs(n_elements=20):
    designs = []
    for k, (mag, angle) in enumerate(TABLE6_PSO):
        field = make(f"network-{k + 1}").space.decode(np.zeros(20)).fields
        designs.append(hmenv.Design(hybrid_magnetization(mag, angle, n_elements), field))
    return designs


def paper_rod(start, end, n_elements=20, width_axis=None, **kwargs):
    return Rod(start, end, n_elements, SIDE, SIDE, SHEAR_MODULUS, width_axis, **kwargs)


# --- a network of one beam, any orientation -------------------------------------------------


@pytest.mark.parametrize("solver", ["static", pytest.param("explicit", marks=pytest.mark.slow)])
def test_a_network_of_one_beam_equals_the_cantilever(solver):
    design = published_design("sine-ga")
    net = network([paper_rod((0, 0, 0), (LENGTH, 0, 0))], clamped=[(0, 0, 0)])
    kw = {"record_path": False} if solver == "explicit" else {}
    base = hmenv.simulate(paper_beam(), design, solver=solver, **kw)
    same = hmenv.simulate(net.structure, design, solver=solver, **kw)
    np.testing.assert_allclose(same.nodes, base.nodes, rtol=0, atol=1e-12 * LENGTH)
    # The same beam standing along +z (the upright network walls), M and B turned with it.
    q = robots.UPRIGHT
    up = network([paper_rod((0, 0, 0), (0, 0, LENGTH), width_axis=(0, 1, 0))], [(0, 0, 0)])
    turned = hmenv.simulate(
        up.structure, hmenv.Design(design.magnetization @ q.T, design.fields @ q.T),
        solver=solver, **kw,
    )  # fmt: skip
    assert turned.all_converged
    np.testing.assert_allclose(turned.nodes, base.nodes @ q.T, rtol=0, atol=1e-9 * LENGTH)


def test_network_joins_coincident_nodes_and_keeps_the_rod_order():
    rods = [
        paper_rod((0, 0, 0), (LENGTH, 0, 0), 4),
        paper_rod((LENGTH, 0, 0), (LENGTH, 0, 5e-3), 2),
    ]
    net = network(rods, clamped=[(0, 0, 0)])
    assert net.structure.n_nodes == 7 and net.structure.n_elements == 6
    assert net.rod_nodes[1][0] == net.rod_nodes[0][-1]  # the rigid joint
    np.testing.assert_array_equal(net.rod_elements[1], [4, 5])
    np.testing.assert_allclose(net.structure.frames[4][:, 0], [0, 0, 1])
    np.testing.assert_array_equal(net.structure.clamped, [0])


# --- stars of identical arms, the swimmer and the gripper ----------------------------------


def star(n_arms, hub_radius, design):
    """n_arms arms turned about the field axis z from a rigid hub held at its centre."""
    turns = [rotation_about((0, 0, 1), 2 * np.pi * k / n_arms) for k in range(n_arms)]
    rods = [
        paper_rod(hub_radius * q[:, 0], (hub_radius + LENGTH) * q[:, 0], width_axis=q[:, 1])
        for q in turns
    ]
    hub = 4 * SIDE  # the square section of the hub's spokes
    rods += [
        Rod((0, 0, 0), hub_radius * q[:, 0], 2, hub, hub, SHEAR_MODULUS, q[:, 1], rigidity=RIGID)
        for q in turns
    ]
    net = network(rods, clamped=[(0, 0, 0)])
    mag = np.zeros((net.structure.n_elements, 3))
    for q, elements in zip(turns, net.rod_elements, strict=False):
        mag[elements] = design.magnetization @ q.T
    return net, turns, hmenv.Design(mag, design.fields)


def test_a_star_from_a_rigid_hub_gives_each_arm_the_single_beam_shape_turned():
    rng = np.random.default_rng(3)
    mag = hybrid_magnetization(rng.choice([0, 38, 76, 114], 10), rng.uniform(0, 360, 10))
    single_design = hmenv.Design(mag, [[0, 0, 0.02], [0, 0, -0.015]])
    single = hmenv.simulate(paper_beam(), single_design)
    net, turns, design = star(3, 4e-3, single_design)
    res = hmenv.simulate(net.structure, design)
    assert res.all_converged and single.all_converged
    assert np.abs(single.nodes[..., 2]).max() > 0.2 * LENGTH  # large deflections
    for q, nodes in zip(turns, net.rod_nodes, strict=False):
        arm = (res.nodes[:, nodes] - net.structure.nodes[nodes[0]]) @ q
        assert np.abs(arm - single.nodes).max() < 1e-6 * LENGTH


@pytest.mark.parametrize("name", ["parabola-pso", "sine-ga"])
def test_the_swimmer_tentacles_take_the_single_beam_shape_to_1e_6_of_L(name):
    design = published_design(name)
    swimmer = robots.swimmer(design)
    single = hmenv.simulate(paper_beam(), design)
    res = hmenv.simulate(swimmer.structure, swimmer.design)
    assert res.all_converged and single.all_converged
    shapes = swimmer.arm_shapes(res.nodes)  # (2 steps, 4 tentacles, 21, 3)
    assert np.abs(shapes - single.nodes[:, None]).max() < 1e-6 * LENGTH
    # The left tentacles are the right ones mirrored across the body's y-z plane.
    right, left = res.nodes[:, swimmer.arm_nodes[1]], res.nodes[:, swimmer.arm_nodes[2]]
    np.testing.assert_allclose(left, right * [-1, 1, 1], rtol=0, atol=1e-6 * LENGTH)
    task = make(f"swimmer-{name.split('-')[0]}")
    errors = hmenv.relative_error(shapes, task.targets[:, None]).sum(axis=0)
    assert errors == pytest.approx(PUBLISHED_DESIGNS[name].independent_error, abs=2e-3)


def test_the_gripper_fingers_take_the_single_beam_shape():
    task = make("gripper-quarter")
    design = task.space.decode(np.random.default_rng(0).uniform(-1, 1, task.dimension))
    gripper = robots.gripper(design)
    assert len(gripper.arm_nodes) == 5
    roots = gripper.arm_roots
    np.testing.assert_allclose(np.linalg.norm(roots[:, 1:], axis=1), 12e-3)
    single = hmenv.simulate(task.structure, design)
    res = hmenv.simulate(gripper.structure, gripper.design)
    assert res.all_converged
    assert np.abs(gripper.arm_shapes(res.nodes) - single.nodes[:, None]).max() < 1e-6 * LENGTH


@pytest.mark.slow
def test_rigid_bodies_keep_the_explicit_time_step_limit_and_agree_with_static():
    design = published_design("parabola-pso")
    swimmer = robots.swimmer(design)
    assert critical_time_step(swimmer.structure, swimmer.design) == pytest.approx(
        critical_time_step(paper_beam(), design), rel=1e-12
    )
    explicit = hmenv.simulate(swimmer.structure, swimmer.design, solver="explicit")
    static = hmenv.simulate(swimmer.structure, swimmer.design)
    assert explicit.all_converged
    dist = np.linalg.norm(
        swimmer.arm_shapes(explicit.nodes) - swimmer.arm_shapes(static.nodes), axis=-1
    )
    assert dist.mean() < 1e-3 * LENGTH


# --- the L-frame against small-deflection frame theory -------------------------------------


def test_an_l_frame_under_small_couples_matches_linear_frame_theory():
    # Member 1 from the clamp O along +x (length a, bending stiffness EI1), rigid joint J,
    # member 2 from J along +z (length b, EI2), free tip T. Uniform couples c1, c2 (N m / m)
    # about +y on the members. A free end and couples only: no internal force anywhere, and
    # the bending moment (about +y) at a point is the couple applied beyond it: member 1 at x,
    # M1 = c1 (a - x) + c2 b; member 2 at height t above J, M2 = c2 (b - t).
    # Unit-load method, delta = int M m / EI ds, m the moment (r_T - r) x F . y of a unit load:
    # - unit couple at J (m = 1 on member 1): beta_J = (c1 a^2 / 2 + c2 a b) / EI1;
    # - unit couple at T (m = 1): beta_T = beta_J + c2 b^2 / (2 EI2);
    # - unit force +x at T (m = b on member 1, b - t on member 2):
    #   u_T = beta_J b + c2 b^3 / (3 EI2);
    # - unit force +z at T (m = -(a - x) on member 1, 0 on member 2):
    #   w_T = -(c1 a^3 / 3 + c2 b a^2 / 2) / EI1, which is also w_J (member 2 only turns).
    a, b = 14e-3, 9e-3
    h2 = 0.7e-3
    e_mod = young_modulus(SHEAR_MODULUS)
    ei1, ei2 = e_mod * SIDE**4 / 12, e_mod * SIDE * h2**3 / 12
    rods = [
        Rod((0, 0, 0), (a, 0, 0), 20, SIDE, SIDE, SHEAR_MODULUS),
        Rod((a, 0, 0), (a, 0, b), 20, SIDE, h2, SHEAR_MODULUS, (0, 1, 0)),
    ]
    net = network(rods, clamped=[(0, 0, 0)])
    field, m1, m2 = 1e-5, 40e3, -70e3  # T, A/m: M along z, B along x, couples A M B about +y
    mag = np.zeros((40, 3))
    mag[:20, 2], mag[20:, 2] = m1, m2
    c1, c2 = SIDE * SIDE * m1 * field, SIDE * h2 * m2 * field
    res = hmenv.simulate(net.structure, hmenv.Design(mag, [[field, 0, 0]]))
    assert res.all_converged
    beta_j = (c1 * a**2 / 2 + c2 * a * b) / ei1
    beta_t = beta_j + c2 * b**2 / (2 * ei2)
    w_j = -(c1 * a**3 / 3 + c2 * b * a**2 / 2) / ei1
    u_t = beta_j * b + c2 * b**3 / (3 * ei2)
    joint, tip = net.rod_nodes[0][-1], net.rod_nodes[1][-1]
    disp = res.nodes[0] - net.structure.nodes
    assert abs(beta_j * b) > abs(u_t - beta_j * b) > 0.1 * abs(u_t)  # both members bend
    assert disp[tip, 0] == pytest.approx(u_t, rel=3e-3)
    assert disp[tip, 2] == pytest.approx(w_j, rel=3e-3)
    assert disp[joint, 2] == pytest.approx(w_j, rel=3e-3)
    assert abs(disp[joint, 0]) < 1e-2 * abs(w_j)  # second order
    beta = [np.arctan2(r[0, 2], r[0, 0]) for r in res.rotations[0, [joint, tip]]]
    assert beta == pytest.approx([beta_j, beta_t], rel=3e-3)


# --- a whole network turned, batches --------------------------------------------------------


def test_frame_invariance_of_a_whole_network():
    swimmer = robots.swimmer(published_design("sine-pso"))
    q = exp_map([0.4, -0.9, 1.3])
    base = hmenv.simulate(swimmer.structure, swimmer.design)
    moved = swimmer.structure.moved(q)
    turned = hmenv.simulate(
        moved, hmenv.Design(swimmer.design.magnetization @ q.T, swimmer.design.fields @ q.T)
    )
    assert base.all_converged and turned.all_converged
    np.testing.assert_allclose(turned.nodes, base.nodes @ q.T, rtol=0, atol=1e-9 * LENGTH)
    np.testing.assert_allclose(
        turned.rotations, np.einsum("ij,snjk,lk->snil", q, base.rotations, q), rtol=0, atol=1e-8
    )


@pytest.mark.parametrize("solver", ["static", pytest.param("explicit", marks=pytest.mark.slow)])
def test_simulate_batch_on_a_network_matches_single_solves(solver):
    beam10 = make("network-1", n_elements=10).structure
    net = robots.chiral_network(network_designs(10), beam=beam10, cells=(1, 1))
    other = hmenv.Design(-net.design.magnetization, net.design.fields)
    designs = [net.design, other]
    kw = {"options": hmenv.physics.ExplicitOptions(duration=1.0)} if solver == "explicit" else {}
    batch = hmenv.simulate_batch(net.structure, designs, solver=solver, **kw)
    for k, d in enumerate(designs):
        one = hmenv.simulate(net.structure, d, solver=solver, record_path=False, **kw)
        np.testing.assert_allclose(batch.nodes[k], one.nodes, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(batch.converged[k], one.converged)


@pytest.mark.parametrize(
    "build, keyword, task",
    [
        (lambda d, **kw: robots.swimmer(d, **kw), "tentacle", "swimmer-parabola"),
        (lambda d, **kw: robots.gripper(d, **kw), "finger", "gripper-sine"),
        (lambda d, **kw: robots.chiral_network([d] * 4, **kw), "beam", "network-1"),
    ],
)
def test_each_robot_by_default_carries_the_beam_of_its_task(build, keyword, task):
    beam = make(task).structure
    design = hmenv.Design(np.zeros((beam.n_elements, 3)), [(0.0, 0.0, 0.01)])
    default, given = build(design).structure, build(design, **{keyword: beam}).structure
    for field in dataclasses.fields(given):
        np.testing.assert_array_equal(
            getattr(default, field.name), getattr(given, field.name), err_msg=field.name
        )


# --- the chiral network ---------------------------------------------------------------------


def test_the_chiral_network_layout():
    net = robots.chiral_network(network_designs())
    st = net.structure
    assert st.n_elements == 12 * 20 and len(net.arm_nodes) == 12
    # Horizontal walls from even nodes (i + j even) are type 1, from odd ones type 2; vertical
    # walls from even nodes type 4, from odd ones type 3 (checkerboard of node turns).
    for root, q, kind in zip(net.arm_roots, net.arm_rotations, net.arm_kinds, strict=True):
        i, _, j = np.round(root / LENGTH).astype(int)
        even = (i + j) % 2 == 0
        upright = q[2, 0] > 0.5
        assert kind == ((3 if even else 2) if upright else (0 if even else 1))
    assert np.all(st.nodes[:, 1] == 0) and hmenv.physics.static.is_planar(st, [net.design])
    np.testing.assert_allclose(
        st.nodes[st.clamped], [[0, 0, 0], [LENGTH, 0, 0], [2 * LENGTH, 0, 0]]
    )
    corner = robots.chiral_network(network_designs(), clamp="corner")
    np.testing.assert_array_equal(corner.structure.clamped, [0])


def test_the_network_walls_need_a_shorter_explicit_time_step():
    net = robots.chiral_network(network_designs(), fields=[[0, 0, 0.05]])
    assert critical_time_step(net.structure, net.design) < 1e-5
    with pytest.raises(ValueError, match="time_step: .* above the stability limit"):
        hmenv.simulate(
            net.structure, net.design, solver="explicit",
            options=hmenv.physics.ExplicitOptions(time_step=1e-5),
        )  # fmt: skip


def _explicit_against_static(net, time_step):
    static = hmenv.simulate(net.structure, net.design)
    explicit = hmenv.simulate(
        net.structure, net.design, solver="explicit", record_path=False,
        options=hmenv.physics.ExplicitOptions(time_step=time_step),
    )  # fmt: skip
    assert static.all_converged and explicit.all_converged
    moved = np.linalg.norm(static.nodes - net.structure.nodes, axis=-1).max()
    assert moved > 0.3 * LENGTH  # a large deformation
    return np.linalg.norm(explicit.nodes - static.nodes, axis=-1).mean() / LENGTH


@pytest.mark.slow
def test_explicit_and_static_agree_on_a_coarse_chiral_cell_at_50_mt():
    beam10 = make("network-1", n_elements=10).structure
    net = robots.chiral_network(
        network_designs(10), fields=[[0, 0, 0.05]], beam=beam10, cells=(1, 1)
    )
    assert _explicit_against_static(net, 1e-5) < 3e-3  # measured 1.6e-3


@pytest.mark.slow
def test_explicit_and_static_agree_on_the_chiral_network_at_50_mt():
    net = robots.chiral_network(network_designs(), fields=[[0, 0, 0.05]])
    assert _explicit_against_static(net, 4e-6) < 2e-3  # measured 0.8e-3


# --- arguments ------------------------------------------------------------------------------


def test_bad_arguments_raise_naming_them():
    rod = paper_rod((0, 0, 0), (LENGTH, 0, 0))
    with pytest.raises(ValueError, match="rods"):
        network([])
    with pytest.raises(ValueError, match="clamped"):
        network([rod], clamped=[(1.0, 0, 0)])
    with pytest.raises(ValueError, match="clamped"):
        network([rod], clamped=[(0, 0)])
    with pytest.raises(ValueError, match="width_axis"):
        network([paper_rod((0, 0, 0), (0, LENGTH, 0), width_axis=(0, 1, 0))])
    with pytest.raises(ValueError, match="n_elements"):
        network([paper_rod((0, 0, 0), (LENGTH, 0, 0), 0)])
    with pytest.raises(ValueError, match="rigidity"):
        network([paper_rod((0, 0, 0), (LENGTH, 0, 0), rigidity=0.0)])
    with pytest.raises(ValueError, match="rotation"):
        paper_beam().moved(2 * np.eye(3))
    design = published_design("parabola-pso")
    with pytest.raises(ValueError, match="tentacle_design"):
        robots.swimmer("not a design")
    with pytest.raises(ValueError, match="body_length"):
        robots.swimmer(design, body_length=-1.0)
    with pytest.raises(ValueError, match="n_fingers"):
        robots.gripper(design, finger=paper_beam(), n_fingers=1)
    with pytest.raises(ValueError, match="ring_elements"):
        robots.gripper(design, finger=paper_beam(), ring_elements=3)
    with pytest.raises(ValueError, match="beam_designs"):
        robots.chiral_network([design] * 3)
    with pytest.raises(ValueError, match="cells"):
        robots.chiral_network(network_designs(), cells=(0, 2))
    with pytest.raises(ValueError, match="clamp"):
        robots.chiral_network(network_designs(), clamp="top")


# --- the experiment -------------------------------------------------------------------------


@pytest.mark.slow
def test_the_robot_experiment_runs_and_resumes(tmp_path):
    from experiments import robots as experiment

    out, figures = tmp_path / "out", tmp_path / "figures"
    settings = experiment.settings_from_args(
        ["--quick", "--tasks", "swimmer-robot-sine", "--out", str(out), "--figures", str(figures)]
    )
    summary = experiment.run(settings)
    assert sorted(summary) == ["swimmer-robot-sine"]
    result = summary["swimmer-robot-sine"]
    # The tentacles hang from a rigid body: the whole robot reproduces its lone beam's error,
    # and the whole-structure design is at least as good as the lone one (kept if none beats it).
    assert abs(result["lone_design_error"] - result["lone_beam_errors"][0]) < 1e-6
    assert result["whole_design_error"] <= result["lone_design_error"] + 1e-12
    png = figures / "robot-swimmer-robot-sine.png"
    assert png.stat().st_size > 0
    assert (out / "swimmer-robot-sine.rrd").stat().st_size > 0
    assert json.loads((out / "settings.json").read_text())["tasks"] == ["swimmer-robot-sine"]
    stamp = png.stat().st_mtime_ns
    assert experiment.run(settings) == summary  # finished tasks and runs are skipped
    assert png.stat().st_mtime_ns == stamp


# --- pin joints --------------------------------------------------------------------------------


def simply_supported(n_elements):
    """The paper's beam along +x on pins at both ends (held in place, free to turn)."""
    return dataclasses.replace(paper_beam(n_elements), clamped=[], pinned=[0, n_elements])


def antisymmetric_design(n_elements, m0, b):
    """M = +m0 x on the first half, -m0 x on the second; B = b z (T)."""
    mag = np.zeros((n_elements, 3))
    mag[:, 0] = np.where(np.arange(n_elements) < n_elements // 2, m0, -m0)
    return hmenv.Design(mag, [[0.0, 0.0, b]])


@pytest.mark.parametrize("solver", ["static", "explicit"])
def test_a_beam_on_two_pins_matches_small_deflection_theory(solver):
    """Distributed couple mu = -A m0 b (first half), +A m0 b (second half), pins at both ends.
    Minimising EI/2 int theta'^2 - int mu theta with int theta = 0 (both ends stay at z = 0) and
    free end rotations gives theta'' = -mu / EI, theta'(0) = theta'(L) = 0, hence
    theta = mu L^2 / (8 EI) - mu x^2 / (2 EI) for x <= L/2; z' = -theta (rotations about +y):
    end rotations +-mu L^2 / (8 EI), z(L/4) = -11 mu L^3 / (384 EI), z(L/2) = -mu L^3 / (24 EI).
    """
    n = 40 if solver == "static" else 20
    ei = young_modulus(SHEAR_MODULUS) * SIDE**4 / 12.0
    m0, b = 50e3, 5e-5  # small: the pins' membrane tension (second order) stays below 1e-3
    mu = -SIDE * SIDE * m0 * b
    res = hmenv.simulate(simply_supported(n), antisymmetric_design(n, m0, b), solver=solver)
    assert res.converged.all()
    x = res.nodes[0]
    rot = res.rotations[0]
    end_rotations = np.arctan2(rot[[0, n], 0, 2], rot[[0, n], 0, 0])  # about +y
    expected = mu * LENGTH**2 / (8 * ei)
    assert 1e-3 < abs(expected) < 1e-2  # a real deflection, still small
    np.testing.assert_allclose(end_rotations, [expected, -expected], rtol=0.01)
    np.testing.assert_allclose(x[n // 4, 2], -11 * mu * LENGTH**3 / (384 * ei), rtol=0.01)
    np.testing.assert_allclose(x[n // 2, 2], -mu * LENGTH**3 / (24 * ei), rtol=0.01)
    np.testing.assert_allclose(x[[0, n]], simply_supported(n).nodes[[0, n]], atol=1e-15)


def test_pins_are_checked_and_join_a_network():
    with pytest.raises(ValueError, match="pinned"):
        dataclasses.replace(paper_beam(4), pinned=[7])
    net = network([paper_rod((0, 0, 0), (LENGTH, 0, 0), 4)], pinned=[(LENGTH, 0, 0)])
    assert net.structure.pinned.tolist() == [4]
    with pytest.raises(ValueError, match="pinned: no node"):
        network([paper_rod((0, 0, 0), (LENGTH, 0, 0), 4)], pinned=[(1.0, 0, 0)])
