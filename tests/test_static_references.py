"""The static solver against references it did not produce (docs/model.md,
"Reference solutions")."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import LENGTH, SIDE, hybrid_magnetization, paper_beam, semicircle
from reference import elastica_tip, planar_shape
from scipy.special import ellipk

import hmenv
from hmenv.materials import young_modulus
from hmenv.physics.rotations import exp_map
from hmenv.physics.static import tangent_stiffness
from hmenv.structure import Structure, saint_venant_torsion_constant

AREA = SIDE * SIDE
EI = young_modulus(303e3) * SIDE**4 / 12.0
M_AXIAL = 100e3


def field_for(q):
    """|B| (T) that gives the load parameter q = A M B L^2 / (E I) for M = M_AXIAL."""
    return q * EI / (AREA * M_AXIAL * LENGTH**2)


def axial_design(q, phi_deg, n_elements=20):
    phi = np.radians(phi_deg)
    b = field_for(q)
    mag = np.tile([M_AXIAL, 0.0, 0.0], (n_elements, 1))
    return hmenv.Design(mag, [[b * np.cos(phi), 0.0, b * np.sin(phi)]])


def tip_angle(result, step=-1):
    d1 = result.rotations[step, -1] @ np.array([1.0, 0.0, 0.0])
    return np.arctan2(d1[2], d1[0])


# docs/model.md, "Reference solutions", phi = 90 degrees: q, tip angle (deg), x_L / L, z_L / L.
ELASTICA = [(1, 26.434, 0.94357, 0.30172), (2, 44.791, 0.83936, 0.49346),
            (5, 69.636, 0.61237, 0.71379)]  # fmt: skip


@pytest.mark.parametrize(("q", "angle", "x_tip", "z_tip"), ELASTICA)
def test_elastica_tip_within_0p2_percent_of_length(q, angle, x_tip, z_tip):
    res = hmenv.simulate(paper_beam(), axial_design(q, 90.0))
    assert res.all_converged and res.stable.all() and not res.jumped.any()
    tip = res.nodes[0, -1] / LENGTH
    assert np.hypot(tip[0] - x_tip, tip[2] - z_tip) < 2e-3
    assert np.degrees(tip_angle(res)) == pytest.approx(angle, abs=0.2)


def test_elastica_closed_form_reproduces_the_tabulated_values():
    # Guards the reference itself: the quadrature of the first integral against the
    # tabulated values of docs/model.md.
    for q, angle, x_tip, z_tip in ELASTICA:
        theta, x, z = elastica_tip(q, np.pi / 2)
        assert np.degrees(theta) == pytest.approx(angle, abs=2e-3)
        assert (x, z) == pytest.approx((x_tip, z_tip), abs=2e-5)


def test_elastica_error_falls_with_the_element_count():
    q, phi = 5.0, 60.0
    _, x_ref, z_ref = elastica_tip(q, np.radians(phi))
    errors = []
    for n in (5, 10, 20, 40):
        tip = hmenv.simulate(paper_beam(n), axial_design(q, phi, n)).nodes[0, -1] / LENGTH
        errors.append(np.hypot(tip[0] - x_ref, tip[2] - z_ref))
    assert all(b < a / 3.0 for a, b in zip(errors, errors[1:], strict=False))  # ~ second order
    assert errors[2] < 2e-3


def test_small_deflection_under_a_uniform_couple():
    q = 1e-3
    res = hmenv.simulate(paper_beam(), axial_design(q, 90.0))
    c = AREA * M_AXIAL * field_for(q)  # N m / m
    assert res.nodes[0, -1, 2] == pytest.approx(c * LENGTH**3 / (3 * EI), rel=2e-3)
    assert tip_angle(res) == pytest.approx(c * LENGTH**2 / (2 * EI), rel=2e-3)


def test_small_deflection_with_opposite_halves():
    q = 1e-3
    design = axial_design(q, 90.0)
    mag = design.magnetization.copy()
    mag[10:] *= -1.0
    res = hmenv.simulate(paper_beam(), hmenv.Design(mag, design.fields))
    c = AREA * M_AXIAL * field_for(q)
    assert res.nodes[0, -1, 2] == pytest.approx(-c * LENGTH**3 / (8 * EI), rel=2e-3)


def test_small_twist_uses_the_saint_venant_torsion_constant():
    # M across the width and B across the thickness twist the beam about its axis:
    # tip twist c L^2 / (2 G J), c = A M B.
    b = 1e-4
    mag = np.tile([0.0, M_AXIAL, 0.0], (20, 1))
    res = hmenv.simulate(paper_beam(), hmenv.Design(mag, [[0.0, 0.0, b]]))
    twist = hmenv.physics.rotations.log_map(res.rotations[0, -1])[0]
    gj = 303e3 * saint_venant_torsion_constant(SIDE, SIDE)
    assert saint_venant_torsion_constant(1.0, 1.0) == pytest.approx(0.1408, abs=1e-4)
    assert twist == pytest.approx(AREA * M_AXIAL * b * LENGTH**2 / (2 * gj), rel=2e-3)


def test_antiparallel_field_buckles_at_pi_squared_over_four():
    beam = paper_beam()
    straight = beam.nodes.copy()
    frames = np.repeat(np.eye(3)[None], beam.n_nodes, axis=0)

    def lowest_eigenvalue(q):
        design = axial_design(q, 180.0)
        _, k, _ = tangent_stiffness(beam, design, straight, frames, design.fields[0], planar=True)
        return np.linalg.eigvalsh(k.toarray())[0]

    qs = np.linspace(2.0, 3.0, 41)
    values = np.array([lowest_eigenvalue(q) for q in qs])
    i = np.nonzero(values < 0)[0][0]
    q_cr = np.interp(0.0, [values[i], values[i - 1]], [qs[i], qs[i - 1]])
    assert q_cr == pytest.approx(np.pi**2 / 4, rel=0.02)


def test_past_buckling_the_solver_finds_the_buckled_elastica():
    # For phi = 180 the elastica gives sqrt(q) = K(sin^2(theta_L / 2)).
    q = 4.0
    res = hmenv.simulate(paper_beam(40), axial_design(q, 180.0, 40))
    assert res.all_converged and res.stable[0]
    # The straight beam of square section buckles in and out of the plane at once, at
    # q = pi^2 / 4: the certificate stops the planar ramp there, and the 3-D solve leaves the
    # straight state along its buckling mode and follows the buckled branch, which grows from
    # it continuously (a supercritical pitchfork: no snap, so no jump).
    assert res.exit_load[0] * q == pytest.approx(np.pi**2 / 4, rel=0.02)
    assert not res.jumped[0]
    theta = abs(tip_angle(res))
    assert np.sqrt(q) == pytest.approx(ellipk(np.sin(theta / 2) ** 2), rel=5e-3)
    below = hmenv.simulate(paper_beam(), axial_design(0.9 * np.pi**2 / 4, 180.0))
    assert not below.jumped[0] and abs(below.nodes[0, -1, 2]) < 1e-9


def test_reversal_snaps_through_a_limit_point_onto_the_other_branch():
    # Zhao et al.'s reversal: the field is turned to 5 degrees past antiparallel to M.
    # Step 1 (phi = 175 deg, q = 2) bends the beam up; step 2 sweeps the field to phi = 185 deg
    # while raising q to 12, and the beam follows the upper branch of the elastica; step 3
    # lowers q back to 2 at 185 deg. The upper branch folds at q = 3.05 (theta_L = 47.5 deg):
    # load control must jump, to the one stable state left, the lower branch (the mirror image
    # of the phi = 175 deg elastica).
    def at(q, deg):
        return field_for(q) * np.array([np.cos(np.radians(deg)), 0.0, np.sin(np.radians(deg))])

    mag = np.tile([M_AXIAL, 0.0, 0.0], (40, 1))
    fields = [at(2.0, 175.0), at(12.0, 185.0), at(2.0, 185.0)]
    # The planar elastica is the reference: a square section leaves the plane in 3-D (the
    # certificate says so, checked in test_stability.py), so the plane is imposed here.
    res = hmenv.simulate(paper_beam(40), hmenv.Design(mag, fields), symmetry="planar")
    assert res.all_converged
    assert list(res.jumped) == [False, False, True]
    lower = elastica_tip(2.0, np.radians(175.0))
    upper = elastica_tip(12.0, np.radians(185.0))
    angles = [tip_angle(res, k) for k in range(3)]
    assert angles == pytest.approx([lower[0], upper[0], -lower[0]], abs=np.radians(0.3))
    tips = res.nodes[:, -1][:, [0, 2]] / LENGTH
    expected = [lower[1:], upper[1:], (lower[1], -lower[2])]
    assert np.abs(tips - np.array(expected)).max() < 3e-3


def _rotated(structure, q):
    return Structure(
        nodes=structure.nodes @ q.T, elements=structure.elements,
        frames=np.einsum("ij,ejk->eik", q, structure.frames), width=structure.width,
        thickness=structure.thickness, shear_modulus=structure.shear_modulus,
        poisson_ratio=structure.poisson_ratio, clamped=structure.clamped,
    )  # fmt: skip


@pytest.mark.parametrize("case", ["twist-3d", "planar"])
def test_frame_invariance(case):
    rng = np.random.default_rng(7)
    beam = paper_beam()
    if case == "twist-3d":
        mag = np.repeat(rng.normal(size=(10, 3)) * 60e3, 2, axis=0)
        fields = np.array([[4e-3, -3e-3, 6e-3], [-2e-3, 5e-3, 3e-3]])
    else:
        mag, fields = axial_design(2.0, 90.0).magnetization, axial_design(2.0, 90.0).fields
    q = exp_map(rng.normal(size=3))
    base = hmenv.simulate(beam, hmenv.Design(mag, fields))
    turned = hmenv.simulate(_rotated(beam, q), hmenv.Design(mag @ q.T, fields @ q.T))
    assert base.all_converged and turned.all_converged
    if case == "twist-3d":
        assert np.abs(base.nodes[..., 1]).max() > 0.05 * LENGTH  # out of plane
        twist = [hmenv.physics.rotations.log_map(r)[0] for r in base.rotations[:, -1]]
        assert np.abs(twist).max() > 0.05  # and twisted
    np.testing.assert_allclose(turned.nodes, base.nodes @ q.T, rtol=0, atol=1e-9 * LENGTH)
    np.testing.assert_allclose(
        turned.rotations, np.einsum("ij,snjk,lk->snil", q, base.rotations, q), rtol=0, atol=1e-8
    )


def test_planar_reduction_equals_the_full_3d_solve_on_a_stable_planar_case():
    design = axial_design(3.0, 120.0)
    planar = hmenv.simulate(paper_beam(), design)
    full = hmenv.simulate(paper_beam(), design, symmetry="none")
    assert full.stable.all()
    np.testing.assert_allclose(full.nodes, planar.nodes, rtol=0, atol=1e-10 * LENGTH)


@pytest.mark.slow
def test_mesh_converges_to_the_exact_rod_ode_on_the_table3_pso_design():
    mag = [114, 76, 114, 76, 114, 114, 76, 114, 114, 114]
    angle = [148.5, 225.5, 0.5, 224.0, 331.9, 215.4, 282.0, 225.3, 135.0, 100.0]
    s = np.linspace(0.0, LENGTH, 21)
    ref = planar_shape(LENGTH, EI, AREA, np.array(mag) * 1e3, np.radians(angle), (0.03, 0.0), s)
    errors = []
    for k in (1, 2, 4):
        m = hybrid_magnetization(mag, angle, 20 * k)
        # The planar ODE is the reference; in 3-D this design leaves the plane.
        res = hmenv.simulate(paper_beam(20 * k), hmenv.Design(m, [[0.03, 0, 0]]), symmetry="planar")
        errors.append(np.abs(res.nodes[0, ::k][:, [0, 2]] - ref).max() / LENGTH)
    assert errors[0] < 2e-3
    assert errors[1] < errors[0] / 3.5 and errors[2] < errors[1] / 3.5
    ref_nodes = np.zeros((21, 3))
    ref_nodes[:, [0, 2]] = ref
    assert hmenv.relative_error(ref_nodes, semicircle()) == pytest.approx(0.0037, abs=2e-4)
