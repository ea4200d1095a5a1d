"""The paper's explicit solver (Appendix A) against references it did not produce.

Its default internal forces are the rod model's (``element="rod"``); the paper's incremental
element (``element="paper"``) is checked where a test names it. References: the small-deflection
formulas and the closed-form elastica (docs/model.md,
"Reference solutions"), an exact planar ODE solved by shooting (docs/model.md, "The rod
model"), rigid-rotation invariance, and the static solver (issue 3's agreement tests). Unless
a test says otherwise it runs at the paper's settings: 2 s per field step, time step 1e-5 s,
zeta = 20.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import PUBLISHED_DESIGNS, hybrid_magnetization, published_design
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import hmenv
from hmenv.design import Design
from hmenv.physics.explicit import (
    ExplicitOptions,
    critical_time_step,
    solve_explicit,
    solve_explicit_batch,
)
from hmenv.physics.rotations import exp_map
from hmenv.structure import Beam

# The explicit solver's own checks take minutes of dynamics: they run with the slow ones (the
# default run keeps test_explicit_3d, test_solver_agreement and the env's and CLI's explicit
# checks).
pytestmark = pytest.mark.slow

L, W, H, G = 17.5e-3, 0.875e-3, 0.875e-3, 303e3
N_EL = 20
M_MAX = 114e3


def cantilever(n_elements=N_EL, thickness=H):
    return Beam.cantilever(
        length=L, width=W, thickness=thickness, n_elements=n_elements, shear_modulus=G
    )


def section(beam):
    """(EI about the width axis, area) of a uniform beam."""
    props = beam.element_properties()
    return props[0, 3], props[0, 6]


def z_fields(*millitesla):
    return np.array([[0.0, 0.0, b * 1e-3] for b in millitesla])


_PSO = PUBLISHED_DESIGNS["table3-pso"]
TABLE3_PSO = (_PSO.magnitudes_ka_m, _PSO.angles_deg)  # (|M| kA/m, theta_M deg) per segment
TABLE3_FIELD = np.array(_PSO.fields)
TABLE4 = ("parabola-pso", "parabola-ga", "sine-ga", "sine-pso")


def random_hybrid_designs(n, seed=0):
    """Hybrid designs (docs/model.md, "The paper's cases"): |M| in {0, 38, 76, 114} kA/m,
    theta uniform, one field of 5 to 30 mT at a uniform angle in the x-z plane."""
    rng = np.random.default_rng(seed)
    designs = []
    for _ in range(n):
        mag = rng.choice([0, 38, 76, 114], 10)
        theta = rng.uniform(0.0, 360.0, 10)
        b, phi = rng.uniform(5e-3, 30e-3), rng.uniform(0.0, 2 * np.pi)
        field = [[b * np.cos(phi), 0.0, b * np.sin(phi)]]
        designs.append(Design(magnetization=hybrid_magnetization(mag, theta), fields=field))
    return designs


def tip_angle(result, step=-1):
    """rad, the tip's tangent angle from +x towards +z (from the tip node's rotation)."""
    r = result.rotations[step, -1]
    return np.arctan2(r[2, 0], r[0, 0])


def mean_distance(a, b):
    return np.linalg.norm(a - b, axis=-1).mean(axis=-1)


def planar_reference(magnitude, theta, field, ei, area, n_nodes, tip_guess):
    """Nodes (n_nodes, 3) m of the exact planar equilibrium nearest tip_guess (docs/model.md,
    "The rod model").

    ``(EI th')' + A |M| (cos(th + thM) Bz - sin(th + thM) Bx) = 0``, th(0) = 0, th'(L) = 0,
    solved by shooting on the tip angle from the free end, segment by segment.
    """
    n_seg = len(magnitude)
    edges = np.linspace(0.0, L, n_seg + 1)
    bx, bz = field[0], field[2]

    def rhs(_, y, m, tm):
        th = y[0]
        load = area * m * (np.cos(th + tm) * bz - np.sin(th + tm) * bx)
        return [y[1], -load / ei, np.cos(th), np.sin(th)]

    def shoot(tip, dense=False):
        y = np.array([tip, 0.0, 0.0, 0.0])
        pieces = []
        for j in range(n_seg - 1, -1, -1):
            sol = solve_ivp(
                rhs,
                (edges[j + 1], edges[j]),
                y,
                args=(magnitude[j], theta[j]),
                rtol=1e-11,
                atol=1e-14,
                dense_output=dense,
            )
            y = sol.y[:, -1]
            pieces.append((edges[j], edges[j + 1], sol))
        return y, pieces

    grid = np.linspace(tip_guess - 0.5, tip_guess + 0.5, 41)
    base = [shoot(t)[0][0] for t in grid]
    roots = [
        brentq(lambda t: shoot(t)[0][0], grid[i], grid[i + 1], xtol=1e-13)
        for i in range(len(grid) - 1)
        if base[i] * base[i + 1] < 0
    ]
    tip = min(roots, key=lambda r: abs(r - tip_guess))
    root, pieces = shoot(tip, dense=True)
    nodes = np.zeros((n_nodes, 3))
    for i, s in enumerate(np.linspace(0.0, L, n_nodes)):
        for lo, hi, sol in pieces:
            if lo - 1e-15 <= s <= hi + 1e-15:
                y = sol.sol(s)
                nodes[i] = [y[2] - root[2], 0.0, y[3] - root[3]]
                break
    return nodes


@pytest.fixture(scope="module")
def beam():
    return cantilever()


@pytest.fixture(scope="module")
def table3(beam):
    design = published_design("table3-pso")
    return design, solve_explicit(beam, design, symmetry="planar")


# --- independent references -------------------------------------------------------------------


def test_small_deflection_uniform_couple(beam):
    ei, area = section(beam)
    c = 0.01 * ei / L**2  # q = c L^2 / EI = 0.01
    b = c / (area * M_MAX)
    res = solve_explicit(beam, Design(np.tile([M_MAX, 0, 0], (N_EL, 1)), [[0, 0, b]]))
    assert res.converged.all()
    assert res.nodes[0, -1, 2] == pytest.approx(c * L**3 / (3 * ei), rel=2e-3)
    assert tip_angle(res) == pytest.approx(c * L**2 / (2 * ei), rel=1e-3)


def test_small_deflection_two_halves(beam):
    ei, area = section(beam)
    c = 0.01 * ei / L**2
    mag = np.tile([M_MAX, 0, 0], (N_EL, 1))
    mag[N_EL // 2 :] *= -1.0
    res = solve_explicit(beam, Design(mag, [[0, 0, c / (area * M_MAX)]]))
    assert res.nodes[0, -1, 2] == pytest.approx(-c * L**3 / (8 * ei), rel=5e-3)


def test_closed_form_elastica_q1(beam):
    # docs/model.md, "Reference solutions": uniform axial M, field across the thickness
    # (phi = 90 deg), q = 1.
    ei, area = section(beam)
    b = 1.0 * ei / (area * M_MAX * L**2)
    res = solve_explicit(beam, Design(np.tile([M_MAX, 0, 0], (N_EL, 1)), [[0, 0, b]]))
    assert res.converged.all() and not res.jumped.any()
    assert np.degrees(tip_angle(res)) == pytest.approx(26.434, abs=0.02)
    assert res.nodes[0, -1, 0] / L == pytest.approx(0.94357, abs=5e-4)
    assert res.nodes[0, -1, 2] / L == pytest.approx(0.30172, abs=5e-4)


@pytest.mark.slow
def test_elastica_error_falls_with_element_count():
    # q = 5: tip (0.61237, 0.71379) L. 40 elements need a smaller time step (stability).
    errors = []
    for n_el, dt in ((20, 1e-5), (40, 7e-6)):
        beam = cantilever(n_el)
        ei, area = section(beam)
        design = Design(
            np.tile([M_MAX, 0, 0], (n_el, 1)), [[0, 0, 5.0 * ei / (area * M_MAX * L**2)]]
        )
        res = solve_explicit(
            beam, design, ExplicitOptions(time_step=dt), record_path=False, symmetry="planar"
        )
        tip = res.nodes[0, -1] / L
        errors.append(np.hypot(tip[0] - 0.61237, tip[2] - 0.71379))
    assert errors[0] < 2e-3
    assert errors[1] < errors[0] / 3.0


def test_table3_pso_matches_the_exact_planar_equilibrium(beam, table3):
    _, res = table3
    ei, area = section(beam)
    mag = np.array(TABLE3_PSO[0]) * 1e3
    theta = np.deg2rad(TABLE3_PSO[1])
    ref = planar_reference(mag, theta, TABLE3_FIELD[0], ei, area, N_EL + 1, tip_angle(res))
    # Second-order discretisation error of 20 elements: 0.11 % of L (0.026 % at 40).
    assert mean_distance(res.nodes[0], ref) / L < 1.5e-3


@pytest.mark.slow
def test_table3_pso_mesh_convergence_against_the_planar_ode():
    errors = []
    for n_el, dt in ((20, 1e-5), (40, 7e-6)):
        beam = cantilever(n_el)
        ei, area = section(beam)
        design = published_design("table3-pso", n_el)
        res = solve_explicit(
            beam, design, ExplicitOptions(time_step=dt), record_path=False, symmetry="planar"
        )
        mag = np.array(TABLE3_PSO[0]) * 1e3
        theta = np.deg2rad(TABLE3_PSO[1])
        ref = planar_reference(mag, theta, TABLE3_FIELD[0], ei, area, n_el + 1, tip_angle(res))
        errors.append(mean_distance(res.nodes[0], ref) / L)
    assert errors[1] < errors[0] / 3.5


@pytest.mark.slow
def test_frame_invariance_in_3d():
    # A rotated clamp, M and B give the rotated solution: out of plane, with twist.
    beam = cantilever(thickness=0.5e-3)
    rng = np.random.default_rng(1)
    mag = rng.normal(size=(N_EL, 3)) * 80e3
    fields = np.array([[0.01, 0.02, -0.015]])
    q = exp_map([0.3, -1.1, 0.7])
    turned = beam.moved(q)
    opts = ExplicitOptions(duration=1.0)
    a = solve_explicit(beam, Design(mag, fields), opts, record_path=False)
    b = solve_explicit(turned, Design(mag @ q.T, fields @ q.T), opts, record_path=False)
    assert a.converged.all() and b.converged.all()
    assert np.abs(a.nodes[0, -1, 1]) > 0.02 * L  # really out of plane
    np.testing.assert_allclose(b.nodes[0], a.nodes[0] @ q.T, atol=1e-10 * L)
    turned_rot = np.einsum("ij,njk,lk->nil", q, a.rotations[0], q)
    np.testing.assert_allclose(b.rotations[0], turned_rot, atol=1e-9)
    gram = np.einsum("nji,njk->nik", a.rotations[0], a.rotations[0])
    np.testing.assert_allclose(gram, np.broadcast_to(np.eye(3), gram.shape), atol=1e-10)


# --- the field steps --------------------------------------------------------------------------


def test_two_identical_fields_give_the_same_equilibrium_twice(beam, table3):
    design, single = table3
    fields = np.repeat(TABLE3_FIELD, 2, 0)
    res = solve_explicit(beam, Design(design.magnetization, fields), symmetry="planar")
    assert res.converged.all()
    np.testing.assert_allclose(res.nodes[0], single.nodes[0], atol=1e-12)
    # Step 2 starts from step 1's equilibrium and holds the field: it never moves away.
    assert mean_distance(res.nodes[1], res.nodes[0]) < 1e-7 * L
    second = res.path.nodes[res.path.step == 1]
    assert np.abs(second - res.nodes[0]).max() < 1e-7 * L


def test_a_field_then_zero_returns_to_straight(beam, table3):
    design, _ = table3
    fields = [TABLE3_FIELD[0], [0, 0, 0]]
    res = solve_explicit(beam, Design(design.magnetization, fields), symmetry="planar")
    assert res.converged.all()
    assert np.abs(res.nodes[0] - beam.nodes).max() > 0.5 * L  # really bent first
    assert np.abs(res.nodes[1] - beam.nodes).max() < 2e-6 * L  # the decayed transient
    np.testing.assert_allclose(
        res.rotations[1], np.broadcast_to(np.eye(3), (N_EL + 1, 3, 3)), atol=1e-5
    )


@pytest.mark.parametrize("element", [pytest.param("rod", marks=pytest.mark.slow), "paper"])
def test_a_3d_load_cycle_returns_to_straight_up_to_the_paper_elements_drift(element):
    # The paper's incremental update (Eq. 22-25) adds up rotation increments, which do not
    # commute in 3-D: a loaded-unloaded 3-D path keeps a small set (planar paths keep none,
    # test above). The rod model's forces are a function of the state: no set.
    beam = cantilever(thickness=0.5e-3)
    mag = np.random.default_rng(1).normal(size=(N_EL, 3)) * 80e3
    design = Design(mag, [[0.01, 0.02, -0.015], [0, 0, 0]])
    res = solve_explicit(beam, design, ExplicitOptions(element=element), record_path=False)
    assert res.converged.all()
    drift = np.abs(res.nodes[1] - beam.nodes).max() / L
    assert drift < (2e-6 if element == "rod" else 2e-3)
    if element == "paper":
        assert drift > 1e-5


def test_the_path_follows_the_ramp(beam):
    design = published_design("sine-ga")
    res = solve_explicit(beam, design, ExplicitOptions(duration=0.4, record_every=2e-3))
    path = res.path
    assert path.n_frames == 2 * 200
    np.testing.assert_allclose(path.time, np.arange(1, 401) * 2e-3, rtol=1e-12)
    np.testing.assert_array_equal(path.step, np.repeat([0, 1], 200))
    local = np.tile(np.arange(1, 201) * 2e-3, 2)
    np.testing.assert_allclose(path.load, np.minimum(local / 0.2, 1.0), atol=1e-12)
    start = np.where(path.step[:, None] == 0, 0.0, design.fields[0])
    np.testing.assert_allclose(
        path.fields, start + path.load[:, None] * (design.fields[path.step] - start)
    )
    # Each step's last frame is the state it returns; step 1 starts where step 0 ended.
    np.testing.assert_array_equal(path.nodes[[199, 399]], res.nodes)
    np.testing.assert_array_equal(path.rotations[[199, 399]], res.rotations)
    assert mean_distance(path.nodes[200], res.nodes[0]) < 1e-3 * L


def test_result_fields(table3):
    _, res = table3
    assert res.solver == "explicit" and res.n_steps == 1
    assert res.nodes.shape == (1, N_EL + 1, 3) and res.rotations.shape == (1, N_EL + 1, 3, 3)
    np.testing.assert_array_equal(res.iterations, [200_000])
    assert res.converged.all() and res.residual[0] < 1e-8
    np.testing.assert_array_equal(res.stable, res.converged)
    assert not res.jumped.any() and res.reason == ("",)
    assert res.path.n_frames == 2000 and res.path.time[-1] == pytest.approx(2.0)
    np.testing.assert_array_equal(res.nodes[0, 0], 0.0)  # the clamp
    np.testing.assert_array_equal(res.rotations[0, 0], np.eye(3))


def test_paper_damping_read_as_absolute_does_not_settle(beam, table3):
    # f = zeta v with zeta = 20 N s/m on a real mass is ~1e7 times critical: a gradient flow
    # that barely moves in 2 s. The mass-proportional reading settles (fixture).
    design, settled = table3
    absolute = ExplicitOptions(damping_model="absolute", duration=0.2)
    res = solve_explicit(beam, design, absolute, record_path=False, symmetry="planar")
    assert settled.converged.all()
    assert not res.converged.any() and "residual" in res.reason[0]


def test_batch_matches_single_solves(beam):
    designs = random_hybrid_designs(3, seed=5)
    opts = ExplicitOptions(duration=0.2)
    batch = solve_explicit_batch(beam, designs, opts)
    for k, d in enumerate(designs):
        single = solve_explicit(beam, d, opts, record_path=False)
        np.testing.assert_array_equal(batch.nodes[k], single.nodes)
        np.testing.assert_array_equal(batch.converged[k], single.converged)


# --- stability and bad input ------------------------------------------------------------------


def test_time_step_above_the_critical_one_raises(beam, table3):
    design, _ = table3
    dt_crit = critical_time_step(beam, design)
    assert 1.5e-5 < dt_crit < 2.5e-5  # the paper's 1e-5 s is stable at 2000 kg/m^3
    with pytest.raises(ValueError, match="time_step") as info:
        too_long = ExplicitOptions(time_step=1.05 * dt_crit)
        solve_explicit(beam, design, too_long, symmetry="planar")
    assert f"{dt_crit:.3g}" in str(info.value)
    opts = ExplicitOptions(time_step=dt_crit, duration=0.1)
    ok = solve_explicit(beam, design, opts, record_path=False, symmetry="planar")
    assert np.isfinite(ok.nodes).all() and ok.residual[0] < 1.0
    # Lighter beams need smaller steps.
    assert critical_time_step(beam, design, density=500.0) < dt_crit


@pytest.mark.parametrize("name", ["duration", "time_step", "damping", "density", "record_every"])
@pytest.mark.parametrize("value", [0.0, -1.0, np.nan, np.inf, "x"])
def test_bad_options_raise_naming_the_argument(beam, table3, name, value):
    design, _ = table3
    with pytest.raises(ValueError, match=name):
        solve_explicit(beam, design, ExplicitOptions(**{name: value}))


def test_bad_choices_raise(beam, table3):
    design, _ = table3
    with pytest.raises(ValueError, match="damping_model"):
        solve_explicit(beam, design, ExplicitOptions(damping_model="viscous"))
    with pytest.raises(ValueError, match="magnetization"):
        solve_explicit(cantilever(10), design)
    with pytest.raises(ValueError, match="duration"):
        solve_explicit(beam, design, ExplicitOptions(duration=1e-5))


def test_a_blow_up_returns_the_last_finite_state(beam):
    # -10 T along M with Eq. 13's axial force: a compressive stress above E collapses elements.
    design = Design(np.tile([M_MAX, 0, 0], (N_EL, 1)), [[-10.0, 0, 0], [0.01, 0, 0]])
    opts = ExplicitOptions(axial_magnetic_force=True, element="paper", density=5000.0, duration=0.2)
    res = solve_explicit(beam, design, opts, symmetry="planar")
    assert not res.converged.any() and not res.stable.any()
    assert "non-finite" in res.reason[0] and "not run" in res.reason[1]
    assert np.isfinite(res.nodes).all() and np.isfinite(res.rotations).all()
    assert np.isfinite(res.path.nodes).all()
    assert 0 < res.iterations[0] < 20_000 and res.iterations[1] == 0


# --- agreement with the static solver (issue 3) -----------------------------------------------


@pytest.fixture(scope="module")
def static():
    """hmenv.simulate(..., solver="static") in the plane: the explicit dynamics of a perfect
    planar problem never leaves it (test_stability.py compares the two out of the plane)."""
    return lambda structure, design: hmenv.simulate(
        structure, design, solver="static", symmetry="planar"
    )


def agreement_designs():
    cases = {name: published_design(name) for name in ("table3-pso", *TABLE4)}
    for k, d in enumerate(random_hybrid_designs(5, seed=2024)):
        cases[f"random-{k}"] = d
    return cases


@pytest.mark.parametrize(
    ("name", "element"),
    [
        (name, "auto")
        if name == "table3-pso"
        else pytest.param(name, "auto", marks=pytest.mark.slow)
        for name in agreement_designs()
    ]
    + [pytest.param(name, "rod", marks=pytest.mark.slow) for name in ("table3-pso", "random-0")],
)
def test_explicit_and_static_agree_within_0_2_percent_of_L(beam, static, name, element):
    # "auto" takes the paper's element here (planar problems); "rod" the rod model's forces.
    # In the plane, as the static reference (tests/test_solver_agreement.py: the defaults).
    design = agreement_designs()[name]
    opts = ExplicitOptions(element=element)
    expl = solve_explicit(beam, design, opts, record_path=False, symmetry="planar")
    stat = static(beam, design)
    assert expl.converged.all() and stat.converged.all()
    assert (mean_distance(expl.nodes, stat.nodes) / L < 2e-3).all()


TILT = np.deg2rad(5.0)
REVERSED = 30e-3 * np.array([-np.cos(TILT), 0.0, np.sin(TILT)])


@pytest.mark.parametrize(
    "fields",
    [[REVERSED], pytest.param([[30e-3, 0, 0], REVERSED], marks=pytest.mark.slow)],
    ids=["ramped-antiparallel", "reversed-from-parallel"],
)
def test_reversal_with_a_5_degree_tilt_lands_on_the_same_branch(beam, static, fields):
    # docs/model.md, "Reference solutions": field antiparallel to M, tilted 5 deg towards +z:
    # the beam flips over towards +z (tip angle near 169 deg) in both solvers.
    design = Design(np.tile([M_MAX, 0, 0], (N_EL, 1)), fields)
    expl = solve_explicit(beam, design, record_path=False)
    stat = static(beam, design)
    assert expl.converged.all() and stat.converged.all()
    assert np.degrees(tip_angle(expl)) > 150.0 and np.degrees(tip_angle(stat)) > 150.0
    assert mean_distance(expl.nodes[-1], stat.nodes[-1]) / L < 2e-3


@pytest.mark.slow
def test_snap_through_off_a_vanishing_branch_is_flagged_by_both(beam, static):
    # Bent down by -z, then the field turns to 135 deg: the downward branch disappears on the
    # way and the beam snaps up. The explicit solver follows the damped motion.
    design = Design(np.tile([M_MAX, 0, 0], (N_EL, 1)), [[0, 0, -10e-3], [-10e-3, 0, 10e-3]])
    expl = solve_explicit(beam, design, record_path=False)
    stat = static(beam, design)
    assert expl.converged.all() and stat.converged.all()
    np.testing.assert_array_equal(expl.jumped, [False, True])
    np.testing.assert_array_equal(stat.jumped, expl.jumped)
    assert tip_angle(expl) > 0 and tip_angle(stat) > 0
    assert (mean_distance(expl.nodes, stat.nodes) / L < 2e-3).all()


def test_simulate_dispatches_to_the_explicit_solver(beam, static):
    import hmenv

    design = published_design("table3-pso")
    opts = ExplicitOptions(duration=0.2)
    res = hmenv.simulate(
        beam, design, solver="explicit", options=opts, record_path=False, symmetry="planar"
    )
    assert res.solver == "explicit" and res.path is None
    np.testing.assert_array_equal(res.iterations, [20_000])


def test_explicit_options_are_one_dataclass_and_loose_keywords_are_refused(beam):
    design = Design(np.tile([M_MAX, 0, 0], (N_EL, 1)), [[0, 0, 0.01]])
    opts = ExplicitOptions(duration=0.2, damping=40.0)
    by_object = solve_explicit(beam, design, opts, record_path=False)
    np.testing.assert_array_equal(by_object.iterations, [20_000])
    with pytest.raises(TypeError, match="damping"):
        solve_explicit(beam, design, damping=40.0)
    with pytest.raises(ValueError, match="options: expected ExplicitOptions, got dict"):
        solve_explicit(beam, design, {"damping": 40.0})
    with pytest.raises(TypeError, match="dampng"):
        ExplicitOptions(dampng=40.0)
    with pytest.raises(ValueError, match="damping: must be positive"):
        ExplicitOptions(damping=-1.0)
    with pytest.raises(ValueError, match="damping_model"):
        ExplicitOptions(damping_model="viscous")
