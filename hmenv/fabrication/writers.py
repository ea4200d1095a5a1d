"""Writers of a fabrication :class:`~hmenv.fabrication.plan.Plan`: tables (CSV, JSON), the
template (SVG at 1:1 scale in mm, polyline CSV, PNG; the template process only), the protocol
and tolerance figures, and the JSON summary. Each takes the plan and a directory and returns
the path it wrote."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from .. import atomic
from .plan import Plan
from .template import Template

#: Columns of the per-segment table (elements 1-based and inclusive; angles in degrees).
SEGMENT_COLUMNS = (
    "segment",
    "elements",
    "s_start_mm",
    "s_end_mm",
    "M_kA_per_m",
    "theta_M_deg",
    "phi",
    "G_eq15_kPa",
    "G_model_kPa",
    "magnetising_step",
    "template_tangent_deg",
    "dE_dtheta_pp_per_deg",
    "dE_dM_pp_per_kA_per_m",
    "tol_theta_first_order_deg",
    "tol_theta_direct_deg",
    "layers",
)
_PP_PER_DEG = 100.0 * np.pi / 180.0  # dE/dθ (1/rad) -> percentage points per degree
#: How each process makes the beam, as the summary names it.
PROCESS_DESCRIPTIONS = {
    "template": "template: the beam bent into it, magnetised by one uniform field",
    "bonded": "bonded: segments magnetised one by one and bonded end to end",
}


def _number(value, digits=6):
    """A finite float rounded to ``digits`` significant figures, or None (inf, NaN)."""
    value = float(value)
    return float(f"{value + 0.0:.{digits}g}") if np.isfinite(value) else None


def _template(plan: Plan) -> Template:
    """The plan's template; ValueError for a process without one."""
    if plan.template is None:
        raise ValueError(f"the {plan.fabrication.process} process has no template")
    return plan.template


def template_stem(plan: Plan) -> str:
    """``template`` or, for an infeasible template, ``template-INFEASIBLE``."""
    return "template" if _template(plan).feasible else "template-INFEASIBLE"


def segment_rows(plan: Plan) -> list[dict]:
    """One dict per segment, keyed by :data:`SEGMENT_COLUMNS` (None: not defined)."""
    t, tol, der = plan.table, plan.tolerances, plan.derivatives
    tangent = np.full(t.n_segments, np.nan) if plan.template is None else plan.template.tangent
    step = plan.magnetising_step
    rows = []
    for k in range(t.n_segments):
        a, b = t.elements[k]
        layers = None
        if plan.layers is not None:
            layers = " ".join(plan.layers.describe(int(s)) for s in plan.layers.signs[k])
        direct = None if tol.direct is None else tol.direct[k]
        rows.append(
            {
                "segment": k + 1,
                "elements": f"{a + 1}-{b}",
                "s_start_mm": _number(1e3 * t.s_start[k]),
                "s_end_mm": _number(1e3 * t.s_end[k]),
                "M_kA_per_m": _number(t.magnitude[k] / 1e3),
                "theta_M_deg": _number(np.degrees(t.theta[k])),
                "phi": _number(t.phi[k]),
                "G_eq15_kPa": _number(t.g_eq15[k] / 1e3),
                "G_model_kPa": _number(t.g_model[k] / 1e3),
                "magnetising_step": int(step[k]) + 1 if step[k] >= 0 else None,
                "template_tangent_deg": _number(np.degrees(tangent[k])),
                "dE_dtheta_pp_per_deg": _number(der.d_theta[k] * _PP_PER_DEG, 4),
                "dE_dM_pp_per_kA_per_m": _number(100e3 * der.d_magnitude[k], 4),
                "tol_theta_first_order_deg": _number(np.degrees(tol.first_order[k]), 4),
                "tol_theta_direct_deg": None if direct is None else _number(np.degrees(direct), 4),
                "layers": layers,
            }
        )
    return rows


def write_segments_csv(plan: Plan, out: Path) -> Path:
    path = Path(out) / "segments.csv"
    with atomic.replacing(path) as tmp, tmp.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, SEGMENT_COLUMNS)
        writer.writeheader()
        for row in segment_rows(plan):
            writer.writerow({k: "" if v is None else v for k, v in row.items()})
    return path


def write_segments_json(plan: Plan, out: Path) -> Path:
    path = Path(out) / "segments.json"
    doc = {
        "columns": list(SEGMENT_COLUMNS),
        "notes": {
            "theta_M_deg": "from +x towards +z; null where |M| = 0",
            "phi": "particle volume fraction |M| / Mp, Mp = 513 kA/m",
            "G_eq15_kPa": "Eq. 15: G0 exp(2.5 phi / (1 - 3.5 phi)), G0 = 137 kPa",
            "G_model_kPa": "the shear modulus the design was solved with",
            "magnetising_step": "the step (1-based) that magnetises the segment: the template's "
            "one, or the strip it is cut from (bonded); null where |M| = 0",
            "template_tangent_deg": "the tangent of the segment's straight part in the template; "
            "null for a bonded beam",
            "tol_theta": "angle error of that segment alone that adds the allowed increase; "
            "null: none found (or |M| = 0)",
            "layers": "discrete domain only: magnetising direction of layers 1-3 from -z up",
        },
        "allowed_increase_pp": 100 * plan.tolerances.allowed_increase,
        "segments": segment_rows(plan),
    }
    atomic.write_text(path, json.dumps(doc, indent=1, allow_nan=False) + "\n")
    return path


def write_template_csv(plan: Plan, out: Path) -> Path:
    """Polyline points: arc length, x, z (mm, full precision), segment (1-based) and
    straight/fillet."""
    tp = _template(plan)
    path = Path(out) / f"{template_stem(plan)}.csv"
    with atomic.replacing(path) as tmp, tmp.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["s_mm", "x_mm", "z_mm", "segment", "part"])
        for s, (x, z), k, straight in zip(tp.s, tp.points, tp.segment, tp.straight, strict=True):
            part = "straight" if straight else "fillet"
            # shortest round-trip floats: the in-silico magnetisation of the file is exact
            writer.writerow([repr(float(1e3 * v) + 0.0) for v in (s, x, z)] + [k + 1, part])
    return path


def _status(plan: Plan) -> str:
    tp = _template(plan)
    head = "feasible" if tp.feasible else "INFEASIBLE"
    return (
        f"{head}: peak strain {tp.peak_strain:.3g} (limit {tp.strain_limit:g}), fillet "
        f"{1e3 * tp.fillet_length:.3g} mm, B_mag {tp.field:g} T at "
        f"{np.degrees(tp.field_angle):.4g}°"
    )


def write_template_svg(plan: Plan, out: Path) -> Path:
    """The template at 1:1 scale (mm; z up): the beam as a stroke of its thickness, joints
    marked (red above the strain limit), the B_mag direction and the feasibility."""
    tp = _template(plan)
    pts = 1e3 * tp.points * np.array([1.0, -1.0])  # SVG's y points down
    thick = 1e3 * float(plan.table.thickness.max())
    margin = 3.0 + thick
    lo = pts.min(axis=0) - margin
    size = pts.max(axis=0) - pts.min(axis=0) + 2 * margin + np.array([0.0, 8.0])
    path_d = "M " + " L ".join(f"{x:.5f},{y:.5f}" for x, y in pts)
    colour = "black" if tp.feasible else "red"
    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{size[0]:.3f}mm" '
        f'height="{size[1]:.3f}mm" viewBox="{lo[0]:.3f} {lo[1] - 8:.3f} {size[0]:.3f} '
        f'{size[1]:.3f}">',
        f"<title>magnetising template, {plan.task.name}: {_status(plan)}</title>",
        f'<text x="{lo[0] + 0.5:.3f}" y="{lo[1] - 5:.3f}" font-size="1.6" fill="{colour}">'
        f"{plan.task.name} template, {_status(plan)}</text>",
        f'<path d="{path_d}" fill="none" stroke="#bbbbbb" stroke-width="{thick:.4f}" '
        'stroke-linejoin="round"/>',
        f'<path d="{path_d}" fill="none" stroke="black" stroke-width="0.05"/>',
    ]
    joints = np.flatnonzero(np.diff(tp.segment)) + 1
    for j, p in enumerate(joints):
        c = "red" if tp.strain[j] > tp.strain_limit else "blue"
        x, y = pts[p]
        parts.append(f'<circle cx="{x:.4f}" cy="{y:.4f}" r="0.25" fill="{c}"/>')
    start = lo + np.array([1.0, -2.0])
    b = 4.0 * np.array([np.cos(tp.field_angle), -np.sin(tp.field_angle)])
    parts.append(
        f'<line x1="{start[0]:.3f}" y1="{start[1]:.3f}" x2="{start[0] + b[0]:.3f}" '
        f'y2="{start[1] + b[1]:.3f}" stroke="#1f77b4" stroke-width="0.2"/>'
    )
    parts.append(
        f'<text x="{start[0] + b[0] + 0.5:.3f}" y="{start[1] + b[1]:.3f}" font-size="1.2">'
        f"B_mag</text></svg>"
    )
    path = Path(out) / f"{template_stem(plan)}.svg"
    atomic.write_text(path, "\n".join(parts) + "\n")
    return path


def _figure(width, height):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _arrow(ax, centre, vector) -> None:
    """A black arrow of ``vector`` (mm) centred on ``centre`` (mm)."""
    tail = np.asarray(centre) - 0.5 * np.asarray(vector)
    ax.arrow(*tail, *vector, width=0.05, head_width=0.3, color="k", length_includes_head=True)


def template_figure(plan: Plan):
    """A matplotlib Figure: the straight beam with its M arrows (above), and the template with
    the same arrows turned into it, all along B_mag, joints labelled with their peak strain
    (red above the limit)."""
    tp, t = _template(plan), plan.table
    fig = _figure(8.0, 6.4)
    straight_ax, template_ax = fig.subplots(2, 1, height_ratios=[1, 3])
    mid = 1e3 * 0.5 * (t.s_start + t.s_end)
    scale = 0.8 * 1e3 * float(t.lengths.min()) / max(float(t.magnitude.max()), 1.0)
    for k in range(t.n_segments):
        straight_ax.plot(
            1e3 * np.array([t.s_start[k], t.s_end[k]]), [0, 0], lw=3, color=f"C{k % 10}"
        )
        if t.magnitude[k] > 0:
            u = scale * t.magnitude[k] * np.array([np.cos(t.theta[k]), np.sin(t.theta[k])])
            _arrow(straight_ax, (mid[k], 0.0), u)
    straight_ax.set(title="design: M per segment, straight beam", xlabel="x (mm)", ylabel="z (mm)")
    straight_ax.set_aspect("equal", adjustable="datalim")
    pts = 1e3 * tp.points
    for k in range(t.n_segments):
        sel = tp.segment == k
        template_ax.plot(pts[sel, 0], pts[sel, 1], lw=3, color=f"C{k % 10}")
    b = np.array([np.cos(tp.field_angle), np.sin(tp.field_angle)])
    for k in map(int, np.flatnonzero(t.magnitude > 0)):
        centre = [np.interp(mid[k], 1e3 * tp.s, pts[:, i]) for i in range(2)]
        _arrow(template_ax, centre, scale * t.magnitude[k] * b)
    joints = np.flatnonzero(np.diff(tp.segment)) + 1
    bad = tp.strain > tp.strain_limit
    template_ax.scatter(*pts[joints].T, c=np.where(bad, "red", "tab:blue"), zorder=3, s=18)
    for j, p in enumerate(joints):
        colour = "red" if bad[j] else "0.2"
        template_ax.annotate(
            f"{tp.strain[j]:.2f}", pts[p], xytext=(4, 4), textcoords="offset points",
            fontsize=7, color=colour,
        )  # fmt: skip
    template_ax.plot(*pts[0], "ks", ms=5)
    template_ax.annotate("s = 0", pts[0], xytext=(5, -10), textcoords="offset points", fontsize=7)
    template_ax.set(xlabel="x (mm)", ylabel="z (mm)")
    template_ax.set_aspect("equal", adjustable="datalim")
    template_ax.set_title(
        "template: the same M, all along B_mag (joints: peak strain)\n" + _status(plan),
        fontsize=9,
        color="k" if tp.feasible else "red",
    )
    fig.suptitle(f"{plan.task.name}: magnetising template", fontsize=10)
    return fig


def write_template_png(plan: Plan, out: Path) -> Path:
    path = Path(out) / f"{template_stem(plan)}.png"
    return atomic.savefig(template_figure(plan), path)


def write_protocol_png(plan: Plan, out: Path) -> Path:
    """The predicted shape at each field step: the figure ``hmenv design`` writes."""
    from ..plotting import write_shapes_png

    return write_shapes_png(Path(out) / "protocol.png", plan.task, plan.step_info)


def tolerance_figure(plan: Plan):
    """A matplotlib Figure: Monte Carlo errors against the angle error σ (box per σ), with
    the design's error and the allowed increase."""
    fig = _figure(5.0, 3.6)
    ax = fig.subplots()
    deg = np.degrees(plan.sigmas)
    e0 = 100 * plan.derivatives.error
    ax.boxplot(100 * plan.mc_errors.T, positions=deg, widths=0.35 * np.min(np.diff(deg), initial=2))
    ax.axhline(e0, color="tab:green", lw=1, label=f"design: {e0:.2f} %")
    limit = e0 + 100 * plan.tolerances.allowed_increase
    ax.axhline(limit, color="tab:red", ls="--", lw=1, label=f"allowed: {limit:.2f} %")
    means = 100 * plan.mc_errors.mean(axis=1)
    ax.plot(deg, means, "o-", color="tab:blue", ms=4, label="mean")
    ax.set(xlabel="angle error σ on every segment (deg)", ylabel="error (Eq. 17, %)")
    ax.set_xticks(deg, [f"{d:g}" for d in deg])
    ax.set_xlim(0, deg.max() * 1.15)
    ax.legend(fontsize=7)
    ax.set_title(
        f"{plan.task.name}: {plan.mc_errors.shape[1]} draws of N(0, σ²) per segment",
        fontsize=9,
    )
    return fig


def write_tolerance_png(plan: Plan, out: Path) -> Path:
    path = Path(out) / "tolerance.png"
    return atomic.savefig(tolerance_figure(plan), path)


def template_summary(plan: Plan) -> dict:
    """The summary's ``template``: its feasibility, strains, field, round trip, as-made error."""
    tp = _template(plan)
    return {
        "process": PROCESS_DESCRIPTIONS["template"],
        "magnetising_steps": plan.magnetising_steps,
        "bonding_steps": plan.bonding_steps,
        "feasible": tp.feasible,
        "problems": tp.problems,
        "peak_strain": tp.peak_strain,
        "strain_limit": tp.strain_limit,
        "joint_strain": tp.strain.tolist(),
        "joint_turn_deg": np.degrees(tp.turn).tolist(),
        "fillet_length_mm": 1e3 * tp.fillet_length,
        "shortest_feasible_fillet_mm": 1e3 * tp.shortest_feasible_fillet,
        "self_crossings": len(tp.crossings),
        "field_T": tp.field,
        "field_angle_deg": float(np.degrees(tp.field_angle)),
        "round_trip_relative_error": plan.round_trip,
        "as_made_error_percent": 100 * plan.as_made_error,
        "fillet_tradeoff": plan.fillet_tradeoff,
    }


def bonding_protocol(plan: Plan) -> list[dict]:
    """The bonded process's steps in order: each strip magnetised (its segments, 1-based; its
    M; its axis in the fixture, from +x towards +z, B_mag at the field angle), then the
    segments bonded one after another from the clamp."""
    b = plan.bonding
    if b is None:
        raise ValueError(f"the {plan.fabrication.process} process bonds no segments")
    steps = [
        {
            "action": "magnetise",
            "strip": i + 1,
            "segments": (b.segments(i) + 1).tolist(),
            "M_kA_per_m": _number(b.magnitude[i] / 1e3),
            "theta_M_deg": _number(np.degrees(b.theta[i])),
            "strip_tangent_deg": _number(np.degrees(b.tangent[i])),
            "field_T": b.field,
        }
        for i in range(b.magnetising_steps)
    ]
    steps += [
        {"action": "bond", "segments": [j + 1, j + 2], "joint_s_mm": _number(1e3 * s)}
        for j, s in enumerate(plan.table.s_end[:-1])
    ]
    return [{"step": k + 1, **step} for k, step in enumerate(steps)]


def bonded_summary(plan: Plan) -> dict:
    """The summary's ``bonded``: its counts of steps, field, round trip, as-made error and
    the ordered steps (:func:`bonding_protocol`)."""
    return {
        "process": PROCESS_DESCRIPTIONS["bonded"],
        "magnetising_steps": plan.magnetising_steps,
        "bonding_steps": plan.bonding_steps,
        "unmagnetised_segments": (np.flatnonzero(plan.magnetising_step < 0) + 1).tolist(),
        "field_T": plan.fabrication.field,
        "field_angle_deg": float(np.degrees(plan.fabrication.field_angle)),
        "round_trip_relative_error": plan.round_trip,
        "as_made_error_percent": 100 * plan.as_made_error,
        "steps": bonding_protocol(plan),
    }


def summary(plan: Plan) -> dict:
    """The JSON-able summary: provenance, the process (``template`` or ``bonded``: its steps,
    round trip and as-made error), tolerances, protocol."""
    tol = plan.tolerances
    direct = tol.direct
    mc = {
        "distribution": "normal N(0, sigma^2), independent on every segment's theta_M",
        "sigma_deg": np.degrees(plan.sigmas).tolist(),
        "draws": int(plan.mc_errors.shape[1]) if plan.mc_errors.size else 0,
        "mean_error_percent": (100 * plan.mc_errors.mean(axis=1)).tolist()
        if plan.mc_errors.size
        else [],
        "p90_error_percent": (100 * np.percentile(plan.mc_errors, 90, axis=1)).tolist()
        if plan.mc_errors.size
        else [],
    }
    process = plan.fabrication.process
    return {
        "format": "hmenv-fabrication",
        "version": 1,
        "provenance": plan.provenance,
        "error_percent": 100 * plan.derivatives.error,
        "process": process,
        process: template_summary(plan) if process == "template" else bonded_summary(plan),
        "tolerances": {
            "allowed_increase_pp": 100 * tol.allowed_increase,
            "derivatives": plan.derivatives.method,
            "combined_first_order_deg": _number(np.degrees(tol.combined), 4),
            "combined_rule": "sigma = dE / sqrt(sum_i (dE/dtheta_i)^2): independent errors of "
            "a common standard deviation, first order",
            "worst_segment": tol.worst_segment + 1,
            "worst_segment_tolerance_deg": _number(
                np.degrees((tol.first_order if direct is None else direct)[tol.worst_segment]), 4
            ),
            "monte_carlo": mc,
        },
        "protocol": plan.protocol,
    }


def write_summary(plan: Plan, out: Path, files: dict) -> Path:
    path = Path(out) / "summary.json"
    doc = {**summary(plan), "files": {k: Path(v).name for k, v in files.items()}}
    atomic.write_text(path, json.dumps(doc, indent=1, allow_nan=False) + "\n")
    return path
