"""From design to fabricated beam: a magnetising template or bonded strips, a printing plan and
tolerances.

:func:`export` writes, for one beam design (``hmenv export DESIGN.json --out DIR``; of a
robot designed whole, the beam that each of its arms carries, :func:`one_beam`), made by one
of two processes (:class:`hmenv.makeable.Fabrication`: ``"template"``, the default, or
``"bonded"``):

- ``segments.csv`` / ``segments.json``: per segment, its arc-length interval, |M|, θᴹ, the
  particle fraction φ = |M| / Mp and the shear modulus Eq. 15 gives at φ, its magnetising step,
  the template tangent, dE/dθᴹ, dE/d|M| and the angle tolerances (:mod:`.tolerance`); for the
  discrete domain the magnetising direction of each of its 3 layers (:mod:`.segments`);
- the template process only: ``template.svg`` (1:1, mm), ``template.csv`` (polyline) and
  ``template.png``: the curve the beam is bent into so that one uniform field magnetises every
  segment (:mod:`.template`); an infeasible template is written as ``template-INFEASIBLE.*``
  and flagged in the summary (a bonded beam has no template: its strips and ordered steps are
  in the summary, :mod:`.bonded`);
- ``protocol.png``: the predicted shape at each field step;
- ``tolerance.png``: the Monte Carlo of error against angle error;
- ``summary.json``: provenance (task, overrides, agent, seed, hmenv version, the design's
  sha256), the process (its counts of magnetising and bonding steps; the template's
  feasibility; the bonded steps in order), the round trip, the as-made error, tolerances and
  the field protocol.

Everything is computed first (:func:`make_plan`: bad input raises ValueError before any file
exists), written into a temporary folder next to ``out`` (``.OUT.export-PID-XXXX``) and then
moved into place; such a folder left by a killed export is removed by the next export to the
same ``out``.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from ..design import Design
from ..folderlock import left_by_the_dead
from ..makeable import self_crossings
from ..tasks import Task
from . import writers
from .bonded import Bonding, bonding, magnetise_strips
from .plan import Plan, design_sha256, make_plan
from .segments import Layers, SegmentTable, discrete_layers, one_beam, segment_table
from .template import Template, magnetise, magnetising_template
from .tolerance import (
    Derivatives,
    Tolerances,
    angle_monte_carlo,
    angle_tolerances,
    direct_angle_tolerances,
    error_derivatives,
    made_monte_carlo,
)

__all__ = [
    "Bonding",
    "Derivatives",
    "Layers",
    "Plan",
    "SegmentTable",
    "Template",
    "Tolerances",
    "angle_monte_carlo",
    "angle_tolerances",
    "bonding",
    "design_sha256",
    "direct_angle_tolerances",
    "discrete_layers",
    "error_derivatives",
    "made_monte_carlo",
    "FILE_NAMES",
    "export",
    "magnetise",
    "magnetise_strips",
    "magnetising_template",
    "make_plan",
    "one_beam",
    "segment_table",
    "self_crossings",
    "write_plan",
]

#: The files an export writes only sometimes: the template of either feasibility (not for a
#: bonded beam), and the Monte Carlo figure (not with ``draws=0``).
_OPTIONAL_FILES = (
    *(f"{stem}{suffix}" for stem in ("template", "template-INFEASIBLE")
      for suffix in (".svg", ".csv", ".png")),
    "tolerance.png",
)  # fmt: skip


#: Every file an export can write into its folder.
FILE_NAMES = ("segments.csv", "segments.json", "protocol.png", "summary.json", *_OPTIONAL_FILES)


def _remove_stale_folders(out: Path) -> None:
    """Remove the temporary folders of ``out`` whose export process is no longer running."""
    for folder in left_by_the_dead(out.parent, f".{out.name}.export-"):
        shutil.rmtree(folder, ignore_errors=True)


def write_plan(plan: Plan, out) -> dict[str, Path]:
    """Write every file of ``plan`` into the directory ``out``; returns {what: path}.

    The files are written into a temporary folder beside ``out`` and moved in only when all
    are complete; a file an earlier export wrote and this one does not (a template of the
    other feasibility or of the other process, a Monte Carlo figure) is removed, so that
    ``out`` never holds a stale file.
    """
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_folders(out)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.export-{os.getpid()}-", dir=out.parent))
    try:
        files = {
            "segment table": writers.write_segments_csv(plan, tmp),
            "segment table (JSON)": writers.write_segments_json(plan, tmp),
        }
        if plan.template is not None:
            files["template (SVG, 1:1 mm)"] = writers.write_template_svg(plan, tmp)
            files["template polyline"] = writers.write_template_csv(plan, tmp)
            files["template figure"] = writers.write_template_png(plan, tmp)
        files["protocol"] = writers.write_protocol_png(plan, tmp)
        if plan.mc_errors.size:
            files["tolerance Monte Carlo"] = writers.write_tolerance_png(plan, tmp)
        files["summary"] = writers.write_summary(plan, tmp, files)
        out.mkdir(exist_ok=True)
        moved = {what: Path(shutil.move(path, out / path.name)) for what, path in files.items()}
        for name in set(_OPTIONAL_FILES) - {path.name for path in moved.values()}:
            (out / name).unlink(missing_ok=True)
        return moved
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def export(task: Task, design: Design, out, **options) -> tuple[Plan, dict[str, Path]]:
    """Compute the :class:`Plan` of ``design`` (``options``: keywords of :func:`make_plan`)
    and write it into ``out``; returns (plan, {what: path})."""
    plan = make_plan(task, design, **options)
    return plan, write_plan(plan, out)
