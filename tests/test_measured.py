"""The model against measured beams (Zhao et al. 2019, hmenv/data), and the data loader.

The measurements are read from the shipped CSV files by hmenv.measured; no measured number is
written in this file.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from experiments.validate_experiments import (
    demagnetizing_factor,
    explicit_deflection,
    first_jump,
    rms,
    static_deflection,
    weighted_elastica,
)
from hmenv.measured import ZHAO2019_SERIES, read_points, zhao2019

#: The acceptance threshold of the bending series (RMS of delta/L over all measured points).
BENDING_RMS = 0.03


@pytest.fixture(scope="module")
def bending():
    return zhao2019("bending")


@pytest.mark.parametrize("name", sorted(ZHAO2019_SERIES))
def test_shipped_series_load_as_increasing_field_sweeps_from_zero(name):
    series = zhao2019(name)
    assert series.field.shape == series.deflection.shape and series.field.size >= 7
    assert series.field[0] == 0.0 and np.all(np.diff(series.field) > 0)
    assert abs(series.deflection[0]) < 0.01 and np.all(np.abs(series.deflection) < 1)


def test_static_solver_matches_the_measured_bending_series(bending):
    deflection, res = static_deflection(bending, bending.field, 20)
    assert not res.jumped.any() and res.stable.all()
    assert rms(deflection, bending.deflection) <= BENDING_RMS


@pytest.mark.slow
def test_explicit_solver_matches_the_measured_bending_series(bending):
    # About 15 s: 12 levels of 2 s (the paper's step) at 0.9 of the stable time step.
    deflection, res, time_step = explicit_deflection(bending, bending.field, 20, duration=2.0)
    assert res.all_converged and not res.jumped.any()
    assert time_step < 1e-5  # the 5 mm wide strip's limit is below the paper's 1e-5 s
    assert rms(deflection, bending.deflection) <= BENDING_RMS
    static, _ = static_deflection(bending, bending.field, 20)
    assert np.abs(deflection - static).max() < 2e-3


def test_reversal_after_the_snap_matches_at_the_fitted_tilt():
    # The tilt (1 degree) is the fit of experiments.validate_experiments. Away from the
    # steep rise, the model follows the turning-over beam; it has no limit point.
    series = zhao2019("reversal")
    deflection, res = static_deflection(series, series.field, 20, tilt=1.0)
    assert not res.jumped.any() and res.stable.all()
    _, snapped = first_jump(series)
    after = series.field > snapped
    assert after.sum() >= 4
    assert rms(deflection[after], series.deflection[after]) <= BENDING_RMS


@pytest.mark.parametrize(
    ("name", "n_elements", "tilt"), [("bending", 20, 0.0), ("reversal", 40, 1.0)]
)
def test_mesh_converged_answer_is_within_1e3_of_160_elements(name, n_elements, tilt):
    # The reversal, steeper near its rise, needs 40 elements (20 give 1.3e-3).
    series = zhao2019(name)
    coarse, _ = static_deflection(series, series.field, n_elements, tilt)
    fine, _ = static_deflection(series, series.field, 160, tilt)
    assert np.abs(coarse - fine).max() < 1e-3


def test_weightless_elastica_agrees_with_the_rod_solver(bending):
    # Two independent models of the beam: collocation of the planar ODE and the rod elements.
    ode = weighted_elastica(bending, bending.field)
    rod, _ = static_deflection(bending, bending.field, 160)
    assert np.abs(ode - rod).max() < 1e-4


def test_elastica_sags_under_a_small_weight_as_the_linear_cantilever(bending):
    s = bending.specimen
    ei = 3 * s.shear_modulus * s.width * s.thickness**3 / 12
    w = 1e-3 * ei / s.length**3  # w L^3 / (E I) = 1e-3: linear
    sag = weighted_elastica(bending, [0.0], weight=(0.0, 0.0, -w))[0]
    assert sag == pytest.approx(-1e-3 / 8, rel=1e-3)  # w L^4 / (8 E I), over L


def test_demagnetizing_factors_of_a_prism_sum_to_one():
    assert demagnetizing_factor(1.0, 1.0, 1.0) == pytest.approx(1 / 3, abs=1e-12)
    a, b, c = 2.5, 0.42, 8.6
    total = demagnetizing_factor(b, c, a) + demagnetizing_factor(c, a, b)
    total += demagnetizing_factor(a, b, c)
    assert total == pytest.approx(1.0, abs=1e-10)


# --- the loader's errors on malformed copies of a shipped file ------------------------------


def _copy(tmp_path, edit):
    """A copy of the shipped bending file after ``edit(lines)``; returns (path, line numbers
    (1-based) of the header and of the first data row)."""
    lines = Path(zhao2019("bending").source).read_text().splitlines()
    header = next(i for i, line in enumerate(lines) if not line.startswith("#"))
    edit(lines, header)
    path = tmp_path / "malformed.csv"
    path.write_text("\n".join(lines) + "\n")
    return path, header + 1


def _assert_names(exc, path, line):
    message = str(exc.value)
    assert "\n" not in message
    assert str(path) in message
    assert re.search(rf"\bline {line}\b", message), message


def test_a_missing_column_names_the_file_and_the_header_line(tmp_path):
    def rename(lines, header):
        lines[header] = lines[header].replace("deflection_over_L", "deflection")

    path, line = _copy(tmp_path, rename)
    with pytest.raises(ValueError, match="deflection_over_L") as exc:
        read_points(path)
    _assert_names(exc, path, line)


@pytest.mark.parametrize("entry", ["0.5x", "", "nan", "inf"])
def test_a_non_numeric_entry_names_the_file_and_its_line(tmp_path, entry):
    def spoil(lines, header):
        field, _ = lines[header + 3].split(",")
        lines[header + 3] = f"{field},{entry}"

    path, header_line = _copy(tmp_path, spoil)
    with pytest.raises(ValueError, match="is not a finite number") as exc:
        read_points(path)
    _assert_names(exc, path, header_line + 3)


def test_a_short_row_names_the_file_and_its_line(tmp_path):
    def cut(lines, header):
        lines[header + 2] = lines[header + 2].split(",")[0]

    path, header_line = _copy(tmp_path, cut)
    with pytest.raises(ValueError) as exc:
        read_points(path)
    _assert_names(exc, path, header_line + 2)


def test_the_loader_reads_a_well_formed_copy_like_the_shipped_file(tmp_path, bending):
    path, _ = _copy(tmp_path, lambda lines, header: None)
    field_mt, deflection = read_points(path)
    assert np.array_equal(field_mt * 1e-3, bending.field)
    assert np.array_equal(deflection, bending.deflection)
