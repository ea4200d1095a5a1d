"""The kernels against finite differences, closed-form SO(3) identities and dense linear algebra."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from numba import njit
from numba.core.runtime import _nrt_python, rtsys

import hmenv
from hmenv.physics.arrays import borrowed
from hmenv.physics.banded import (
    cholesky_inplace,
    cholesky_shifted_into,
    cholesky_solve2_inplace,
    cholesky_solve_inplace,
    full_profile,
)
from hmenv.physics.kernels import (
    HESSIAN,
    Rod,
    assemble,
    element_out_of_plane_hessian,
    element_terms,
    element_terms_planar,
    element_workspace,
    magnetic_correction,
    magnetic_gradient,
)
from hmenv.physics.prepare import DofMap, prepared_model
from hmenv.physics.rotations import exp_map, jr_inv_into, log_map
from hmenv.physics.workqueue import next_index

L0 = 1e-3
# l0, EA, GJ, EI2, EI3, shear penalty, area: magnetic and elastic terms of similar size.
PROPS = np.array([L0, 2e-3, 3e-10, 5e-10, 7e-10, 2e-3, 1e-6])


def _random_state(rng, spread):
    ra = exp_map(rng.normal(size=3))
    rb = exp_map(rng.normal(size=3) * spread) @ ra
    xa = rng.normal(size=3) * 1e-4
    xb = xa + ra @ np.array([L0 * 1.01, 2e-6, -3e-6])
    mag = rng.normal(size=3) * 1e5
    field = rng.normal(size=3) * 0.02
    return xa, xb, ra, rb, mag, field


def _element(state, mode, frame=None):
    xa, xb, ra, rb, mag, field = state
    frame = np.eye(3) if frame is None else frame
    ge, he, s3, v3, g12, sm, vm = element_workspace()
    e = element_terms(xa, xb, ra, rb, frame, PROPS, mag, field, mode, ge, he, s3, v3, g12, sm, vm)
    return e, ge.copy(), he.copy()


def _perturbed(state, z):
    xa, xb, ra, rb, mag, field = state
    return xa + z[0:3], xb + z[6:9], exp_map(z[3:6]) @ ra, exp_map(z[9:12]) @ rb, mag, field


@pytest.mark.parametrize("spread", [1e-7, 0.05, 0.6])
@pytest.mark.parametrize("seed", [0, pytest.param(1, marks=pytest.mark.slow)])
def test_element_gradient_and_hessian_match_finite_differences(seed, spread):
    rng = np.random.default_rng(seed)
    state = _random_state(rng, spread)
    _, g, h = _element(state, 2)
    scale = np.array([L0] * 3 + [1.0] * 3 + [L0] * 3 + [1.0] * 3)
    step = 1e-4 * scale

    def energy(z):
        return _element(_perturbed(state, z), 0)[0]

    g_fd = np.empty(12)
    h_fd = np.empty((12, 12))
    for i in range(12):
        zi = np.zeros(12)
        zi[i] = step[i] * 1e-2
        g_fd[i] = (energy(zi) - energy(-zi)) / (2 * zi[i])
        zi[i] = step[i]
        for j in range(12):
            zj = np.zeros(12)
            zj[j] = step[j]
            h_fd[i, j] = (
                energy(zi + zj) - energy(zi - zj) - energy(-zi + zj) + energy(-zi - zj)
            ) / (4 * step[i] * step[j])
    gs, gfs = g * scale, g_fd * scale
    hs, hfs = h * np.outer(scale, scale), h_fd * np.outer(scale, scale)
    assert np.abs(gs - gfs).max() < 1e-6 * np.abs(gs).max()
    assert np.abs(hs - hfs).max() < 1e-5 * np.abs(hs).max()
    assert np.allclose(h, h.T, rtol=0, atol=1e-12 * np.abs(h).max())


@pytest.mark.slow
def test_magnetic_correction_integrates_a_uniformly_curved_element_to_fourth_order():
    # Element with a constant rotation rate: R(t) = exp(t k) R_A. The trapezoid rule's error
    # is O(|k|^2); with the end correction it is O(|k|^4).
    rng = np.random.default_rng(2)
    mag, field, ra = rng.normal(size=3), rng.normal(size=3), exp_map(rng.normal(size=3))
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    errors = {}
    for angle in (0.2, 0.1):
        rb = exp_map(angle * axis) @ ra
        t = np.linspace(0.0, 1.0, 20001)
        exact = -np.trapezoid([(exp_map(ti * angle * axis) @ ra @ mag) @ field for ti in t], t)
        trapezoid = -0.5 * (ra @ mag + rb @ mag) @ field
        ge, he = np.zeros(12), np.zeros((12, 12))
        corr = magnetic_correction(ra, rb, mag, field, 0.5, 0, ge, he, *element_workspace()[5:])
        errors[angle] = (abs(trapezoid - exact), abs(trapezoid + corr - exact))
    assert errors[0.2][1] < 0.05 * errors[0.2][0]
    assert errors[0.1][1] < 0.02 * errors[0.1][0]
    assert errors[0.2][1] / errors[0.1][1] == pytest.approx(16, rel=0.2)  # fourth order


@pytest.mark.parametrize("frame_angle", [0.0, 0.7, -2.0])
def test_planar_kernel_is_the_3d_kernel_restricted_to_the_plane(frame_angle):
    rng = np.random.default_rng(3)
    frame = exp_map([0.0, frame_angle, 0.0])  # d2 stays along y
    ra, rb = exp_map([0, rng.normal(), 0]), exp_map([0, rng.normal(), 0])
    xa = np.array([1e-4, 0.0, -2e-4])
    xb = xa + ra @ frame[:, 0] * L0 * 1.01 + ra @ frame[:, 2] * 1e-5
    mag = np.array([rng.normal(), 0.0, rng.normal()]) * 1e5
    field = np.array([rng.normal(), 0.0, rng.normal()]) * 0.02
    e3, g3, h3 = _element((xa, xb, ra, rb, mag, field), 2, frame)
    gp, hp = np.zeros(12), np.zeros((12, 12))
    ep = element_terms_planar(xa, xb, ra, rb, frame, PROPS, mag, field, 2, gp, hp)
    idx = [0, 2, 4, 6, 8, 10]
    assert ep == pytest.approx(e3, rel=1e-13)
    np.testing.assert_allclose(gp[:6], g3[idx], rtol=0, atol=1e-13 * np.abs(g3).max())
    np.testing.assert_allclose(hp[:6, :6], h3[np.ix_(idx, idx)], rtol=0,
                               atol=1e-13 * np.abs(h3).max())  # fmt: skip


@pytest.mark.parametrize("frame_angle, flip", [(0.0, 1.0), (0.7, -1.0), (-2.0, 1.0)])
@pytest.mark.parametrize("seed", [0, *(pytest.param(s, marks=pytest.mark.slow) for s in (1, 2))])
def test_out_of_plane_block_is_the_3d_hessian_at_a_planar_state(frame_angle, flip, seed):
    """The closed-form out-of-plane block against the general 3-D element Hessian, at planar
    states with large relative rotations, d2 = +y or -y, stretch and shear."""
    rng = np.random.default_rng(10 + seed)
    frame = exp_map([0.0, frame_angle, 0.0]) @ np.diag([1.0, flip, flip])  # d2 = flip y
    ra, rb = exp_map([0, rng.normal(), 0]), exp_map([0, 2.5 * rng.normal(), 0])
    xa = np.array([1e-4, 0.0, -2e-4])
    xb = xa + ra @ frame[:, 0] * L0 * 1.01 + ra @ frame[:, 2] * 2e-5
    mag = np.array([rng.normal(), 0.0, rng.normal()]) * 1e5
    field = np.array([rng.normal(), 0.0, rng.normal()]) * 0.02
    idx = [1, 3, 5, 7, 9, 11]
    magnetic_only = PROPS * np.array([1, 1e-30, 0, 0, 0, 0, 1])  # the rotation block: magnetic
    for props in (PROPS, magnetic_only):
        ge, he, s3, v3, g12, sm, vm = element_workspace()
        element_terms(xa, xb, ra, rb, frame, props, mag, field, 2, ge, he, s3, v3, g12, sm, vm)
        ho = np.empty((6, 6))
        rod = Rod(np.array([[0, 1]]), frame[None], props[None], mag[None],
                  -np.ones((2, 6), np.int64), True, False)  # fmt: skip
        element_out_of_plane_hessian(np.stack([xa, xb]), np.stack([ra, rb]), rod, 0, field, ho)
        want = he[np.ix_(idx, idx)]
        for block in ([0, 3], [1, 2, 4, 5]):  # translations y; rotations about x and z
            sub = np.ix_(block, block)
            scale = np.abs(want[sub]).max()
            np.testing.assert_allclose(ho[sub], want[sub], rtol=0, atol=1e-13 * scale)
        np.testing.assert_allclose(ho, want, rtol=0, atol=1e-13 * np.abs(want).max())


def test_exp_and_log_are_inverse_including_near_zero_and_pi():
    rng = np.random.default_rng(4)
    vectors = [v / np.linalg.norm(v) * rng.uniform(0, 3.1) for v in rng.normal(size=(20, 3))]
    vectors += [np.array([1e-10, -2e-10, 0.0]), np.array([0.0, np.pi - 1e-7, 0.0])]
    for v in vectors:
        r = exp_map(v)
        assert np.allclose(r @ r.T, np.eye(3), atol=1e-14)
        assert np.allclose(log_map(r), v, atol=1e-9)


def test_right_jacobian_inverse_is_the_derivative_of_log():
    # log(exp(psi) exp(eps b)) = psi + eps Jr^-1(psi) b + O(eps^2).
    rng = np.random.default_rng(5)
    for psi in (rng.normal(size=3), 1e-3 * rng.normal(size=3)):
        jinv = np.empty((3, 3))
        jr_inv_into(psi, jinv)
        b = rng.normal(size=3)
        eps = 1e-6
        fd = log_map(exp_map(psi) @ exp_map(eps * b)) - log_map(exp_map(psi) @ exp_map(-eps * b))
        assert np.allclose(fd / (2 * eps), jinv @ b, atol=1e-8)


def test_banded_cholesky_solves_and_detects_indefinite_matrices():
    rng = np.random.default_rng(6)
    n, bw = 30, 4
    dense = np.zeros((n, n))
    for k in range(bw + 1):
        vals = rng.normal(size=n - k)
        dense += np.diag(vals, -k) + (np.diag(vals, k) if k else 0)
    dense += np.eye(n) * (np.abs(dense).sum(axis=1).max() + 1.0)  # diagonally dominant: SPD
    band = np.zeros((n, bw + 1))
    for i in range(n):
        for k in range(min(bw, i) + 1):
            band[i, k] = dense[i, i - k]
    rhs = rng.normal(size=n)
    x = rhs.copy()
    profile = full_profile(n, bw)
    assert cholesky_inplace(band, profile) == -1
    cholesky_solve_inplace(band, profile, x)
    np.testing.assert_allclose(x, np.linalg.solve(dense, rhs), rtol=1e-12)
    band2 = np.zeros((n, bw + 1))
    band2[:, 0] = 1.0
    band2[7, 0] = -1.0
    assert cholesky_inplace(band2, profile) == 7
    # Two right-hand sides in one pass: numpy's answers, and bit for bit the one-at-a-time ones
    # (the static solver's equilibria must not move with it).
    other = rng.normal(size=n)
    a, b = rhs.copy(), other.copy()
    cholesky_solve2_inplace(band, profile, a, b)
    np.testing.assert_allclose(b, np.linalg.solve(dense, other), rtol=1e-12)
    single = other.copy()
    cholesky_solve_inplace(band, profile, single)
    assert np.array_equal(a, x) and np.array_equal(b, single)


def _tangent_band(structure, design, planar):
    """The assembled tangent band of ``design`` at a bent state, and the solver's profile."""
    model = prepared_model(structure, planar).model
    rng = np.random.default_rng(3)
    along = [0, 1, 0] if planar else [1, 1, 1]  # rotation vectors about y only in the plane
    r = np.stack([exp_map(rng.normal(size=3) * along) for _ in range(structure.n_nodes)])
    x = structure.nodes + 1e-4 * rng.normal(size=structure.nodes.shape) * [1, along[0], 1]
    rod = Rod(structure.elements, structure.frames, structure.element_properties(),
              design.magnetization, model.dof, planar, False)  # fmt: skip
    band = np.empty((model.n, model.bw + 1))
    field = np.array([0.02, 0.0, -0.01])
    assemble(x, r, rod, field, 2, np.empty(model.n), band, element_workspace())
    return band, model


@pytest.mark.parametrize("case", ["planar beam", "3-D beam", "network"])
def test_profile_factor_is_the_full_band_factor_to_the_last_bit(case):
    """The envelope the solver factors within covers every nonzero of the assembled tangent,
    and skipping the zeros ahead of it changes no bit of the factor or of the solves."""
    if case == "network":
        structure = hmenv.tasks.make("chiral-network-per-wall").structure
    else:
        structure = hmenv.Beam.cantilever(10e-3, 1e-3, 1e-3, 12, 300e3)
    rng = np.random.default_rng(8)
    magnetization = rng.normal(size=(structure.n_elements, 3)) * [8e4, 0, 8e4]
    design = hmenv.Design(magnetization, np.array([[0.02, 0.0, -0.01]]))
    band, model = _tangent_band(structure, design, case != "3-D beam")
    rows = np.arange(model.n)[:, None] - np.arange(model.bw + 1)[None, :]
    outside = (rows < model.profile[0][:, None]) & (rows >= 0)
    assert outside.any() and not band[outside].any()  # zeros ahead of every row's first column
    band[:, 0] += np.abs(band).sum(axis=1).max() + 1.0  # make it definite
    full, skyline = band.copy(), band.copy()
    assert cholesky_inplace(full, full_profile(model.n, model.bw)) == -1
    assert cholesky_inplace(skyline, model.profile) == -1
    assert np.array_equal(full, skyline)
    # and it is a Cholesky factor: L L^T is the matrix (the band keeps 1 / L_ii)
    factor, matrix = np.zeros((model.n, model.n)), np.zeros((model.n, model.n))
    for k in range(model.bw + 1):
        i = np.arange(k, model.n)
        factor[i, i - k] = skyline[i, k] if k else 1.0 / skyline[i, 0]
        matrix[i, i - k] = matrix[i - k, i] = band[i, k]
    np.testing.assert_allclose(factor @ factor.T, matrix, rtol=0, atol=1e-13 * np.abs(matrix).max())
    a, b = rng.normal(size=(2, model.n))
    a2, b2 = a.copy(), b.copy()
    cholesky_solve2_inplace(full, full_profile(model.n, model.bw), a, b)
    cholesky_solve2_inplace(skyline, model.profile, a2, b2)
    assert np.array_equal(a, a2) and np.array_equal(b, b2)
    # Copying each row just before factoring it, shifted, into scratch that holds garbage
    # gives the factor of the shifted copy, and leaves the source as it was.
    diag, source = rng.uniform(0.5, 2.0, model.n), band.copy()
    copied = band.copy()
    copied[:, 0] += 0.25 * diag
    assert cholesky_inplace(copied, model.profile) == -1
    fused = np.full_like(band, np.nan)
    assert cholesky_shifted_into(band, fused, model.profile, diag, 0.25) == -1
    assert np.array_equal(band, source)
    assert np.array_equal(fused, copied)
    a, a2 = rng.normal(size=(2, model.n))
    a2[:] = a
    cholesky_solve_inplace(copied, model.profile, a)
    cholesky_solve_inplace(fused, model.profile, a2)
    assert np.array_equal(a, a2)


@pytest.mark.parametrize("planar", [True, False])
def test_magnetic_gradient_is_the_field_part_of_the_assembled_gradient(planar):
    """The energy is linear in B: grad(B) - grad(0) of the whole assembly is the magnetic
    gradient alone (the continuation's d(gradient)/d(load))."""
    rng = np.random.default_rng(4)
    beam = hmenv.Beam.cantilever(10e-3, 1e-3, 1e-3, 6, 300e3)
    n_el = beam.n_elements
    mag = rng.normal(size=(n_el, 3)) * 1e5
    field = rng.normal(size=3) * 0.02
    angles = rng.normal(size=(n_el + 1, 3)) * 0.3
    if planar:
        mag[:, 1] = field[1] = 0.0
        angles[:, [0, 2]] = 0.0
    rotations = np.stack([exp_map(a) for a in angles])
    nodes = beam.nodes + rng.normal(size=beam.nodes.shape) * 1e-5 * (not planar)
    dofs = DofMap.of(beam, planar=planar)
    props = beam.element_properties()
    ws = element_workspace()
    rod = Rod(beam.elements, beam.frames, props, mag, dofs.index, planar, False)
    grads = []
    for b in (field, np.zeros(3)):
        g = np.empty(dofs.n_dofs)
        band = np.empty((dofs.n_dofs, dofs.bandwidth + 1))
        assemble(nodes, rotations, rod, b, 1, g, band, ws)
        grads.append(g)
    g_mag = np.empty(dofs.n_dofs)
    magnetic_gradient(rotations, rod, field, g_mag, ws)
    np.testing.assert_allclose(g_mag, grads[0] - grads[1], rtol=1e-9, atol=1e-12 * abs(g_mag).max())


def test_3d_assembly_is_the_sum_of_its_elements():
    """The 3-D assembly's energy, gradient and banded Hessian against each element's terms
    summed here into a dense matrix, on a bent, twisted and stretched state."""
    rng = np.random.default_rng(7)
    beam = hmenv.Beam.cantilever(10e-3, 1e-3, 1e-3, 5, 300e3)
    n_el = beam.n_elements
    mag = rng.normal(size=(n_el, 3)) * 1e5
    field = rng.normal(size=3) * 0.02
    rotations = np.stack([exp_map(a) for a in rng.normal(size=(n_el + 1, 3)) * 0.4])
    nodes = beam.nodes + rng.normal(size=beam.nodes.shape) * 1e-4
    dofs = DofMap.of(beam)
    props = beam.element_properties()
    rod = Rod(beam.elements, beam.frames, props, mag, dofs.index, False, False)
    grad = np.empty(dofs.n_dofs)
    band = np.empty((dofs.n_dofs, dofs.bandwidth + 1))
    energy = assemble(nodes, rotations, rod, field, HESSIAN, grad, band, element_workspace())

    want_energy, want_grad = 0.0, np.zeros(dofs.n_dofs)
    want_k = np.zeros((dofs.n_dofs, dofs.n_dofs))
    for e, (a, b) in enumerate(beam.elements):
        state = nodes[a], nodes[b], rotations[a], rotations[b], mag[e], field
        xa, xb, ra, rb, m, f = state
        ge, he, s3, v3, g12, sm, vm = element_workspace()
        want_energy += element_terms(
            xa, xb, ra, rb, beam.frames[e], props[e], m, f, HESSIAN, ge, he, s3, v3, g12, sm, vm
        )
        eq = np.concatenate([dofs.index[a], dofs.index[b]])
        kept = eq >= 0
        want_grad[eq[kept]] += ge[kept]
        want_k[np.ix_(eq[kept], eq[kept])] += he[np.ix_(kept, kept)]
    rows, cols = np.tril_indices(dofs.n_dofs)
    inside = rows - cols <= dofs.bandwidth
    rows, cols = rows[inside], cols[inside]
    assert energy == pytest.approx(want_energy, rel=1e-14)
    np.testing.assert_allclose(grad, want_grad, rtol=1e-14, atol=1e-14 * abs(want_grad).max())
    scale = 1e-14 * abs(want_k).max()
    np.testing.assert_allclose(band[rows, rows - cols], want_k[rows, cols], rtol=1e-14, atol=scale)


@njit(nogil=True)
def _claim_all(counter, claims):
    i = next_index(counter)
    while i < claims.shape[0]:
        claims[i] += 1
        i = next_index(counter)


def _bend_in_3d_and_in_the_plane() -> None:
    """A 3-D and a planar static solve of an 8-element cantilever, each bent by its field."""
    beam = hmenv.Beam.cantilever(10e-3, 1e-3, 1e-3, 8, 300e3)
    magnetization = np.tile([1e5, 0.0, 0.0], (8, 1))
    for symmetry, field, axis in (("none", [0.0, 4e-3, 8e-3], 1), ("planar", [0.0, 0.0, 8e-3], 2)):
        result = hmenv.simulate(
            beam, hmenv.Design(magnetization, [field]), symmetry=symmetry, record_path=False
        )
        assert result.converged.all()
        assert abs(result.nodes[-1, -1, axis]) > 1e-4


def test_kernels_without_reference_counts_keep_numbas_allocations_balanced():
    """Kernels compiled without reference counts (arrays.njit_uncounted) take their callers'
    arrays without counting them. Across a 3-D and a planar solve, numba's allocations and
    releases balance: a count lost or taken twice would free memory early or never."""
    _nrt_python.memsys_enable_stats()
    try:
        before = rtsys.get_allocation_stats()
        _bend_in_3d_and_in_the_plane()
        after = rtsys.get_allocation_stats()
    finally:
        _nrt_python.memsys_disable_stats()
    assert after.alloc - before.alloc == after.free - before.free > 0
    assert after.mi_alloc - before.mi_alloc == after.mi_free - before.mi_free


@njit
def _write_through_borrowed(array, value):
    view = borrowed(array)
    row = view[1]  # a view of a borrowed view
    row[0] = value
    return array[1, 0], view.shape[0] * view.shape[1]


def test_a_borrowed_view_is_its_array_and_releases_nothing():
    """arrays.borrowed: a write through a view of the borrowed view reaches the array, the
    shapes are the array's, and numba releases all it allocates (the argument's unboxing): a
    borrowed view that numba released would free an owner it never counted."""
    array = np.zeros((3, 2))
    _write_through_borrowed(array, 1.5)  # compiled, before the counts
    _nrt_python.memsys_enable_stats()
    try:
        before = rtsys.get_allocation_stats()
        assert _write_through_borrowed(array, 2.5) == (2.5, 6)
        after = rtsys.get_allocation_stats()
    finally:
        _nrt_python.memsys_disable_stats()
    assert array[1, 0] == 2.5
    assert after.mi_alloc - before.mi_alloc == after.mi_free - before.mi_free == 1


_RETURN_TYPES = """
import importlib, json, sys
from numba import types
from numba.core.dispatcher import Dispatcher
from hmenv.physics.cachestamp import KERNEL_SOURCES
sys.path.insert(0, sys.argv[1])
from test_kernels import _bend_in_3d_and_in_the_plane

def holds_array(t):
    if isinstance(t, types.Array):
        return True
    return isinstance(t, types.BaseTuple) and any(holds_array(u) for u in t.types)

_bend_in_3d_and_in_the_plane()
found = {}
for name in KERNEL_SOURCES:
    for value in vars(importlib.import_module(name)).values():
        if isinstance(value, Dispatcher) and value.targetoptions.get("_nrt") is False:
            key = f"{value.py_func.__module__}.{value.py_func.__name__}"
            found[key] = [[str(s.return_type), holds_array(s.return_type)]
                          for s in value.nopython_signatures]
print(json.dumps(found))
"""


@pytest.mark.slow
def test_kernels_without_reference_counts_return_no_array(tmp_path):
    """A kernel compiled without reference counts that returned an array would hand its
    caller a reference it never took. Compiled afresh (an empty cache, so that every kernel's
    signatures are typed in this process) for a 3-D and a planar solve, none of them does."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    run = subprocess.run(
        [sys.executable, "-c", _RETURN_TYPES, os.path.dirname(__file__)],
        capture_output=True, text=True, check=True, env=env,
    )  # fmt: skip
    found = json.loads(run.stdout.strip().splitlines()[-1])
    assert found["hmenv.physics.kernels.element_terms"] == [["float64", False]]
    assert found["hmenv.physics.banded.cholesky_shifted_into"]
    arrays = {name: sigs for name, sigs in found.items() if any(a for _, a in sigs)}
    assert not arrays


def test_work_queue_hands_out_every_index_once():
    """The counter a batch solve's threads draw designs from: each index exactly once, however
    the threads interleave (a non-atomic increment would hand some out twice)."""
    claims = np.zeros(2_000_000, np.int64)
    counter = np.zeros(1, np.int64)
    _claim_all(counter, claims[:0])  # compile before the threads start
    counter[0] = 0
    with ThreadPoolExecutor(4) as pool:
        list(pool.map(lambda _: _claim_all(counter, claims), range(4)))
    assert (claims == 1).all()


_BOUNDS_SCRIPT = """
import json
import numpy as np, hmenv
from hmenv.design import Design
beam = hmenv.tasks.make("table3", n_elements=4, segments=4).structure
mag = np.array({mag})
result = hmenv.simulate(beam, Design(mag, np.array([[0.03, 0.0, 0.0]])), record_path=False)
print(json.dumps([result.nodes.tolist(), float(result.exit_load[0])]))
"""


@pytest.mark.slow
def test_kernels_index_in_bounds_as_plain_python():
    """The whole solve (chain, certificate, the descent off the plane in 3-D) run as plain
    Python, where every index is checked (compiled kernels do not check: an index past an
    array's end reads and writes whatever lies there), gives the compiled solve's
    equilibrium."""
    mag = [[-26826.0, 0.0, -26914.0], [-26362.0, 0.0, -71282.0], [-112959.0, 0.0, -15371.0],
           [-41278.0, 0.0, 106264.0]]  # fmt: skip
    beam = hmenv.tasks.make("table3", n_elements=4, segments=4).structure
    compiled = hmenv.simulate(beam, hmenv.Design(np.array(mag), np.array([[0.03, 0.0, 0.0]])))
    assert np.isfinite(compiled.exit_load[0])  # every part: on in 3-D from the exit
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    run = subprocess.run(
        [sys.executable, "-c", _BOUNDS_SCRIPT.format(mag=mag)],
        capture_output=True, text=True, env=env, timeout=600,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    nodes, exit_load = json.loads(run.stdout)
    length = beam.element_lengths().sum()
    assert np.abs(np.array(nodes) - compiled.nodes).max() < 1e-9 * length
    assert abs(float(exit_load) - compiled.exit_load[0]) < 1e-9


def test_batches_continue_in_3d_the_earliest_exit_first():
    """simulate_batch's second loop takes the designs that left the plane (and only those),
    the one that left earliest along its field steps first."""
    from hmenv.physics import newton
    from hmenv.physics.static import continuation_order

    status = np.array([[0, 0], [0, 5], [5, 4], [0, 0], [5, 4], [0, 5]])
    exit_load = np.full((6, 2), np.nan)
    exit_load[1, 1], exit_load[2, 0], exit_load[4, 0], exit_load[5, 1] = 0.2, 0.9, 0.3, 0.1
    out = newton.Outputs(
        np.empty((6, 2, 1, 3)), np.empty((6, 2, 1, 3, 3)), status, np.zeros((6, 2), np.int64),
        np.ones((6, 2), bool), np.zeros((6, 2), bool), np.zeros((6, 2)), exit_load,
    )  # fmt: skip
    assert continuation_order(out).tolist() == [4, 2, 5, 1]
