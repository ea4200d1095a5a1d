"""A planar chain solved in its rotations alone, against the full planar model it reduces."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import hybrid_magnetization, paper_beam
from test_static_references import axial_design

import hmenv
from hmenv.physics import newton
from hmenv.physics.kernels import (
    Rod,
    assemble,
    assemble_out_of_plane,
    element_workspace,
    kirchhoff_positions,
    rotate_about_y,
)
from hmenv.physics.prepare import prepared_model
from hmenv.physics.static import (
    DEFAULT_OPTIONS,
    _chain_model,
    _loads,
    _reference_state,
    solve_one,
)


def _dense(band):
    n = band.shape[0]
    out = np.zeros((n, n))
    for i in range(n):
        for k in range(band.shape[1]):
            if i - k >= 0:
                out[i, i - k] = out[i - k, i] = band[i, k]
    return out


def _assembled(model, x, r, props, mag, field):
    rod = Rod(model.conn, model.frames, props, mag, model.dof, True, model.chain)
    grad = np.empty(model.n)
    band = np.empty((model.n, model.bw + 1))
    energy = assemble(x, r, rod, field, 2, grad, band, element_workspace())
    return energy, grad, _dense(band)


def _random_chain_state(seed):
    """An 8-element paper beam, its full and chain models, a random hybrid magnetization and
    random rotations about y with the nodes where kirchhoff_positions puts them."""
    rng = np.random.default_rng(seed)
    beam = paper_beam(8)
    full, props = prepared_model(beam, True)
    mag = hybrid_magnetization(rng.uniform(0, 114, 8), rng.uniform(0, 360, 8), 8)
    r = np.tile(np.eye(3), (beam.n_nodes, 1, 1))
    for node in range(1, beam.n_nodes):
        rotate_about_y(r, node, rng.uniform(-1.5, 1.5))
    x = kirchhoff_positions(beam.nodes.copy(), r, beam.elements, beam.frames, props)
    return beam, full, _chain_model(beam), props, mag, x, r


def _schur(k, keep, eliminate):
    """The Schur complement of the dense ``k`` on the indices ``keep``."""
    return k[np.ix_(keep, keep)] - k[np.ix_(keep, eliminate)] @ np.linalg.solve(
        k[np.ix_(eliminate, eliminate)], k[np.ix_(eliminate, keep)]
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_chain_energy_gradient_and_tangent_are_the_full_models_with_positions_eliminated(seed):
    # At any rotations, the full planar model with the nodes where kirchhoff_positions puts
    # them has no strain: no energy beyond bending and magnetic, no force on any node, the
    # chain's moments, and its tangent's Schur complement on the rotations is the chain's.
    beam, full, chain, props, mag, x, r = _random_chain_state(seed)
    field = np.array([0.02, 0.0, -0.01])
    e_full, g_full, k_full = _assembled(full, x, r, props, mag, field)
    e_chain, g_chain, k_chain = _assembled(chain, x, r, props, mag, field)
    rot = [full.dof[node, 4] for node in range(1, beam.n_nodes)]
    pos = [full.dof[node, c] for node in range(1, beam.n_nodes) for c in (0, 2)]
    order = [chain.dof[node, 4] for node in range(1, beam.n_nodes)]
    scale = np.abs(g_chain).max()
    assert e_chain == pytest.approx(e_full, rel=1e-12)
    assert np.abs(g_full[pos]).max() < 1e-9 * scale / beam.element_lengths().min()
    np.testing.assert_allclose(g_full[rot], g_chain[order], rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(
        _schur(k_full, rot, pos), k_chain[np.ix_(order, order)], rtol=0, atol=1e-7 * scale
    )


@pytest.mark.parametrize("seed", [0, 1])
def test_chain_certificate_is_the_out_of_plane_block_with_the_y_translations_eliminated(seed):
    beam, full, chain, props, mag, x, r = _random_chain_state(seed)
    field = np.array([-0.02, 0.0, 0.01])
    blocks = []
    for model in (full, chain):
        band = np.empty((model.n_out, model.bw_out + 1))
        rod = Rod(model.conn, model.frames, props, mag, model.dof_out, False, model.chain)
        scratch = np.empty((6, 6)), np.zeros(6), np.zeros(model.n_out)
        assemble_out_of_plane(x, r, rod, field, band, *scratch)
        blocks.append(_dense(band))
    k, reduced = blocks
    ys = [full.dof_out[node, 1] for node in range(1, beam.n_nodes)]
    rot = [full.dof_out[node, c] for node in range(1, beam.n_nodes) for c in (3, 5)]
    order = [chain.dof_out[node, c] for node in range(1, beam.n_nodes) for c in (3, 5)]
    scale = np.abs(reduced).max()
    np.testing.assert_allclose(
        _schur(k, rot, ys), reduced[np.ix_(order, order)], rtol=0, atol=1e-8 * scale
    )


def _solve(model, full, beam, design, certify):
    props = prepared_model(beam, True).properties
    loads = _loads(props, design, *_reference_state(beam))
    model3 = prepared_model(beam, False).model  # where it left the plane
    out, _, _ = solve_one(model, full, model3, loads, DEFAULT_OPTIONS.as_kernel(), certify)
    return out


@pytest.mark.parametrize("certify", [newton.CERTIFY, newton.CERTIFY_AND_STOP])
def test_chain_and_full_solves_reach_the_same_equilibria(certify):
    rng = np.random.default_rng(7)
    beam = paper_beam()
    full = prepared_model(beam, True).model
    chain = _chain_model(beam)
    length = beam.element_lengths().sum()
    fewer = 0
    for _ in range(12):
        mag = hybrid_magnetization(rng.choice([0, 38, 76, 114], 10), rng.uniform(0, 360, 10), 20)
        fields = rng.uniform(-0.03, 0.03, (2, 3)) * [1, 0, 1]
        design = hmenv.Design(mag, fields)
        a = _solve(chain, full, beam, design, certify)
        b = _solve(full, full, beam, design, certify)
        np.testing.assert_array_equal(a.status, b.status)
        assert np.abs(a.x - b.x).max() < 1e-10 * length
        assert np.abs(a.r - b.r).max() < 1e-9
        # Where the plane is lost is located to the tolerance, by different increments.
        tolerance = DEFAULT_OPTIONS.exit_load_tolerance
        np.testing.assert_allclose(a.exit_load, b.exit_load, rtol=0, atol=tolerance)
        fewer += a.iterations.sum() < b.iterations.sum()
    assert fewer >= 6  # the chain's Newton iterations are not the full model's: it ran


def test_a_jump_is_left_to_the_full_model():
    # Past the buckling load of an antiparallel field the straight beam jumps to the buckled
    # elastica; which of the two mirror images it lands on is the full model's descent's.
    beam = paper_beam(40)
    design = axial_design(4.0, 180.0, 40)
    full = prepared_model(beam, True).model
    a = _solve(_chain_model(beam), full, beam, design, newton.CERTIFY)
    b = _solve(full, full, beam, design, newton.CERTIFY)
    assert a.jumped[0]
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.iterations, b.iterations)


def test_only_a_planar_chain_clamped_at_its_first_node_is_one():
    beam = paper_beam()
    assert _chain_model(beam).chain
    assert beam.n_nodes - 1 == _chain_model(beam).n
    both_ends = hmenv.Structure(
        beam.nodes, beam.elements, beam.frames, beam.width, beam.thickness, beam.shear_modulus,
        beam.poisson_ratio, clamped=[0, beam.n_nodes - 1],
    )  # fmt: skip
    assert _chain_model(both_ends) is None
