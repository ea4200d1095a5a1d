"""Validation against measured beams: the model beside the experiments of Zhao et al. (2019).

Simulates the two shipped series (``hmenv.measured``) at the experiment's geometry and material
with the static solver (one Design sweeping the field by continuation, each equilibrium
starting from the previous one) and the explicit solver (one field step per measured level, at
0.9 of its stable time step):

* bending: the field across the thickness;
* reversal: the field nearly antiparallel to M, turned by a tilt towards +z. The tilt is not
  known from the experiment: it is fitted, by the static solver's RMS error over the measured
  points, among the ``--tilt`` values (default 1 to 10 degrees by 0.5).

Then sizes what the ideal model leaves out (``model_limits``): the plate stiffness of the wide
strip, the beam's weight (estimates, and a planar elastica carrying its weight along the axis),
and the beam's own field.

Writes docs/validation-bending.png and docs/validation-reversal.png (measured points against
both solvers, RMS of delta/L in the legend), results/validation/errors.csv (the error at every
point) and results/validation/summary.json, and prints them. About 1 to 2 min on 2 shared
cores after compilation, of which the explicit runs take about 30 s.

    python -m experiments.validate_experiments
    python -m experiments.validate_experiments --tilt 5 --duration 1 --n-elements 40
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.integrate import solve_bvp  # noqa: E402

import hmenv  # noqa: E402
from hmenv.materials import PARTICLE_MAGNETIZATION  # noqa: E402
from hmenv.measured import MeasuredSeries, Specimen, zhao2019  # noqa: E402
from hmenv.physics.explicit import critical_time_step  # noqa: E402
from hmenv.validation import finite_array  # noqa: E402

#: Fraction of the explicit solver's stability limit used as its time step.
TIME_STEP_FRACTION = 0.9
#: Default tilts (degrees) of the reversal fit.
DEFAULT_TILTS = tuple(np.arange(1.0, 10.01, 0.5))


def static_deflection(
    series: MeasuredSeries,
    magnitudes,
    n_elements: int = 20,
    tilt: float = 0.0,
    shear_modulus: float | None = None,
) -> tuple[np.ndarray, hmenv.SimulationResult]:
    """Tip deflection over L (k,) along the field sweep ``magnitudes`` (k,) T, increasing, by
    the static solver with continuation (one Design of k field steps), and its result."""
    beam = series.specimen.beam(n_elements, shear_modulus)
    design = series.design(magnitudes, n_elements, tilt)
    res = hmenv.simulate(beam, design, record_path=False)
    if not res.all_converged:
        raise RuntimeError(f"{series.name}: static solve failed: {set(res.reason) - {''}}")
    return series.tip_deflection(res.nodes), res


def explicit_deflection(
    series: MeasuredSeries,
    magnitudes,
    n_elements: int = 20,
    tilt: float = 0.0,
    duration: float = 2.0,
) -> tuple[np.ndarray, hmenv.SimulationResult | None, float]:
    """Tip deflection over L (k,) at the field levels ``magnitudes`` (k,) T by the explicit
    solver: one step of ``duration`` s per level, from the previous level's state, at
    :data:`TIME_STEP_FRACTION` of the critical time step. Leading zero-field levels are not
    simulated (the unloaded beam is straight). Returns (deflection, result, time step in s)."""
    magnitudes = np.asarray(magnitudes, float)
    loaded = np.flatnonzero(magnitudes > 0)
    out = np.zeros(magnitudes.shape)
    if loaded.size == 0:
        return out, None, math.nan
    first = loaded[0]
    beam = series.specimen.beam(n_elements)
    design = series.design(magnitudes[first:], n_elements, tilt)
    time_step = TIME_STEP_FRACTION * critical_time_step(beam, design)
    res = hmenv.simulate(
        beam, design, solver="explicit", record_path=False,
        options=hmenv.physics.ExplicitOptions(duration=duration, time_step=time_step),
    )  # fmt: skip
    if not res.all_converged:
        raise RuntimeError(f"{series.name}: explicit solve failed: {set(res.reason) - {''}}")
    out[first:] = series.tip_deflection(res.nodes)
    return out, res, time_step


def rms(predicted, measured) -> float:
    """Root mean square of ``predicted - measured`` over all points."""
    diff = np.asarray(predicted, float) - np.asarray(measured, float)
    return float(np.sqrt(np.mean(diff**2)))


def steepest_rise(magnitudes, deflection) -> float:
    """T, the field in the middle of the sweep interval where delta/L rises fastest."""
    b = np.asarray(magnitudes, float)
    slope = np.diff(deflection) / np.diff(b)
    k = int(np.argmax(slope))
    return float(0.5 * (b[k] + b[k + 1]))


def euler_field(series: MeasuredSeries) -> float:
    """T, the field at which an exactly antiparallel field buckles the straight beam:
    q = A M B L^2 / (E I) = pi^2 / 4, the clamped-free column with the magnetic couple."""
    s = series.specimen
    return (
        math.pi**2
        / 4
        * bending_stiffness(s)
        / (s.width * s.thickness * s.magnetization * s.length**2)
    )


def first_jump(series: MeasuredSeries, rise: float = 0.25) -> tuple[float, float]:
    """(T, T): the measured interval over which delta/L first rises by more than ``rise``."""
    jumps = np.flatnonzero(np.diff(series.deflection) > rise)
    if jumps.size == 0:
        raise ValueError(f"{series.name}: delta/L never rises by more than {rise} between points")
    k = int(jumps[0])
    return float(series.field[k]), float(series.field[k + 1])


def field_reaching(magnitudes, deflection, value) -> float:
    """T, the first field of the sweep at which delta/L reaches ``value`` (linear between
    sweep points), or nan if it never does."""
    d = np.asarray(deflection, float)
    above = np.flatnonzero(d >= value)
    if above.size == 0:
        return math.nan
    k = int(above[0])
    if k == 0:
        return float(magnitudes[0])
    return float(np.interp(value, d[k - 1 : k + 1], magnitudes[k - 1 : k + 1]))


def demagnetizing_factor(a: float, b: float, c: float) -> float:
    """Magnetometric demagnetizing factor along c of a uniformly magnetized rectangular prism of
    half-sides a, b, c (m), by Aharoni's closed form (J. Appl. Phys. 83, 3432, 1998)."""
    r = math.sqrt(a * a + b * b + c * c)
    ab, bc, ac = math.hypot(a, b), math.hypot(b, c), math.hypot(a, c)
    abc = a * b * c
    terms = (
        (b * b - c * c) / (2 * b * c) * math.log((r - a) / (r + a))
        + (a * a - c * c) / (2 * a * c) * math.log((r - b) / (r + b))
        + b / (2 * c) * math.log((ab + a) / (ab - a))
        + a / (2 * c) * math.log((ab + b) / (ab - b))
        + c / (2 * a) * math.log((bc - b) / (bc + b))
        + c / (2 * b) * math.log((ac - a) / (ac + a))
        + 2 * math.atan(a * b / (c * r))
        + (a**3 + b**3 - 2 * c**3) / (3 * abc)
        + (a * a + b * b - 2 * c * c) / (3 * abc) * r
        + c / (a * b) * (ac + bc)
        - (ab**3 + bc**3 + ac**3) / (3 * abc)
    )
    return terms / math.pi


#: kg/m^3: the silicone matrix, and NdFeB, for the density of the filled composite.
SILICONE_DENSITY = 1050.0
NDFEB_DENSITY = 7600.0
#: m/s^2.
GRAVITY = 9.81


def composite_density(specimen: Specimen) -> float:
    """kg/m^3 of the silicone filled with NdFeB at the volume fraction |M| / Mp (paper Eq. 15)."""
    phi = specimen.magnetization / PARTICLE_MAGNETIZATION
    return (1.0 - phi) * SILICONE_DENSITY + phi * NDFEB_DENSITY


def bending_stiffness(specimen: Specimen) -> float:
    """N m^2, E I of bending across the thickness (E = 2 (1 + nu) G)."""
    e_mod = 2.0 * (1.0 + specimen.poisson_ratio) * specimen.shear_modulus
    return e_mod * specimen.width * specimen.thickness**3 / 12.0


def weighted_elastica(
    series: MeasuredSeries, magnitudes, tilt: float = 0.0, weight=(0.0, 0.0, 0.0), nodes: int = 101
) -> np.ndarray:
    """Tip deflection over L (k,) along the sweep ``magnitudes`` (k,) T of the planar elastica
    carrying its own weight, ``weight`` (3,) N/m per unit length in x, y, z (y unused).

    An independent model of the same beam: with theta(s) the tangent's angle from +x towards
    +z, the weight outboard of s, w (L - s), and the magnetic couple A (R M) x B give
    E I theta'' = (L - s) (w_x sin theta - w_z cos theta) + A |M| (B_x sin theta - B_z cos theta),
    theta(0) = 0, theta'(L) = 0, z' = sin theta. Solved by collocation (scipy's solve_bvp) on
    ``nodes`` points, each field from the previous solution.
    """
    s = series.specimen
    ei = bending_stiffness(s)
    g = np.asarray(weight, float) * s.length**3 / ei
    # q per tesla of field magnitude, along the field's direction
    q_unit = s.width * s.thickness * s.magnetization * s.length**2 / ei
    q_unit = q_unit * series.field_vectors([1.0], tilt)[0]
    sigma = np.linspace(0.0, 1.0, nodes)

    def solve(b, guess):
        q = b * q_unit

        def rhs(x, y):
            sn, cs = np.sin(y[0]), np.cos(y[0])
            return np.vstack([y[1], (1 - x) * (g[0] * sn - g[2] * cs) + q[0] * sn - q[2] * cs, sn])

        def ends(a, z):
            return np.array([a[0], z[1], a[2]])

        return solve_bvp(rhs, ends, sigma, guess, tol=1e-8, max_nodes=20000)

    def advance(b_from, b_to, state, depth=0):
        # Near the reversal's steep rise one field increment may be too far for collocation's
        # Newton iteration: halve it until it converges.
        sol = solve(b_to, state)
        if sol.success:
            return sol.sol(sigma)
        if depth == 8:
            raise RuntimeError(f"{series.name}: weighted elastica failed: {sol.message}")
        mid = 0.5 * (b_from + b_to)
        return advance(mid, b_to, advance(b_from, mid, state, depth + 1), depth + 1)

    state, previous, out = np.zeros((3, nodes)), 0.0, []
    for b in finite_array("magnitudes", magnitudes, (None,)):
        state = advance(previous, float(b), state)
        previous = float(b)
        out.append(float(state[2, -1]))
    return np.array(out)


def model_limits(best_tilt: float) -> dict:
    """Sizes of what the ideal rod model leaves out, for the specimen of both series.

    * weight: the small-deflection sag under the beam's weight across its thickness,
      delta/L = w L^3 / (8 E I), and the weight's clamp moment w L^2 / 2 against the magnetic
      one A M B L of the straight beam at the lowest and highest nonzero bending field, at the
      densities of the silicone (1,000 to 1,100 kg/m^3) and of the filled composite; and the
      RMS of both series with the weight along the beam axis (the beam hanging from its clamp,
      or standing on it), by :func:`weighted_elastica`, the reversal at ``best_tilt`` degrees;
    * the beam's own field mu0 N M along its axis and across its thickness (N from
      :func:`demagnetizing_factor`), against the applied fields.
    """
    bend, rev = zhao2019("bending"), zhao2019("reversal")
    s = bend.specimen
    ei, area = bending_stiffness(s), s.width * s.thickness
    b = bend.field[bend.field > 0]
    densities = (1000.0, 1100.0, composite_density(s))
    estimates = {}
    for rho in densities:
        w = rho * GRAVITY * area
        magnetic = area * s.magnetization * s.length
        estimates[f"{rho:.0f}"] = {
            "sag_across_thickness_over_L": w * s.length**3 / (8 * ei),
            "weight_to_magnetic_moment": [
                0.5 * w * s.length**2 / (magnetic * field) for field in (b.min(), b.max())
            ],
        }
    solved = {}
    for rho in (SILICONE_DENSITY, composite_density(s)):
        for orientation, sign in (("hanging", 1.0), ("standing", -1.0)):
            weight = (sign * rho * GRAVITY * area, 0.0, 0.0)
            row = {}
            for series, tilt, spacing in ((bend, 0.0, 0.5), (rev, best_tilt, 0.1)):
                fields = sweep(series, spacing)
                curve = at_measured(series, fields, weighted_elastica(series, fields, tilt, weight))
                row[series.name] = {
                    "rms": rms(curve, series.deflection),
                    "deflection": [round(float(d), 4) for d in curve],
                }
            solved[f"{rho:.0f} kg/m^3, {orientation}"] = row
    half = (s.length / 2, s.width / 2, s.thickness / 2)
    n_axis = demagnetizing_factor(half[1], half[2], half[0])
    n_thickness = demagnetizing_factor(half[0], half[1], half[2])
    mu0_m = 4e-7 * math.pi * s.magnetization
    return {
        "weight_estimates": estimates,
        "weight_along_axis": solved,
        "demagnetizing_factor_axis": n_axis,
        "demagnetizing_factor_thickness": n_thickness,
        "self_field_axis_mT": n_axis * mu0_m * 1e3,
        "self_field_thickness_mT": n_thickness * mu0_m * 1e3,
    }


def sweep(series: MeasuredSeries, spacing_mt: float) -> np.ndarray:
    """(k,) T, increasing: a field sweep from 0 past the last measured level, at most
    ``spacing_mt`` mT apart, through every measured level."""
    top = series.field.max() * 1e3
    grid = np.linspace(0.0, top, int(math.ceil(top / spacing_mt)) + 1)
    return np.union1d(grid * 1e-3, series.field)


def at_measured(series: MeasuredSeries, magnitudes, values) -> np.ndarray:
    """``values`` (k,) along the sweep ``magnitudes`` (k,) T, picked at the measured fields."""
    index = np.searchsorted(magnitudes, series.field)
    if not np.allclose(np.asarray(magnitudes)[index], series.field, rtol=0, atol=1e-12):
        raise ValueError("magnitudes: the sweep must pass through every measured field")
    return np.asarray(values)[index]


def plot(series, curves, explicit, path, title, extra=()):
    """Measured points, static curves [(B (k,) T, delta (k,), label)], explicit points."""
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for b, d, label, style in extra:
        ax.plot(b * 1e3, d, style, lw=1, label=label)
    for b, d, label in curves:
        ax.plot(b * 1e3, d, "-", color="C0", lw=1.8, label=label)
    b, d, label = explicit
    ax.plot(b * 1e3, d, "s", color="C1", ms=6, mfc="none", label=label)
    ax.plot(series.field * 1e3, series.deflection, "ko", ms=5, label="measured (Zhao et al. 2019)")
    ax.set_xlabel("applied field B (mT)")
    ax.set_ylabel("tip deflection across the beam, δ/L")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def rows_of(series, static, explicit):
    return [
        {
            "series": series.name,
            "B_mT": round(float(b) * 1e3, 3),
            "measured": float(m),
            "static": round(float(s), 5),
            "explicit": round(float(e), 5),
            "static_error": round(float(s - m), 5),
            "explicit_error": round(float(e - m), 5),
        }
        for b, m, s, e in zip(series.field, series.deflection, static, explicit, strict=True)
    ]


def write_rows(path: Path, rows) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def print_rows(rows) -> None:
    print("   B (mT)  measured    static (err)        explicit (err)")
    for r in rows:
        static = f"{r['static']:7.4f} ({r['static_error']:+.4f})"
        explicit = f"{r['explicit']:7.4f} ({r['explicit_error']:+.4f})"
        print(f"  {r['B_mT']:7.3f}  {r['measured']:8.4f}  {static}  {explicit}")


def bending(args) -> tuple[dict, list]:
    series = zhao2019("bending")
    fields = sweep(series, 0.25)
    curve, _ = static_deflection(series, fields, args.n_elements)
    static = at_measured(series, fields, curve)
    start = time.perf_counter()
    explicit, res, dt = explicit_deflection(
        series, series.field, args.n_elements, duration=args.duration
    )
    wall = time.perf_counter() - start
    fine, _ = static_deflection(series, series.field, 160)
    # A wide strip bends as a plate (plane strain): E / (1 - nu^2), i.e. G / (1 - nu^2) at the
    # same nu (4 G / 3 at nu = 0.5, E = 4 G).
    plate_g = series.specimen.shear_modulus / (1.0 - series.specimen.poisson_ratio**2)
    plate, _ = static_deflection(series, fields, args.n_elements, shear_modulus=plate_g)
    summary = {
        "static_rms": rms(static, series.deflection),
        "explicit_rms": rms(explicit, series.deflection),
        "explicit_time_step_s": dt,
        "explicit_jumped": bool(res.jumped.any()),
        "explicit_wall_s": wall,
        "static_160_rms": rms(fine, series.deflection),
        "static_vs_160_max": float(np.abs(static - fine).max()),
        "plate_stiffness_rms": rms(at_measured(series, fields, plate), series.deflection),
    }
    rows = rows_of(series, static, explicit)
    plot(
        series,
        [(fields, curve, f"static, {args.n_elements} elements: RMS {summary['static_rms']:.4f}")],
        (series.field, explicit, f"explicit: RMS {summary['explicit_rms']:.4f}"),
        args.figures / "validation-bending.png",
        "Bending: field across the thickness (L = 17.2 mm, H = 0.84 mm, |M| = 114 kA/m)",
    )
    return summary, rows


def reversal(args) -> tuple[dict, list]:
    series = zhao2019("reversal")
    fields = sweep(series, 0.02)
    fits = {}
    for tilt in args.tilt:
        curve, res = static_deflection(series, fields, args.n_elements, tilt)
        fits[float(tilt)] = (rms(at_measured(series, fields, curve), series.deflection), curve, res)
    best = min(fits, key=lambda t: fits[t][0])
    best_rms, curve, res = fits[best]
    static = at_measured(series, fields, curve)
    start = time.perf_counter()
    explicit, res_x, dt = explicit_deflection(
        series, series.field, args.n_elements, best, args.duration
    )
    wall = time.perf_counter() - start
    jump_low, jump_high = first_jump(series)
    fine, _ = static_deflection(series, series.field, 160, best)
    summary = {
        "tilts_deg": {f"{t:g}": round(fits[t][0], 5) for t in fits},
        "deflection_per_tilt": {
            f"{t:g}": [round(float(d), 4) for d in at_measured(series, fields, fits[t][1])]
            for t in fits
        },
        "best_tilt_deg": best,
        "static_rms": best_rms,
        "explicit_rms": rms(explicit, series.deflection),
        "explicit_time_step_s": dt,
        "explicit_wall_s": wall,
        "static_vs_160_max": float(np.abs(static - fine).max()),
        "static_jumped_any_tilt": any(bool(f[2].jumped.any()) for f in fits.values()),
        "explicit_jumped_steps_mT": [
            round(float(b) * 1e3, 3)
            for b, j in zip(series.field[-res_x.n_steps :], res_x.jumped, strict=True)
            if j
        ],
        "static_steepest_rise_mT": steepest_rise(fields, curve) * 1e3,
        "static_field_reaching_0.1_and_0.5_mT": [
            field_reaching(fields, curve, d) * 1e3 for d in (0.1, 0.5)
        ],
        "euler_field_mT": euler_field(series) * 1e3,
        "measured_jump_mT": [jump_low * 1e3, jump_high * 1e3],
        "static_field_reaching_measured_jump_deflection_mT": field_reaching(
            fields, curve, series.deflection[np.searchsorted(series.field, jump_high)]
        )
        * 1e3,
        "rms_without_first_post_jump_point": rms(
            np.delete(static, np.searchsorted(series.field, jump_high)),
            np.delete(series.deflection, np.searchsorted(series.field, jump_high)),
        ),
    }
    rows = rows_of(series, static, explicit)
    extra = [
        (fields, fits[t][1], f"static, tilt {t:g}°: RMS {fits[t][0]:.4f}", style)
        for t, style in ((min(fits), ":"), (max(fits), "-."))
        if t != best
    ]
    plot(
        series,
        [(fields, curve, f"static, tilt {best:g}° (fitted): RMS {best_rms:.4f}")],
        (series.field, explicit, f"explicit, tilt {best:g}°: RMS {summary['explicit_rms']:.4f}"),
        args.figures / "validation-reversal.png",
        "Reversal: field nearly antiparallel to M, tilted towards +z",
        extra,
    )
    return summary, rows


def print_limits(limits: dict) -> None:
    print("\nlimits of the model (estimates):")
    for rho, e in limits["weight_estimates"].items():
        low, high = e["weight_to_magnetic_moment"]
        sag = e["sag_across_thickness_over_L"]
        print(
            f"  weight at {rho} kg/m^3: sag across the thickness {sag:.3f} L; clamp moment"
            f" {low:.3f} (lowest field) to {high:.4f} (highest) of the magnetic one"
        )
    print("  weight along the axis (weighted elastica), RMS of delta/L:")
    for case, row in limits["weight_along_axis"].items():
        cells = ", ".join(f"{name} {r['rms']:.4f}" for name, r in row.items())
        print(f"    {case}: {cells}")
    axis, across = limits["self_field_axis_mT"], limits["self_field_thickness_mT"]
    print(
        f"  own field mu0 N M: {axis:.1f} mT along the axis (N = "
        f"{limits['demagnetizing_factor_axis']:.3f}), {across:.0f} mT across the thickness "
        f"(N = {limits['demagnetizing_factor_thickness']:.3f})"
    )


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose mistakes are one line on stderr, exit code 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def parse(argv):
    parser = OneLineParser(
        prog="python -m experiments.validate_experiments", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--n-elements", type=int, default=20, help="elements (default 20)")
    parser.add_argument(
        "--tilt", type=float, nargs="+", default=list(DEFAULT_TILTS),
        help="reversal field tilt(s), degrees from antiparallel towards +z; the best fit is kept",
    )  # fmt: skip
    parser.add_argument(
        "--duration", type=float, default=2.0, help="explicit: s per field level (default 2)"
    )
    parser.add_argument("--out", type=Path, default=Path("results/validation"))
    parser.add_argument("--figures", type=Path, default=Path("docs"))
    args = parser.parse_args(argv)
    if args.n_elements < 1:
        parser.error("--n-elements: must be at least 1")
    if not all(math.isfinite(t) and 0 < t < 90 for t in args.tilt):
        parser.error("--tilt: each tilt must lie in (0, 90) degrees")
    if not (math.isfinite(args.duration) and args.duration > 0):
        parser.error("--duration: must be positive")
    return args


def main(argv=None):
    args = parse(sys.argv[1:] if argv is None else argv)
    summary = {"n_elements": args.n_elements, "explicit_duration_s": args.duration}
    all_rows = []
    for name, run in (("bending", bending), ("reversal", reversal)):
        result, rows = run(args)
        summary[name] = result
        all_rows += rows
        write_rows(args.out / "errors.csv", all_rows)
        (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        print(f"\n{name}:")
        print_rows(rows)
        print(json.dumps(result, indent=2))
    summary["limits"] = model_limits(summary["reversal"]["best_tilt_deg"])
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print_limits(summary["limits"])


if __name__ == "__main__":
    main()
