"""From design to fabricated beam: the segment table, the magnetising template, tolerances and
``hmenv export``, each checked against values the fabrication code did not produce."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np
import pytest
from helpers import kill_9_midway

import hmenv
from hmenv import atomic, cli, designio, fabrication, makeable, materials
from hmenv.fabrication import tolerance
from hmenv.paper import published_design

# The paper's Table 3 PSO design reproduces its error only in the plane (in 3-D it leaves it:
# tests/test_stability.py), so its fabrication checks use the planar idealisation.
TABLE3 = hmenv.tasks.make("table3", symmetry="planar")


def table3_pso():
    return published_design("table3-pso")


def in_plane_design(task, magnitude_ka_m, theta_deg, fields):
    """A hybrid-style Design from per-segment |M| (kA/m) and θᴹ (deg) on ``task``."""
    m = np.asarray(magnitude_ka_m, float) * 1e3
    th = np.radians(theta_deg)
    seg = np.stack([m * np.cos(th), 0 * m, m * np.sin(th)], axis=1)
    return hmenv.Design(np.repeat(seg, task.space.segments, axis=0), fields)


def read_polyline(path):
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    pts = np.array([[float(r["x_mm"]), float(r["z_mm"])] for r in rows]) * 1e-3
    seg = np.array([int(r["segment"]) - 1 for r in rows])
    straight = np.array([r["part"] == "straight" for r in rows])
    s = np.array([float(r["s_mm"]) for r in rows]) * 1e-3
    return pts, seg, straight, s


# --- |M| <-> phi <-> G (paper Eq. 15, Mp = 513 kA/m, G0 = 137 kPa) --------------------------


def test_particle_fraction_and_modulus_against_hand_values():
    # 114 kA/m: phi = 114 / 513 = 2/9, 2.5 phi / (1 - 3.5 phi) = (5/9) / (2/9) = 2.5,
    # G = 137 kPa * e^2.5 = 137 * 12.182494 = 1669.0017 kPa. 76 kA/m: phi = 4/27,
    # exponent (10/27) / (13/27) = 10/13, G = 137 * 2.158106 = 295.6605 kPa.
    table = fabrication.segment_table(TABLE3, table3_pso())
    by_m = {
        round(m / 1e3): (p, g)
        for m, p, g in zip(table.magnitude, table.phi, table.g_eq15, strict=True)
    }
    assert by_m[114][0] == pytest.approx(2 / 9, rel=1e-12)
    assert by_m[114][1] == pytest.approx(1669.0017e3, rel=1e-7)
    assert by_m[76][0] == pytest.approx(4 / 27, rel=1e-12)
    assert by_m[76][1] == pytest.approx(295.6605e3, rel=1e-6)
    assert np.all(table.g_model == 303e3)  # the hybrid task solved with the paper's fixed G


def test_inverse_of_eq15():
    # ln(303 / 137) = 0.793751; phi = 0.793751 / (2.5 + 3.5 * 0.793751) = 0.150385
    assert materials.graded_particle_fraction(303e3) == pytest.approx(0.150385, rel=1e-5)
    assert materials.graded_particle_fraction(1669.0017e3) == pytest.approx(2 / 9, rel=1e-7)
    assert materials.graded_particle_fraction(137e3) == 0.0
    with pytest.raises(ValueError, match="shear_modulus"):
        materials.graded_particle_fraction(100e3)


def test_graded_design_table_matches_its_own_moduli():
    task = hmenv.tasks.make("table1")
    design = task.space.decode(np.linspace(-1, 1, task.dimension))
    table = fabrication.segment_table(task, design)
    np.testing.assert_allclose(table.g_eq15, table.g_model, rtol=1e-12)
    np.testing.assert_allclose(materials.graded_particle_fraction(table.g_model), table.phi)


# --- the magnetising template ----------------------------------------------------------------


TASK_OF = {"table3": "table3", "parabola": "swimmer-parabola", "sine": "swimmer-sine"}


@pytest.mark.parametrize(
    "case, field_angle",
    [
        pytest.param("table3-pso", 0.0, marks=pytest.mark.slow),
        ("table3-ga", 37.0),
        ("parabola-pso", -90.0),
        ("sine-ga", 200.0),
    ],
)
@pytest.mark.slow
def test_round_trip_through_the_written_template(case, field_angle, tmp_path):
    """Magnetise the written polyline in silico: each segment's straight part gives its frame
    (d1 along it, d2 = +y, d3 = d1 x d2); |M| times B_mag's direction in that frame is M."""
    task = hmenv.tasks.make(TASK_OF[case.split("-")[0]])
    design = published_design(case)
    plan = fabrication.make_plan(task, design, field_angle=np.radians(field_angle), draws=0)
    pts, seg, straight, _ = read_polyline(fabrication.writers.write_template_csv(plan, tmp_path))
    b = np.array([np.cos(np.radians(field_angle)), 0.0, np.sin(np.radians(field_angle))])
    programmed = []
    for k, size in enumerate(task.space.segments):
        on = np.flatnonzero(straight & (seg == k))
        chord = pts[on[-1]] - pts[on[0]]
        d1 = np.array([chord[0], 0.0, chord[1]]) / np.hypot(*chord)
        d3 = np.cross(d1, [0.0, 1.0, 0.0])
        m = np.linalg.norm(design.magnetization[2 * k])
        programmed += [m * np.array([b @ d1, b[1], b @ d3])] * size
    scale = np.abs(design.magnetization).max()
    assert np.abs(np.array(programmed) - design.magnetization).max() / scale < 1e-9
    assert plan.round_trip < 1e-9


def circumradius(a, b, c) -> float:
    """Radius of the circle through three points (2-D)."""
    ab, bc, ca = np.linalg.norm(b - a), np.linalg.norm(c - b), np.linalg.norm(a - c)
    area = 0.5 * abs((b - a)[0] * (c - a)[1] - (b - a)[1] * (c - a)[0])
    return ab * bc * ca / (4 * area)


@pytest.mark.slow
def test_template_geometry_keeps_the_beam_length_and_rounds_corners():
    plan = fabrication.make_plan(TABLE3, table3_pso(), draws=0)
    tp = plan.template
    pieces = np.linalg.norm(np.diff(tp.points, axis=0), axis=1)
    # chords of 16-piece arcs of at most 136.5 deg are shorter than the arcs by < 1e-3
    assert pieces.sum() == pytest.approx(TABLE3.length, rel=1e-3)
    np.testing.assert_allclose(np.diff(tp.s), pieces, rtol=2e-3)
    # each fillet: the circle through its first, middle and last points gives the curvature;
    # peak strain = (thickness / 2) * curvature
    joints = 1e-3 * 1.75 * np.arange(1, 10)
    for j, s_joint in enumerate(joints):
        on = np.flatnonzero(np.abs(tp.s - s_joint) <= 0.5 * tp.fillet_length * (1 + 1e-9))
        a, b, c = tp.points[on[0]], tp.points[on[len(on) // 2]], tp.points[on[-1]]
        assert tp.s[on[-1]] - tp.s[on[0]] == pytest.approx(tp.fillet_length, rel=1e-9)
        assert 0.4375e-3 / circumradius(a, b, c) == pytest.approx(tp.strain[j], rel=1e-9)


def test_as_made_magnetization_blends_the_joint_analytically():
    """One joint turning M from 0° to 90°, fillet 0.875 mm = one element: the element before
    the joint is straight over its first half and, over its second, sees B_mag at an angle
    rising linearly from 0 to 45°; its mean direction is (1/2) [(1, 0) + (sin(π/4), 1 -
    cos(π/4)) / (π/4)]."""
    design = in_plane_design(TABLE3, [114] * 10, [0] * 5 + [90] * 5, [[0.03, 0, 0]])
    table = fabrication.segment_table(TABLE3, design)
    tp = fabrication.magnetising_template(table, fillet_length=0.875e-3)
    made = fabrication.template.as_made_magnetization(tp, table, TABLE3.structure.element_lengths())
    q = np.pi / 4
    expected = 0.5 * (np.array([1, 0, 0]) + np.array([np.sin(q), 0, 1 - np.cos(q)]) / q)
    np.testing.assert_allclose(made[9], 114e3 * expected, rtol=1e-4)
    np.testing.assert_allclose(made[10], 114e3 * expected[[2, 1, 0]], rtol=1e-4)  # mirror
    np.testing.assert_allclose(np.delete(made, [9, 10], 0), np.delete(design.magnetization,
                               [9, 10], 0), atol=1e-9 * 114e3)  # fmt: skip
    # the tangent the polyline takes at the fillet's centre is half the turn
    centre = np.flatnonzero(np.isclose(tp.s, 8.75e-3, rtol=0, atol=1e-12))[0]
    chord = tp.points[centre + 1] - tp.points[centre - 1]
    assert np.arctan2(chord[1], chord[0]) == pytest.approx(tp.tangent_angle(8.75e-3))
    assert tp.tangent_angle(8.75e-3) == pytest.approx(-np.pi / 4)


def test_as_made_error_tends_to_the_design_error_for_short_fillets():
    design = table3_pso()
    table = fabrication.segment_table(TABLE3, design)
    e0 = TABLE3.evaluate(TABLE3.space.encode(design)[None])[0]
    errors = [
        fabrication.plan.as_made_error(
            TABLE3, design, table, fabrication.magnetising_template(table, fillet_length=f)
        )
        for f in (1e-7, 0.875e-3)
    ]
    assert errors[0] == pytest.approx(e0, rel=1e-3)
    assert errors[1] > e0 + 0.02  # rounding the corners over one element costs 3 points


def test_excessive_strain_is_infeasible():
    # two segments turned by 150 deg: peak strain (t/2) * 2.618 / fillet
    task = hmenv.tasks.make("table3")
    thetas = [0, 150] * 5
    design = in_plane_design(task, [114] * 10, thetas, [[0.03, 0, 0]])
    table = fabrication.segment_table(task, design)
    tight = fabrication.magnetising_template(table, fillet_length=0.875e-3)
    assert not tight.feasible
    assert tight.peak_strain == pytest.approx(0.4375 * np.radians(150) / 0.875, rel=1e-12)
    assert any("peak strain" in p for p in tight.problems)
    loose = fabrication.magnetising_template(table, fillet_length=1.7e-3, strain_limit=0.7)
    assert loose.feasible, loose.problems


def test_a_self_crossing_template_is_infeasible():
    # tangents turning by +72 deg per segment trace a pentagon: segment 6 runs over segment 1
    task = hmenv.tasks.make("table3")
    design = in_plane_design(task, [114] * 10, -72.0 * np.arange(10), [[0.03, 0, 0]])
    tp = fabrication.magnetising_template(fabrication.segment_table(task, design), strain_limit=10)
    assert len(tp.crossings) > 0
    assert not tp.feasible
    assert tp.problems == [p for p in tp.problems if "crosses itself" in p]


def test_self_crossings_of_simple_polylines():
    figure_eight = [[0, 0], [2, 2], [2, 0], [0, 2]]
    assert fabrication.self_crossings(figure_eight).tolist() == [[0, 2]]
    zigzag = [[0, 0], [1, 1], [2, 0], [3, 1], [4, 0]]
    assert len(fabrication.self_crossings(zigzag)) == 0
    touching = [[0, 0], [2, 0], [2, 1], [1, 1], [1, 0]]  # ends on the first piece
    assert fabrication.self_crossings(touching).tolist() == [[0, 3]]


@pytest.mark.slow
def test_unmagnetised_segments_split_the_turn():
    # parabola-pso: segments 5-9 have |M| = 0 between 39.7 and 359.5 deg: 6 equal turns
    plan = fabrication.make_plan(hmenv.tasks.make("swimmer-parabola"),
                                 published_design("parabola-pso"), draws=0)  # fmt: skip
    turns = np.degrees(plan.template.turn[3:9])
    np.testing.assert_allclose(turns, (39.7 - (359.5 - 360)) / 6, rtol=1e-9)


def test_fillet_that_does_not_fit_is_refused():
    table = fabrication.segment_table(TABLE3, table3_pso())
    with pytest.raises(ValueError, match="fillet_length"):
        fabrication.magnetising_template(table, fillet_length=1.75e-3)
    with pytest.raises(ValueError, match="strain_limit"):
        fabrication.magnetising_template(table, strain_limit=0)


def test_discrete_domain_as_three_layers():
    task = hmenv.tasks.make("table2")
    values = np.array([114, -76, 0, 38, -38, 76, -114, 0, 38, 114]) * 1e3
    design = hmenv.Design(np.repeat(np.outer(values, [1, 0, 0]), 2, axis=0), [[0, 0, 0.02]])
    table = fabrication.segment_table(task, design)
    layers = fabrication.discrete_layers(task, table)
    np.testing.assert_allclose(layers.magnetization(), table.magnetization)
    assert layers.layer_magnetization == 38e3
    assert [layers.describe(s) for s in layers.signs[1]] == ["-x", "none", "-x"]
    assert [layers.describe(s) for s in layers.signs[0]] == ["+x", "+x", "+x"]
    assert (
        fabrication.discrete_layers(TABLE3, fabrication.segment_table(TABLE3, table3_pso())) is None
    )
    bad = hmenv.Design(np.repeat(np.outer(values + 5e3, [1, 0, 0]), 2, axis=0), [[0, 0, 0.02]])
    with pytest.raises(ValueError, match="not a sum of 3 layers"):
        fabrication.discrete_layers(task, fabrication.segment_table(task, bad))


def test_non_uniform_segment_is_refused():
    design = table3_pso()
    mag = design.magnetization.copy()
    mag[1] *= 0.5
    with pytest.raises(ValueError, match="segment 1"):
        fabrication.segment_table(TABLE3, hmenv.Design(mag, design.fields))


# --- derivatives and tolerances --------------------------------------------------------------


def test_twin_task_scores_the_design_as_the_task_does():
    design = table3_pso()
    twin = tolerance.continuous_twin(TABLE3, design)
    e_twin = twin.evaluate(twin.space.encode(design)[None])[0]
    e_task = TABLE3.evaluate(TABLE3.space.encode(design)[None])[0]
    assert e_twin == pytest.approx(e_task, rel=1e-12)


def test_derivatives_against_the_tasks_own_coordinates():
    """dE/dθ through the hybrid task's angle coordinate (θ = π (u + 1)), dE/d|M| by solving
    scaled designs directly: neither goes through the twin."""
    design = table3_pso()
    table = fabrication.segment_table(TABLE3, design)
    der = fabrication.error_derivatives(TABLE3, design, table)
    u = TABLE3.space.encode(design)
    h = 2e-5 / np.pi  # θ step 2e-5 rad (the library's is 1e-5 rad)
    X = np.repeat(u[None], 20, axis=0)
    for k in range(10):
        X[2 * k, 2 * k + 1] += h
        X[2 * k + 1, 2 * k + 1] -= h
    e = TABLE3.evaluate(X).reshape(10, 2)
    np.testing.assert_allclose(der.d_theta, (e[:, 0] - e[:, 1]) / (2 * np.pi * h), rtol=1e-3,
                               atol=1e-7)  # fmt: skip
    k, dm = 4, 5.0
    errors = []
    for sign in (1, -1):
        mag = design.magnetization.copy()
        mag[2 * k : 2 * k + 2] *= 1 + sign * dm / 114e3
        res = hmenv.simulate(TABLE3.structure, hmenv.Design(mag, design.fields), symmetry="planar")
        sc = hmenv.objective.score(res.nodes[None], res.converged[None], TABLE3.targets,
                                   TABLE3.length)  # fmt: skip
        errors.append(sc.error[0])
    assert der.d_magnitude[k] == pytest.approx((errors[0] - errors[1]) / (2 * dm), rel=1e-3)


@pytest.mark.slow
def test_direct_tolerance_against_re_evaluation():
    """Turning the worst segment by its tolerance (through the task's own angle coordinate)
    adds the allowed 1 percentage point, and nothing less than it does."""
    design = table3_pso()
    plan = fabrication.make_plan(TABLE3, design, draws=0)
    tol = plan.tolerances
    k = tol.worst_segment
    delta = tol.direct[k]
    u = TABLE3.space.encode(design)
    e0 = TABLE3.evaluate(u[None])[0]
    fractions = np.linspace(0.05, 1.0, 20)
    X = np.repeat(u[None], 40, axis=0)
    X[:20, 2 * k + 1] += fractions * delta / np.pi
    X[20:, 2 * k + 1] -= fractions * delta / np.pi
    rise = (TABLE3.evaluate(X) - e0).reshape(2, 20)
    assert rise[:, -1].max() == pytest.approx(tol.allowed_increase, rel=1e-3)
    assert rise[:, :-1].max() < tol.allowed_increase
    # at this optimum dE/dθ is small: the first-order tolerance is far looser
    assert tol.first_order[k] > 3 * delta


def test_first_order_tolerance_where_the_gradient_dominates():
    """Off the optimum, a small allowed increase: the first-order tolerance of the worst
    segment, applied along its gradient's sign, adds about the allowed amount."""
    design = in_plane_design(TABLE3, [114, 76, 114, 76, 114, 114, 76, 114, 114, 114],
                             [160, 225.5, 0.5, 224.0, 331.9, 215.4, 282.0, 225.3, 135.0, 100.0],
                             [[0.03, 0, 0]])  # fmt: skip
    table = fabrication.segment_table(TABLE3, design)
    der = fabrication.error_derivatives(TABLE3, design, table)
    tol = fabrication.angle_tolerances(der, allowed_increase=3e-4)
    k = tol.worst_segment
    u = TABLE3.space.encode(design)
    x = u.copy()
    x[2 * k + 1] += np.sign(der.d_theta[k]) * tol.first_order[k] / np.pi
    rise = TABLE3.evaluate(np.stack([x, u]))
    assert rise[0] - rise[1] == pytest.approx(3e-4, rel=0.02)  # 0.2°; at 0.66° (1e-3): 0.77
    assert tol.combined == pytest.approx(3e-4 / np.linalg.norm(der.d_theta))


def test_monte_carlo_at_zero_angle_error_is_the_design():
    design = table3_pso()
    table = fabrication.segment_table(TABLE3, design)
    e = fabrication.angle_monte_carlo(TABLE3, design, table, sigmas=[0.0, 0.02], draws=5)
    assert e.shape == (2, 5)
    np.testing.assert_allclose(e[0], TABLE3.evaluate(TABLE3.space.encode(design)[None])[0])
    assert np.all(e[1] != e[0])


def test_monte_carlo_of_a_beam_made_as_designed_is_the_twins():
    """Two ways to the same draws: the design's angles perturbed and re-encoded on the
    continuous twin, and the made beam's elements turned segment by segment."""
    design = table3_pso()
    table = fabrication.segment_table(TABLE3, design)
    sigmas = np.radians([2.0, 5.0])
    twin = fabrication.angle_monte_carlo(TABLE3, design, table, sigmas, draws=6, seed=4)
    made = fabrication.made_monte_carlo(
        TABLE3, design, design.magnetization, sigmas, draws=6, seed=4
    )
    np.testing.assert_allclose(made, twin, rtol=0, atol=1e-9)
    assert np.ptp(made[1]) > 1e-3  # the draws differ


# --- hmenv export ----------------------------------------------------------------------------


#: An export that blocks in its temporary folder (whose path it prints) before its first file.
BLOCKED_EXPORT = """
import sys, time
from hmenv import fabrication

def blocked(plan, folder):
    print(folder, flush=True)
    time.sleep(120)

fabrication.writers.write_segments_csv = blocked
fabrication.write_plan(None, sys.argv[1])
"""


@pytest.fixture
def table3_file(tmp_path):
    return designio.save_design(tmp_path / "t3.json", "table3", table3_pso(), agent="pso",
                                seed=7, task_overrides={"symmetry": "planar"})  # fmt: skip


@pytest.mark.slow  # a whole export, and one killed mid-way
def test_export_writes_everything(table3_file, tmp_path, capsys):
    out = tmp_path / "fab"
    assert cli.main(["export", str(table3_file), "--out", str(out), "--draws", "4"]) == 0
    printed = capsys.readouterr()
    assert "template INFEASIBLE" in printed.out and "infeasible" in printed.err
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(
        ["segments.csv", "segments.json", "summary.json", "protocol.png", "tolerance.png"]
        + [f"template-INFEASIBLE.{s}" for s in ("svg", "csv", "png")]
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["template"]["feasible"] is False
    prov = summary["provenance"]
    assert (prov["task"], prov["agent"], prov["seed"]) == ("table3", "pso", 7)
    assert prov["hmenv_version"] == hmenv.__version__
    assert prov["design_sha256"] == fabrication.design_sha256(
        "table3", {"symmetry": "planar"}, table3_pso()
    )
    assert summary["error_percent"] == pytest.approx(0.405, abs=0.01)  # README: 0.41 %
    assert summary["protocol"][0]["field_mT"] == [30.0, 0.0, 0.0]
    with open(out / "segments.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 10 and rows[0]["elements"] == "1-2"
    assert float(rows[0]["theta_M_deg"]) == pytest.approx(148.5)
    # a feasible export into the same folder replaces the infeasible template files, removes
    # the Monte Carlo figure it does not draw, and the temporary folder of an export killed
    # (kill -9) midway
    left = Path(kill_9_midway(BLOCKED_EXPORT, str(out)))
    assert left.is_dir() and left.name.startswith(".fab.export-")
    (tmp_path / f".fab.export-{os.getpid()}-x1y2").mkdir()  # a live export's: kept
    assert cli.main(["export", str(table3_file), "--out", str(out), "--draws", "0",
                     "--strain-limit", "2"]) == 0  # fmt: skip
    names = {p.name for p in out.iterdir()}
    assert {"template.svg", "template.csv", "template.png"} <= names
    assert not any("INFEASIBLE" in n for n in names) and "tolerance.png" not in names
    assert [p.name for p in tmp_path.glob(".fab.*")] == [f".fab.export-{os.getpid()}-x1y2"]


def test_design_sha256_changes_with_the_design():
    design = table3_pso()
    other = hmenv.Design(design.magnetization * (1 + 1e-15), design.fields)
    assert fabrication.design_sha256("table3", {}, design) != fabrication.design_sha256(
        "table3", {}, other
    )
    assert fabrication.design_sha256("table3", {}, design) != fabrication.design_sha256(
        "table3", {"n_elements": 20}, design
    )


@pytest.mark.parametrize(
    "change, needle",
    [
        (lambda d: d["magnetization"][3].__setitem__(0, float("nan")), "NaN"),
        (lambda d: d["magnetization"].pop(), "magnetization"),
        (lambda d: d.__setitem__("task", "table99"), "unknown task"),
    ],
)
def test_bad_design_file_is_refused_writing_nothing(table3_file, tmp_path, change, needle, capsys):
    doc = json.loads(table3_file.read_text())
    change(doc)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))  # json writes NaN as the bare NaN literal
    out = tmp_path / "never"
    assert cli.main(["export", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


@pytest.mark.slow
def test_bad_options_are_refused_writing_nothing(table3_file, tmp_path, capsys):
    out = tmp_path / "never"
    assert cli.main(["export", str(table3_file), "--out", str(out),
                     "--fillet-length", "1.75"]) == 2  # fmt: skip
    assert "fillet_length" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        cli.main(["export", str(table3_file), "--out", str(out), "--strain-limit", "-1"])
    assert exc.value.code == 2
    assert not out.exists()
    occupied = tmp_path / "a-file"
    occupied.write_text("")
    assert cli.main(["export", str(table3_file), "--out", str(occupied), "--draws", "0"]) == 2
    assert "cannot write" in capsys.readouterr().err


def test_adjoint_derivatives_match_the_finite_differences():
    from hmenv.fabrication import tolerance

    design = table3_pso()
    table = fabrication.segment_table(TABLE3, design)
    exact = tolerance.error_derivatives(TABLE3, design, table)
    assert exact.method.startswith("exact adjoint")
    fd = tolerance._difference_derivatives(TABLE3, design, table)
    scale = np.abs(fd.d_theta).max()
    np.testing.assert_allclose(exact.d_theta, fd.d_theta, rtol=0, atol=1e-4 * scale)
    scale = np.abs(fd.d_magnitude).max()
    np.testing.assert_allclose(exact.d_magnitude, fd.d_magnitude, rtol=0, atol=1e-4 * scale)
    assert exact.error == pytest.approx(fd.error, rel=1e-12)


# --- robots designed whole: one beam for every arm ------------------------------------------


@pytest.mark.parametrize(
    "robot, beam, arms",
    [("swimmer-robot-sine", "swimmer-sine", 4), ("gripper-robot-quarter", "gripper-quarter", 5)],
)
def test_a_robot_design_is_made_as_the_beam_of_its_arms(robot, beam, arms):
    whole = hmenv.tasks.make(robot)
    x = np.random.default_rng(3).uniform(-1, 1, whole.dimension)
    task, design, copies = fabrication.one_beam(whole, whole.space.decode(x))
    assert (task.name, copies) == (beam, arms) and task.symmetry == whole.symmetry
    expected = task.space.decode(x)  # the robot's design vector is its beam's
    np.testing.assert_allclose(design.magnetization, expected.magnetization, atol=1e-9)
    np.testing.assert_array_equal(design.fields, expected.fields)
    tampered = whole.space.decode(x)
    m = tampered.magnetization.copy()
    m[hmenv.tasks.case(robot).robot().arm_elements[-1, -1]] += 1e3  # the last arm's tip
    with pytest.raises(ValueError, match=r"design\.magnetization: arm \d+ of the"):
        fabrication.one_beam(whole, hmenv.Design(m, tampered.fields))


@pytest.mark.slow
def test_export_of_a_design_hmenv_wrote_for_a_robot(tmp_path, capsys):
    # was "design.magnetization: elements 1-8 of segment 1 differ" (the swimmer) and "M_y
    # must be 0" (the gripper): the segments of a robot run over its arms, each turned
    out = tmp_path / "run"
    argv = ["design", "swimmer-robot-sine", "--agent", "random", "--budget", "2", "--out", out]
    assert cli.main([str(a) for a in argv]) == 0
    code = cli.main(
        ["export", str(out / "design.json"), "--draws", "0", "--out", str(tmp_path / "f")]
    )
    printed = capsys.readouterr()
    assert code == 0, printed.err
    assert "swimmer-robot-sine: one swimmer-sine beam for each of its 4 arms" in printed.out
    summary = json.loads((tmp_path / "f" / "summary.json").read_text())
    prov = summary["provenance"]
    assert (prov["task"], prov["beam_task"], prov["copies"]) == (
        "swimmer-robot-sine",
        "swimmer-sine",
        4,
    )
    meta = designio.load_design(out / "design.json")[2]
    assert summary["error_percent"] == pytest.approx(100 * meta["error"], rel=1e-6)


def test_export_refuses_the_chiral_network_naming_the_task():
    task = hmenv.tasks.make("chiral-network")
    with pytest.raises(ValueError, match="task: chiral-network is a structure of several beams"):
        fabrication.make_plan(task, task.space.decode(np.zeros(task.dimension)), draws=0)


# --- bonded segments -------------------------------------------------------------------------


def bonded_design():
    """A table3 design of 4 distinct magnetizations (|M| kA/m, θᴹ deg) on 8 segments, with 2
    unmagnetised ones: strips (1-based) 1 1 2 - 1 3 2 - 4 1."""
    magnitude = [114, 114, 76, 0, 114, 114, 76, 0, 38, 114]
    theta = [0, 0, 90, 0, 0, 180, 90, 45, 10, 0]
    return in_plane_design(TABLE3, magnitude, theta, [[0.03, 0, 0]])


def test_strips_share_within_the_tolerance():
    m = np.array([[1e5, 0, 2e4], [1e5 * (1 + 5e-10), 0, 2e4], [1e5 * (1 + 1e-8), 0, 2e4],
                  [0, 0, 0], [-1e5, 0, 2e4], [1e5, 0, 2e4 + 1e-5]])  # fmt: skip
    assert fabrication.bonded.strips(m).tolist() == [0, 0, 1, -1, 2, 0]
    assert fabrication.bonded.strips(np.zeros((3, 3))).tolist() == [-1, -1, -1]


def test_bonding_counts_its_steps_and_magnetises_the_design():
    table = fabrication.segment_table(TABLE3, bonded_design())
    made = fabrication.bonding(table, field_angle=np.radians(400.0), field=1.2)
    assert made.strip.tolist() == [0, 0, 1, -1, 0, 2, 1, -1, 3, 0]
    assert (made.magnetising_steps, made.bonding_steps) == (4, 9)
    np.testing.assert_allclose(made.magnitude, [114e3, 76e3, 114e3, 38e3])
    np.testing.assert_allclose(np.degrees(made.theta), [0, 90, 180, 10])
    # each strip lies at B_mag's angle less its θᴹ: 40° - θᴹ, in [0, 360)
    np.testing.assert_allclose(np.degrees(made.tangent), [40, 310, 220, 30], atol=1e-12)
    assert (made.field, made.field_angle) == (1.2, pytest.approx(np.radians(40.0)))
    # B_mag in each strip's frame, times |M|, is the design: the round trip
    m = fabrication.magnetise_strips(made, table, TABLE3.structure.n_elements)
    np.testing.assert_allclose(m, bonded_design().magnetization, rtol=0, atol=1e-9)
    assert not m[6:8].any() and not m[14:16].any()  # segments 4 and 8
    with pytest.raises(ValueError, match="field"):
        fabrication.bonding(table, field=0.0)


@pytest.fixture
def quick_exports(monkeypatch):
    """Exports without the direct tolerance search (some hundred solves) and with empty
    figures, which the tests that take this fixture do not read."""
    monkeypatch.setattr(fabrication.plan, "direct_angle_tolerances", lambda *args: None)

    def empty(name):
        return lambda plan, out: atomic.write_text(Path(out) / name(plan), "")

    monkeypatch.setattr(fabrication.writers, "write_protocol_png", empty(lambda _: "protocol.png"))
    stem = fabrication.writers.template_stem
    monkeypatch.setattr(
        fabrication.writers, "write_template_png", empty(lambda p: f"{stem(p)}.png")
    )


def test_bonded_plan_refuses_the_templates_settings(quick_exports):
    design = bonded_design()
    with pytest.raises(ValueError, match="strain_limit: applies to the template process only"):
        fabrication.make_plan(TABLE3, design, process="bonded", strain_limit=0.4, draws=0)
    with pytest.raises(ValueError, match="process"):
        fabrication.make_plan(TABLE3, design, process="glue", draws=0)
    with pytest.raises(ValueError, match="no template"):
        fabrication.writers.template_stem(
            fabrication.make_plan(TABLE3, design, process="bonded", draws=0)
        )


@pytest.fixture
def bonded_file(tmp_path):
    task = hmenv.tasks.make("table3", symmetry="planar",
                            fabrication=makeable.Fabrication(process="bonded"))  # fmt: skip
    path = designio.save_design(tmp_path / "b.json", "table3", bonded_design(),
                                task_overrides={"symmetry": "planar"},
                                fabrication=task.fabrication)  # fmt: skip
    return path, task.solve(bonded_design(), record_path=False).error


def test_bonded_export_names_its_process_and_steps(bonded_file, tmp_path, capsys, quick_exports):
    path, error = bonded_file
    out = tmp_path / "fab"
    assert cli.main(["export", str(path), "--out", str(out), "--process", "template",
                     "--draws", "0"]) == 0  # fmt: skip
    template = json.loads((out / "summary.json").read_text())
    assert template["process"] == "template" and "bonded" not in template
    assert (template["template"]["magnetising_steps"], template["template"]["bonding_steps"]) == (
        1,
        0,
    )
    capsys.readouterr()
    assert cli.main(["export", str(path), "--out", str(out), "--draws", "0"]) == 0  # its own
    printed = capsys.readouterr().out
    assert "bonded: 4 magnetising step(s), 9 bonding step(s)" in printed
    assert sorted(p.name for p in out.iterdir()) == sorted(  # the template's files removed
        ["segments.csv", "segments.json", "summary.json", "protocol.png"]
    )
    summary = json.loads((out / "summary.json").read_text())
    bonded = summary["bonded"]
    assert summary["process"] == "bonded" and "template" not in summary
    assert bonded["process"] == "bonded: segments magnetised one by one and bonded end to end"
    assert (bonded["magnetising_steps"], bonded["bonding_steps"]) == (4, 9)
    assert bonded["unmagnetised_segments"] == [4, 8]
    assert bonded["as_made_error_percent"] == pytest.approx(100 * error, abs=1e-7)
    assert summary["error_percent"] == pytest.approx(100 * error, abs=1e-7)
    assert f"as made (as designed): error {100 * error:.3f} %" in printed
    steps = bonded["steps"]
    assert [s["step"] for s in steps] == list(range(1, 14))
    assert [s["segments"] for s in steps[:4]] == [[1, 2, 5, 10], [3, 7], [6], [9]]
    assert [s["strip_tangent_deg"] for s in steps[:4]] == [0.0, 270.0, 180.0, 350.0]
    assert [s["M_kA_per_m"] for s in steps[:4]] == [114.0, 76.0, 114.0, 38.0]
    assert {s["action"] for s in steps[4:]} == {"bond"}
    assert [s["segments"] for s in steps[4:6]] == [[1, 2], [2, 3]]
    assert steps[-1]["joint_s_mm"] == pytest.approx(15.75)
    with open(out / "segments.csv") as fh:
        rows = list(csv.DictReader(fh))
    steps = ["1", "1", "2", "", "1", "3", "2", "", "4", "1"]
    assert [r["magnetising_step"] for r in rows] == steps
    assert {r["template_tangent_deg"] for r in rows} == {""}


def test_bonded_export_refuses_the_templates_options(bonded_file, tmp_path, capsys):
    path, _ = bonded_file
    out = tmp_path / "never"
    for options, needle in [
        (["--strain-limit", "0.4"], "--strain-limit: applies to --process template only"),
        (["--fillet-length", "1", "--process", "bonded"], "--fillet-length: applies to"),
    ]:
        assert cli.main(["export", str(path), "--out", str(out), *options]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0], err
    with pytest.raises(SystemExit) as exc:
        cli.main(["export", str(path), "--out", str(out), "--process", "glue"])
    assert exc.value.code == 2 and "--process" in capsys.readouterr().err
    assert not out.exists()
