"""The per-segment fabrication table: where each segment lies, its |M|, θᴹ, particle fraction
and the stiffness that fraction gives (paper Eq. 15); and the discrete domain's layers."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import spaces, tasks
from ..design import Design, as_design
from ..materials import graded_shear_modulus, particle_fraction
from ..tasks import Task

#: Layers per segment in the discrete domain (paper Sec. 4.1.2).
N_LAYERS = 3
_UNIFORM_TOLERANCE = 1e-9  # relative: elements of one segment must carry the same M


@dataclass(frozen=True, eq=False)
class SegmentTable:
    """One row per segment of a beam design (arrays of shape (n_segments,) unless noted).

    Attributes:
        elements: (n_segments, 2) int, first element and one past the last (0-based).
        s_start, s_end: m, arc-length interval along the beam from the clamp.
        magnetization: (n_segments, 3) A/m, the segment's M in the reference frame.
        magnitude: |M|, A/m.
        theta: θᴹ, rad in [0, 2π) from +x towards +z; NaN where |M| = 0 (no direction).
        phi: particle volume fraction |M| / Mp.
        g_eq15: Pa, the shear modulus Eq. 15 gives at ``phi`` (G0 exp(2.5 φ / (1 - 3.5 φ))).
        g_model: Pa, the shear modulus the design was solved with (mean over the segment).
        thickness: m, the largest section side along d3 (z) of the segment's elements.
    """

    elements: np.ndarray
    s_start: np.ndarray
    s_end: np.ndarray
    magnetization: np.ndarray
    magnitude: np.ndarray
    theta: np.ndarray
    phi: np.ndarray
    g_eq15: np.ndarray
    g_model: np.ndarray
    thickness: np.ndarray

    @property
    def n_segments(self) -> int:
        return len(self.magnitude)

    @property
    def lengths(self) -> np.ndarray:
        """(n_segments,) m."""
        return self.s_end - self.s_start


def one_beam(task: Task, design: Design) -> tuple[Task, Design, int]:
    """What is made of ``design``: one beam, in as many copies as the structure has arms.

    Returns ``(task, design, 1)`` for a single beam. For a robot designed whole
    (``swimmer-robot-*``, ``gripper-robot-*``: identical arms on a rigid body, each carrying
    the beam design turned with it), its beam task (with the robot task's symmetry), the design
    of that beam in its own frame (M = Qᵀ M of the first arm's elements; the same fields) and
    the number of arms. Raises ValueError naming ``design.magnetization`` unless every arm
    carries that design and the body none, and naming ``task`` for another structure of several
    beams (the chiral network, whose walls of 4 kinds are joined).
    """
    as_design("design", design, task.structure)
    if task.space.element_map is None:
        return task, design, 1
    case = tasks.case(task.name) if task.name in tasks.names() else None
    if not isinstance(case, tasks.RobotCase):
        raise ValueError(
            f"task: {task.name} is a structure of several beams designed whole; export makes "
            "one beam (of a single-beam task, or of a swimmer-robot-* or gripper-robot-* robot)"
        )
    robot = case.robot()
    mag = design.magnetization
    arms = [mag[e] @ q for e, q in zip(robot.arm_elements, robot.arm_rotations, strict=True)]
    body = np.setdiff1d(np.arange(len(mag)), robot.arm_elements.ravel())
    scale = max(float(np.abs(mag).max()), 1.0)
    for k, arm in enumerate(arms[1:], 2):
        if np.any(np.abs(arm - arms[0]) > _UNIFORM_TOLERANCE * scale):
            raise ValueError(
                f"design.magnetization: arm {k} of the {robot.name} does not carry arm 1's "
                "design turned with it; export makes one beam for every arm"
            )
    if np.any(np.abs(mag[body]) > _UNIFORM_TOLERANCE * scale):
        raise ValueError(f"design.magnetization: the {robot.name}'s rigid body is magnetized")
    g = design.shear_modulus
    beam_g = None if g is None else g[robot.arm_elements[0]]
    beam = tasks.make(case.beam_task, symmetry=task.symmetry)
    return beam, Design(arms[0], design.fields, beam_g), len(arms)


def segment_table(task: Task, design: Design) -> SegmentTable:
    """The :class:`SegmentTable` of ``design`` on ``task``'s cantilever and segments.

    Raises ValueError (naming ``design.magnetization``) unless every segment's elements share
    one magnetization in the x-z plane (M_y = 0), as every registered domain decodes to, or if
    |M| is too large for Eq. 15 (|M| >= Mp / 3.5).
    """
    as_design("design", design, task.structure)
    mag = design.magnetization
    scale = max(float(np.abs(mag).max()), 1.0)
    if np.any(np.abs(mag[:, 1]) > _UNIFORM_TOLERANCE * scale):
        raise ValueError(
            "design.magnetization: M_y must be 0; a planar magnetising template needs M in the "
            "x-z plane"
        )
    sizes = np.asarray(task.space.segments)
    stops = np.cumsum(sizes)
    starts = stops - sizes
    seg_m = mag[starts]
    for k, (a, b) in enumerate(zip(starts, stops, strict=True)):
        if np.any(np.abs(mag[a:b] - seg_m[k]) > _UNIFORM_TOLERANCE * scale):
            raise ValueError(
                f"design.magnetization: elements {a + 1}-{b} of segment {k + 1} differ; "
                "each segment must carry one magnetization"
            )
    edges = np.concatenate([[0.0], np.cumsum(task.structure.element_lengths())])
    magnitude = np.linalg.norm(seg_m, axis=1)
    theta = np.where(magnitude > 0, np.mod(np.arctan2(seg_m[:, 2], seg_m[:, 0]), 2 * np.pi), np.nan)
    g = task.structure.shear_modulus if design.shear_modulus is None else design.shear_modulus
    return SegmentTable(
        elements=np.stack([starts, stops], axis=1),
        s_start=edges[starts],
        s_end=edges[stops],
        magnetization=seg_m,
        magnitude=magnitude,
        theta=theta,
        phi=particle_fraction(magnitude),
        g_eq15=graded_shear_modulus(magnitude),
        g_model=np.array([g[a:b].mean() for a, b in zip(starts, stops, strict=True)]),
        thickness=np.array(
            [task.structure.thickness[a:b].max() for a, b in zip(starts, stops, strict=True)]
        ),
    )


@dataclass(frozen=True, eq=False)
class Layers:
    """The discrete domain built from 3 layers per segment (paper Sec. 4.1.2).

    Each layer carries ``sign * layer_magnetization`` along ``direction`` with sign -1, 0 or +1
    (0: a layer with the same particles, not magnetised); a segment's M is the vector sum of
    its 3 layers, the paper's reading of {-114, ..., 114} kA/m with 38 kA/m layers.

    Attributes:
        signs: (n_segments, 3) int in {-1, 0, 1}, layers 1-3 from the bottom (-z) up; the
            magnetised layers are placed symmetrically about the mid-plane.
        layer_magnetization: A/m per magnetised layer (the domain's largest |M| / 3).
        direction: (3,) unit vector of the domain (the beam axis +x in Table 2).
    """

    signs: np.ndarray
    layer_magnetization: float
    direction: np.ndarray

    def magnetization(self) -> np.ndarray:
        """(n_segments, 3) A/m: the vector sum of each segment's layers."""
        return self.signs.sum(axis=1)[:, None] * self.layer_magnetization * self.direction

    def describe(self, sign: int) -> str:
        """The magnetising direction of a layer of ``sign``, e.g. ``"+x"``, ``"-x"``, ``"none"``."""
        if sign == 0:
            return "none"
        axis = {(1, 0, 0): "x", (0, 1, 0): "y", (0, 0, 1): "z"}.get(
            tuple(np.abs(self.direction).round(12)), str(tuple(np.abs(self.direction)))
        )
        positive = sign * self.direction[np.argmax(np.abs(self.direction))] > 0
        return ("+" if positive else "-") + axis


# Which layers (bottom, middle, top) carry the magnetised ones, symmetric about the mid-plane.
_LAYOUT = {0: (0, 0, 0), 1: (0, 1, 0), 2: (1, 0, 1), 3: (1, 1, 1)}


def discrete_layers(task: Task, table: SegmentTable) -> Layers | None:
    """The 3-layer build of a design on a :class:`~hmenv.spaces.Discrete` domain, else None.

    Raises ValueError (naming ``design.magnetization``) if a segment's M is not a sum of 3
    layers of -L, 0 or +L along the domain's direction, L = the domain's largest |M| / 3.
    """
    domain = task.space.magnetization
    if not isinstance(domain, spaces.Discrete):
        return None
    direction = np.asarray(domain.direction, float)
    layer = domain.max_magnitude / N_LAYERS
    value = table.magnetization @ direction
    count = np.rint(value / layer).astype(int)
    off_axis = table.magnetization - value[:, None] * direction
    bad = (np.abs(count) > N_LAYERS) | (np.abs(value - count * layer) > 1e-6 * layer)
    bad |= np.linalg.norm(off_axis, axis=1) > 1e-6 * layer
    if np.any(bad):
        k = int(np.argmax(bad))
        raise ValueError(
            f"design.magnetization: segment {k + 1} ({value[k]:.6g} A/m) is not a sum of "
            f"{N_LAYERS} layers of -{layer:g}, 0 or +{layer:g} A/m"
        )
    signs = np.array([np.sign(c) * np.array(_LAYOUT[abs(c)]) for c in count], dtype=int)
    return Layers(signs=signs, layer_magnetization=float(layer), direction=direction)
