"""A fabrication plan: everything :func:`hmenv.fabrication.export` writes, computed in memory
first (so that bad input fails before any file is written)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass

import numpy as np

from .._version import __version__
from ..design import Design
from ..makeable import Fabrication, longest_fillet
from ..materials import MATRIX_SHEAR_MODULUS, graded_particle_fraction
from ..objective import score
from ..physics.simulate import simulate
from ..tasks import Task
from ..validation import bounded
from .bonded import Bonding, bonding, magnetise_strips
from .segments import Layers, SegmentTable, discrete_layers, one_beam, segment_table
from .template import Template, as_made_magnetization, magnetise, magnetising_template
from .tolerance import (
    DEFAULT_ALLOWED_INCREASE,
    DEFAULT_DRAWS,
    DEFAULT_SIGMAS,
    Derivatives,
    Tolerances,
    angle_tolerances,
    direct_angle_tolerances,
    error_derivatives,
    made_monte_carlo,
    monte_carlo_inputs,
)

#: Fillet lengths of the trade-off table, as fractions of the longest that fits.
FILLET_FRACTIONS = (0.1, 0.25, 0.5, 0.75, 0.95)
#: Field schedule of one step as the explicit solver runs it (its default 2 s per step).
RAMP_SECONDS = 1.0
HOLD_SECONDS = 1.0


def design_sha256(task_name: str, task_overrides: dict | None, design: Design) -> str:
    """sha256 (hex) of the design's canonical JSON: task, overrides, M, B and G, sorted keys,
    no spaces, floats in Python's shortest round-trip form."""
    g = design.shear_modulus
    doc = {
        "task": task_name,
        "task_overrides": dict(task_overrides or {}),
        "magnetization": design.magnetization.tolist(),
        "fields": design.fields.tolist(),
        "shear_modulus": None if g is None else g.tolist(),
    }
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True, eq=False)
class Plan:
    """Everything needed to make one beam design (SI units, angles in rad).

    Attributes:
        task, design: what is made.
        fabrication: how (:class:`~hmenv.makeable.Fabrication`: its process, field and, for
            the template, the fillet and strain limit as given; None: the template's default).
        table: the per-segment :class:`SegmentTable`.
        template: the magnetising :class:`Template` (the template process), else None.
        bonding: the strips and steps of the bonded process (:class:`Bonding`), else None.
        round_trip: max |M_made - M_design| / max |M_design| of the in-silico magnetisation of
            the template's straight parts, or of the bonded strips (0 for an unmagnetised
            design).
        as_made_error: the error (Eq. 17) of the beam the process makes, the fields as
            designed: the template's fillets included
            (:func:`~hmenv.fabrication.template.as_made_magnetization`); the strips' M bonded.
        fillet_tradeoff: for a few fillet lengths (:data:`FILLET_FRACTIONS`), the peak strain,
            feasibility and as-made error of the template (JSON-able dicts; none if bonded).
        layers: the 3-layer build of a discrete-domain design, else None.
        derivatives, tolerances: see :mod:`hmenv.fabrication.tolerance`.
        sigmas: (n,) rad and mc_errors: (n, draws), the Monte Carlo of angle errors (n = 0:
            not run).
        protocol: the ordered field steps (JSON-able dicts).
        step_info: the forward solve of the design for the protocol figure (keys of
            :meth:`hmenv.tasks.Task.evaluate_detailed` that ``render_frame`` reads).
        provenance: task and overrides (of the design file), the beam's task and its copies
            (a robot's arms), agent, seed, hmenv version, design sha256 (JSON-able).
    """

    task: Task
    design: Design
    fabrication: Fabrication
    table: SegmentTable
    template: Template | None
    bonding: Bonding | None
    round_trip: float
    as_made_error: float
    fillet_tradeoff: list
    layers: Layers | None
    derivatives: Derivatives
    tolerances: Tolerances
    sigmas: np.ndarray
    mc_errors: np.ndarray
    protocol: list
    step_info: dict
    provenance: dict

    @property
    def magnetising_step(self) -> np.ndarray:
        """(n_segments,) int: the magnetising step (0-based) of each segment, -1 for an
        unmagnetised one (the template magnetises every segment in one step)."""
        if self.bonding is not None:
            return self.bonding.strip
        return np.where(self.table.magnitude > 0, 0, -1)

    @property
    def magnetising_steps(self) -> int:
        """How many magnetising steps the process takes."""
        return len(np.unique(self.magnetising_step[self.magnetising_step >= 0]))

    @property
    def bonding_steps(self) -> int:
        """How many bonding steps the process takes (0 for the template)."""
        return 0 if self.bonding is None else self.bonding.bonding_steps


def _protocol(task: Task, design: Design) -> tuple[list, dict]:
    result = simulate(task.structure, design, record_path=False, symmetry=task.symmetry)
    sc = score(result.nodes[None], result.converged[None], task.targets, task.length)
    steps, previous = [], np.zeros(3)
    for k, b in enumerate(design.fields):
        steps.append(
            {
                "step": k + 1,
                "field_mT": (1e3 * b + 0.0).tolist(),
                "magnitude_mT": 1e3 * float(np.linalg.norm(b)),
                "ramp": {
                    "from_mT": (1e3 * previous + 0.0).tolist(),
                    "shape": "linear in each component",
                    "ramp_s": RAMP_SECONDS,
                    "hold_s": HOLD_SECONDS,
                },
                "predicted_error_percent": 100 * float(sc.step_errors[0, k]),
                "converged": bool(sc.converged[0, k]),
                "snap_through": bool(result.jumped[k]),
                "predicted_shape_xz_mm": (1e3 * result.nodes[k][:, [0, 2]]).tolist(),
            }
        )
        previous = b
    info = {
        "nodes": result.nodes,
        "fields": design.fields,
        "step_errors": sc.step_errors[0],
        "converged": sc.converged[0],
        "error": float(sc.error[0]),
    }
    return steps, info


def made_error(task: Task, design: Design, magnetization: np.ndarray) -> float:
    """Error (Eq. 17) of ``design`` made with ``magnetization`` (n_elements, 3) A/m (its fields
    and shear modulus)."""
    made = Design(magnetization, design.fields, design.shear_modulus)
    result = simulate(task.structure, made, record_path=False, symmetry=task.symmetry)
    sc = score(result.nodes[None], result.converged[None], task.targets, task.length)
    return float(sc.error[0])


def as_made_error(task: Task, design: Design, table: SegmentTable, template: Template) -> float:
    """Error (Eq. 17) of the beam ``template`` makes (fillets included), ``design``'s fields."""
    m = as_made_magnetization(template, table, task.structure.element_lengths())
    return made_error(task, design, m)


def made_by(table: SegmentTable, made: Fabrication) -> tuple[Template | None, Bonding | None]:
    """(template, None) for the template process, (None, its :class:`Bonding`) for
    ``"bonded"``: ``table``'s design made with the settings ``made`` (ValueError naming one
    that does not fit)."""
    if made.process == "template":
        template = magnetising_template(
            table,
            field_angle=made.field_angle,
            field=made.field,
            fillet_length=made.fillet_length,
            strain_limit=made.strain_limit,
        )
        return template, None
    return None, bonding(table, field_angle=made.field_angle, field=made.field)


def magnetised(
    task: Task, table: SegmentTable, template: Template | None, strips: Bonding | None
) -> tuple[np.ndarray, np.ndarray]:
    """(programmed, made), each (n_elements, 3) A/m: in silico, the magnetization the
    ``template`` programs on its straight parts and the beam it makes, fillets included; or
    (both) the beam the bonded ``strips`` make."""
    n = task.structure.n_elements
    if template is None:
        assert strips is not None
        made = magnetise_strips(strips, table, n)
        return made, made
    made = as_made_magnetization(template, table, task.structure.element_lengths())
    return magnetise(template, table, n), made


def fillet_tradeoff(task: Task, design: Design, table: SegmentTable, template: Template) -> list:
    """Peak strain, feasibility and as-made error at :data:`FILLET_FRACTIONS` of the longest
    fillet that fits (the other template options as in ``template``)."""
    rows = []
    for fraction in FILLET_FRACTIONS:
        other = magnetising_template(
            table,
            field_angle=template.field_angle,
            field=template.field,
            fillet_length=fraction * min(longest_fillet(table.lengths), table.lengths.max()),
            strain_limit=template.strain_limit,
        )
        rows.append(
            {
                "fillet_length_mm": 1e3 * other.fillet_length,
                "peak_strain": other.peak_strain,
                "feasible": other.feasible,
                "as_made_error_percent": 100 * as_made_error(task, design, table, other),
            }
        )
    return rows


def make_plan(
    task: Task,
    design: Design,
    *,
    task_overrides: dict | None = None,
    meta: dict | None = None,
    process: str | None = None,
    field_angle: float | None = None,
    field: float | None = None,
    fillet_length: float | None = None,
    strain_limit: float | None = None,
    allowed_increase: float = DEFAULT_ALLOWED_INCREASE,
    sigmas=DEFAULT_SIGMAS,
    draws: int = DEFAULT_DRAWS,
    seed: int = 0,
    force: bool = False,
) -> Plan:
    """The fabrication :class:`Plan` of ``design`` on ``task``: of its one beam
    (:func:`~hmenv.fabrication.segments.one_beam`; a robot's arm, the same in every arm).

    ``task_overrides``, ``meta``: as in a design file (for the provenance: ``meta`` may hold
    ``agent`` and ``seed``). ``process`` (``"template"``: :func:`magnetising_template`;
    ``"bonded"``: :func:`~hmenv.fabrication.bonded.bonding`), ``field_angle`` (rad), ``field``
    (T), ``fillet_length`` (m), ``strain_limit`` (the last two of the template only): each not
    given is the task's :attr:`~hmenv.tasks.Task.fabrication`'s (a makeable task: the settings
    it was designed with; another process than its own keeps only its field), else the default
    (:meth:`hmenv.makeable.Fabrication.replaced`). The derivatives, tolerances and protocol
    are of the design as designed; the Monte Carlo is of the beam as made
    (:func:`~hmenv.fabrication.tolerance.made_monte_carlo`). ``allowed_increase``: ΔE of the
    tolerances. ``sigmas`` (rad), ``draws``, ``seed``: the Monte Carlo (``draws=0`` skips it;
    more than ``COSTS["monte_carlo_solves"]`` solves need ``force``). Raises ValueError naming
    the argument on bad input, before any solve.
    """
    bounded("allowed_increase", allowed_increase)  # every option checked before any solve
    sigmas = monte_carlo_inputs(sigmas, draws, force) if draws else np.zeros(0)
    designed_with = task.fabrication
    made = (designed_with or Fabrication()).replaced(
        process=process,
        field_angle=field_angle,
        field=field,
        fillet_length=fillet_length,
        strain_limit=strain_limit,
    )
    whole, whole_design = task, design
    # the design as designed; a robot's as the beam each of its arms carries
    task, design, copies = one_beam(dataclasses.replace(task, fabrication=None), design)
    table = segment_table(task, design)
    template, strips = made_by(table, made)
    layers = discrete_layers(task, table)
    derivatives = error_derivatives(task, design, table)
    direct = direct_angle_tolerances(task, design, table, allowed_increase)
    tolerances = angle_tolerances(derivatives, allowed_increase, direct)
    programmed, as_made = magnetised(task, table, template, strips)
    mc = (
        made_monte_carlo(task, design, as_made, sigmas, draws, seed, force)
        if draws
        else np.zeros((0, 0))
    )
    scale = float(np.abs(design.magnetization).max())
    round_trip = float(np.abs(programmed - design.magnetization).max() / scale) if scale else 0.0
    protocol, info = _protocol(task, design)
    return Plan(
        task=task,
        design=design,
        fabrication=made,
        table=table,
        template=template,
        bonding=strips,
        round_trip=round_trip,
        as_made_error=made_error(task, design, as_made),
        fillet_tradeoff=[] if template is None else fillet_tradeoff(task, design, table, template),
        layers=layers,
        derivatives=derivatives,
        tolerances=tolerances,
        sigmas=sigmas,
        mc_errors=mc,
        protocol=protocol,
        step_info=info,
        provenance=_provenance(whole, whole_design, task, copies, task_overrides, meta),
    )


def _provenance(
    whole: Task,
    whole_design: Design,
    task: Task,
    copies: int,
    task_overrides: dict | None,
    meta: dict | None,
) -> dict:
    """The plan's provenance (JSON-able) of ``whole_design`` on ``whole``, made as the beam of
    ``task`` in ``copies``."""
    meta = meta or {}
    g_model = task.structure.shear_modulus
    designed_with = whole.fabrication
    return {
        "task": whole.name,
        "task_overrides": dict(task_overrides or {}),
        "beam_task": task.name,
        "copies": copies,
        "agent": meta.get("agent"),
        "seed": meta.get("seed"),
        "hmenv_version": __version__,
        "design_sha256": design_sha256(whole.name, task_overrides, whole_design),
        # the fabrication the design was searched with (hmenv design --makeable), or None
        "designed_for": None if designed_with is None else designed_with.to_dict(),
        "graded": bool(task.space.graded),
        # the particle fraction Eq. 15 would need for the structure's own (ungraded) modulus
        "phi_for_structure_G": None
        if task.space.graded or np.any(g_model < MATRIX_SHEAR_MODULUS)
        else float(graded_particle_fraction(g_model.mean())),
    }
