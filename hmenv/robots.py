"""The paper's robots and networks, built whole from the single beams the tasks design.

* :func:`swimmer` (paper Fig. 6): a rigid, non-magnetic body and 4 identical tentacles, two on
  each side, the left ones the right ones turned by 180 degrees about the field axis z (the
  paper's "the left side is symmetrical"), magnetization turned with them.
* :func:`gripper` (Fig. 7): 5 identical fingers set symmetrically on a rigid, non-magnetic ring
  about the field axis x, each curling towards the axis (the grasp).
* :func:`chiral_network` (Fig. 8, Table 6): a square lattice of thin-walled beams of the 4
  deformation types, joined rigidly at the lattice nodes, simulated whole.

Each builder takes the per-beam designs that the tasks optimise (``swimmer-*``, ``gripper-*``,
``network-1`` ... ``network-4``: a beam along +x clamped at the origin) and places a turned,
shifted copy of that beam for every arm: nodes ``Q X + root``, frames ``Q E``, magnetization
``Q M``. A field along the turning axis is left unchanged by Q, so every arm then holds the
single beam's shape, turned, exactly where its root is held as the cantilever's clamp was.

Rigid bodies are elements of square section (4 times the arm's thickness by default) with the
rigidity factor :data:`hmenv.structure.RIGID` (1e6): the body deforms 1e-6 of what a soft body
would, which moves the swimmer's tentacle tips by 3e-9 L from ideally rigid roots. Dimensions
the paper does not give are keyword arguments (defaults documented below).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from . import paper
from .design import Design, as_design
from .structure import RIGID, Beam, Rod, Structure, network, rotation_about
from .validation import finite_array, positive


@dataclass(frozen=True, eq=False)
class Robot:
    """A structure made of designed beams ("arms"), and its full design.

    Attributes:
        name: "swimmer", "gripper" or "chiral-network".
        structure: the whole :class:`~hmenv.structure.Structure` (arms and any rigid body).
        design: its :class:`~hmenv.design.Design`: (n_elements, 3) A/m, zero on the body.
        arm_nodes: (k, n + 1) int, each arm's nodes from its root to its tip.
        arm_elements: (k, n) int, each arm's elements from its root.
        arm_rotations: (k, 3, 3), Q of each arm: the single beam's frame to the arm's.
        arm_kinds: (k,) int, which of the builder's beam designs each arm carries.
    """

    name: str
    structure: Structure
    design: Design
    arm_nodes: np.ndarray
    arm_elements: np.ndarray
    arm_rotations: np.ndarray
    arm_kinds: np.ndarray

    @property
    def arm_roots(self) -> np.ndarray:
        """(k, 3) m, reference positions of the arms' roots."""
        return self.structure.nodes[self.arm_nodes[:, 0]]

    def arm_shapes(self, nodes: npt.ArrayLike) -> np.ndarray:
        """Each arm's nodes in its single beam's frame, ``Q^T (x - root)``.

        ``nodes``: (..., n_nodes, 3) m of the whole structure (e.g. ``result.nodes``);
        returns (..., k, n + 1, 3) m, comparable with the single cantilever's nodes.
        """
        x = np.asarray(nodes, float)[..., self.arm_nodes, :] - self.arm_roots[:, None]
        return np.einsum("kji,...knj->...kni", self.arm_rotations, x)

    def targets(self, beam_targets: Sequence[npt.ArrayLike]) -> np.ndarray:
        """(n_steps, n_nodes, 3) m whole-structure targets: each arm's beam target placed
        where the arm is, every other node at its reference position.

        ``beam_targets``: one (n_steps, n + 1, 3) m array per kind of arm (a task's
        ``targets``), in the single beam's frame.
        """
        per_kind = [finite_array("beam_targets", t, (None, None, 3)) for t in beam_targets]
        if len(per_kind) != int(self.arm_kinds.max()) + 1:
            raise ValueError(f"beam_targets: expected {self.arm_kinds.max() + 1} arrays")
        n_steps = per_kind[0].shape[0]
        out = np.repeat(self.structure.nodes[None], n_steps, axis=0)
        for nodes, q, root, kind in zip(
            self.arm_nodes, self.arm_rotations, self.arm_roots, self.arm_kinds, strict=True
        ):
            out[:, nodes] = per_kind[kind] @ q.T + root
        return out

    def assembled_targets(self, beam_targets: Sequence[npt.ArrayLike]) -> np.ndarray:
        """(n_steps, n_nodes, 3) m targets of a structure made of arms only (a network): every
        arm takes its kind's beam target, turned by its Q, with the joints where the arms'
        ends put them.

        The joints are placed by least squares over the arms' chords (tip minus root of
        each turned beam target), the first clamped node held at its reference; what does not
        close (the Table 6 shapes close the chiral cells to 0.4 % of L) is spread linearly
        along each arm, so that its root and tip lie on the joints exactly. ``beam_targets``
        as in :meth:`targets`.
        """
        per_kind = [finite_array("beam_targets", t, (None, None, 3)) for t in beam_targets]
        if len(per_kind) != int(self.arm_kinds.max()) + 1:
            raise ValueError(f"beam_targets: expected {self.arm_kinds.max() + 1} arrays")
        st = self.structure
        in_arms = np.zeros(st.n_nodes, bool)
        in_arms[self.arm_nodes] = True
        if not in_arms.all() or not st.clamped.size:
            raise ValueError("structure: needs a clamped node and every node on an arm")
        ends = np.unique(self.arm_nodes[:, [0, -1]])
        col = {int(n): i for i, n in enumerate(ends)}
        held = int(st.clamped[0])
        if held not in col:
            raise ValueError("structure: the clamped node must be a joint (an arm's end)")
        n_arms, n_steps = len(self.arm_kinds), per_kind[0].shape[0]
        a = np.zeros((n_arms + 1, ends.size))
        for k, arm in enumerate(self.arm_nodes):
            a[k, col[int(arm[-1])]] += 1.0
            a[k, col[int(arm[0])]] -= 1.0
        a[n_arms, col[held]] = 1.0
        out = np.empty((n_steps, st.n_nodes, 3))
        shapes = [
            per_kind[k] @ q.T for q, k in zip(self.arm_rotations, self.arm_kinds, strict=True)
        ]
        for step in range(n_steps):
            rhs = np.array([s[step, -1] - s[step, 0] for s in shapes] + [st.nodes[held]])
            joints = np.linalg.lstsq(a, rhs, rcond=None)[0]
            for arm, s in zip(self.arm_nodes, shapes, strict=True):
                root, tip = joints[col[int(arm[0])]], joints[col[int(arm[-1])]]
                shape = s[step] - s[step, 0]
                frac = np.linspace(0.0, 1.0, len(arm))[:, None]
                out[step, arm] = root + shape + frac * (tip - root - shape[-1])
        return out


def _arm(beam, rotation, root) -> Rod:
    """The rod of one arm: ``beam`` (a uniform cantilever along +x) turned by Q, from root."""
    if not isinstance(beam, Structure):
        raise ValueError(f"beam: expected a Beam, got {type(beam).__name__}")
    for name in ("width", "thickness", "shear_modulus"):
        if np.ptp(getattr(beam, name)) > 0:
            raise ValueError(f"beam: a builder needs a uniform {name}")
    length = float(beam.element_lengths().sum())
    return Rod(
        start=tuple(root),
        end=tuple(root + length * rotation[:, 0]),
        n_elements=beam.n_elements,
        width=float(beam.width[0]),
        thickness=float(beam.thickness[0]),
        shear_modulus=float(beam.shear_modulus[0]),
        width_axis=tuple(rotation[:, 1]),
    )


def _body(points, pairs, n_elements, side, beam, rigidity) -> list[Rod]:
    """Rigid, non-magnetic rods of square section ``side`` (m) between ``points[i]`` and
    ``points[j]`` for (i, j) in pairs, of ``beam``'s material."""
    side = float(positive("body_side", side))
    g = float(beam.shear_modulus[0])
    return [
        Rod(tuple(points[i]), tuple(points[j]), n_elements, side, side, g, rigidity=rigidity)
        for i, j in pairs
    ]


def _assemble(name, arm_rods, body_rods, clamped, designs, kinds, rotations, fields, beam):
    """Join arms (first) and body rods, and write each arm's turned magnetization."""
    net = network(arm_rods + body_rods, clamped, torsion=beam.torsion)
    st = net.structure
    mag = np.zeros((st.n_elements, 3))
    for elements, kind, q in zip(net.rod_elements, kinds, rotations, strict=False):
        mag[elements] = designs[kind].magnetization @ q.T
    k = len(arm_rods)
    return Robot(
        name=name,
        structure=st,
        design=Design(mag, fields),
        arm_nodes=np.array(net.rod_nodes[:k]),
        arm_elements=np.array(net.rod_elements[:k]),
        arm_rotations=np.array(rotations),
        arm_kinds=np.array(kinds),
    )


def _check_design(name, design, beam) -> Design:
    as_design(name, design, beam)
    if design.shear_modulus is not None:
        raise ValueError(f"{name}: graded designs (own shear moduli) are not supported")
    return design


def swimmer(
    tentacle_design: Design,
    *,
    tentacle: Beam | None = None,
    body_length: float = 10e-3,
    body_width: float = 15e-3,
    body_elements: int = 2,
    body_side: float | None = None,
    rigidity: float = RIGID,
) -> Robot:
    """The swimmer of paper Fig. 6: a rigid, non-magnetic body and 4 identical tentacles.

    The body is an H-shaped rigid frame in the x-y plane, held (clamped) at its centre, the
    origin: two bars along x at y = +-body_width / 2, from x = -body_length / 2 to
    +body_length / 2, and a spine along y joining their midpoints. The right tentacles leave the
    bars' right ends along +x; the left ones, turned by 180 degrees about z, leave their left
    ends along -x. The field (along z, as in Table 4) is unchanged by that turn, so all 4
    tentacles take the cantilever's shape (mirrored on the left). The paper's swimmer swims
    freely; holding its body fixes the frame in which the shapes are seen.

    Args:
        tentacle_design: the tentacle's :class:`~hmenv.design.Design` (e.g. a
            ``swimmer-parabola`` or ``swimmer-sine`` result): (n, 3) A/m, (n_steps, 3) T.
        tentacle: the tentacle beam; default the paper's (L = 17.5 mm, 0.875 mm square, 20
            elements, G = 303 kPa).
        body_length: m, x distance between the left and right tentacle roots (the paper gives
            none; default 10 mm). body_width: m, y distance between the front and rear
            tentacles (default 15 mm). body_elements: elements per body bar half and spine
            half. body_side: m, side of the body bars' square section (default 4 times the
            tentacle's thickness, 3.5 mm). rigidity: the body's stiffness factor.
    """
    beam = paper.beam() if tentacle is None else tentacle
    design = _check_design("tentacle_design", tentacle_design, beam)
    bx = 0.5 * float(positive("body_length", body_length))
    by = 0.5 * float(positive("body_width", body_width))
    turn = rotation_about((0, 0, 1), np.pi)
    rotations = [np.eye(3), np.eye(3), turn, turn]
    roots = [(bx, -by, 0.0), (bx, by, 0.0), (-bx, by, 0.0), (-bx, -by, 0.0)]
    arms = [_arm(beam, q, np.array(r)) for q, r in zip(rotations, roots, strict=True)]
    points = np.array([(0, 0, 0), (0, -by, 0), (0, by, 0), *roots], float)
    # spine halves, then each bar's halves from its middle to the roots
    pairs = [(0, 1), (0, 2), (1, 3), (2, 4), (2, 5), (1, 6)]
    side = 4.0 * float(beam.thickness[0]) if body_side is None else body_side
    body = _body(points, pairs, body_elements, side, beam, rigidity)
    return _assemble(
        "swimmer", arms, body, [(0, 0, 0)], [design], [0] * 4, rotations, design.fields, beam
    )


def gripper(
    finger_design: Design,
    *,
    finger: Beam | None = None,
    n_fingers: int = 5,
    ring_radius: float = 12e-3,
    ring_elements: int = 4,
    ring_side: float | None = None,
    rigidity: float = RIGID,
) -> Robot:
    """The gripper of paper Fig. 7: identical fingers set symmetrically on a rigid ring.

    The ring lies in the y-z plane (x = 0), centred on the x axis, the field axis of Table 5.
    Finger k is the single finger turned by 2 pi k / n_fingers about x, rooted on the ring at
    ``-ring_radius`` times its turned z axis, so that it curls (towards its +z, as the task's
    targets do) in towards the axis: the grasp. The ring is a polygon through the roots, of
    rigid, non-magnetic elements, held (clamped) at one point, the middle of the side between
    fingers 0 and 1.

    Args:
        finger_design: the finger's :class:`~hmenv.design.Design` (a ``gripper-sine`` or
            ``gripper-quarter`` result).
        finger: the finger beam; default Table 5's (17.5 mm, 0.4375 mm square, 20 elements).
        n_fingers: >= 2 (paper: 5).
        ring_radius: m (the paper gives none; default 12 mm, just above the 11.1 mm reach 2L/pi
            of the semicircle of step 2, so that the curled fingertips meet near the axis).
        ring_elements: even number of elements per side of the ring polygon.
        ring_side: m, side of the ring's square section (default 4 times the finger's
            thickness, 1.75 mm). rigidity: the ring's stiffness factor.
    """
    beam = (
        paper.beam(width=paper.GRIPPER_WIDTH, thickness=paper.GRIPPER_THICKNESS)
        if finger is None
        else finger
    )
    design = _check_design("finger_design", finger_design, beam)
    if isinstance(n_fingers, bool) or not isinstance(n_fingers, int) or n_fingers < 2:
        raise ValueError(f"n_fingers: expected an int >= 2, got {n_fingers!r}")
    if isinstance(ring_elements, bool) or not isinstance(ring_elements, int):
        raise ValueError(f"ring_elements: expected an even int >= 2, got {ring_elements!r}")
    if ring_elements < 2 or ring_elements % 2:
        raise ValueError(f"ring_elements: expected an even int >= 2, got {ring_elements!r}")
    radius = float(positive("ring_radius", ring_radius))
    rotations = [rotation_about((1, 0, 0), 2 * np.pi * k / n_fingers) for k in range(n_fingers)]
    roots = np.array([-radius * q[:, 2] for q in rotations])
    arms = [_arm(beam, q, r) for q, r in zip(rotations, roots, strict=True)]
    mids = 0.5 * (roots + np.roll(roots, -1, axis=0))
    points = np.concatenate([roots, mids])
    n = n_fingers
    pairs = [p for k in range(n) for p in ((k, n + k), (n + k, (k + 1) % n))]
    side = 4.0 * float(beam.thickness[0]) if ring_side is None else ring_side
    ring = _body(points, pairs, ring_elements // 2, side, beam, rigidity)
    return _assemble(
        "gripper", arms, ring, [mids[0]], [design], [0] * n, rotations, design.fields, beam
    )


#: Turn taking a network-3/4 beam from its task's frame (along +x, field +x) to the lattice
#: (along +z, field +z): the rotation (x, y, z) -> (-z, y, x), -90 degrees about y.
UPRIGHT = rotation_about((0, 1, 0), -np.pi / 2)


def chiral_network(
    beam_designs: Sequence[Design],
    *,
    fields: npt.ArrayLike | None = None,
    beam: Beam | None = None,
    cells: Sequence[int] = (2, 2),
    clamp: str = "bottom",
) -> Robot:
    """The chiral network of paper Fig. 8: a square lattice of the 4 Table 6 beam types.

    The lattice lies in the x-z plane with square cells of side L (the beam length: walls
    meet at point junctions, where they are joined rigidly; the paper gives no cell size),
    wall width along y. Node (i, j) sits at (i L, 0, j L). Each Table 6 target leaves its root
    turned by about 30 degrees and reaches its other end turned by about 29 degrees the other
    way; the 4 types fit together when the lattice nodes turn alternately (checkerboard
    s = (-1)^(i + j)): a horizontal wall from node (i, j) to (i + 1, j) is type 1
    (``network-1``) where s = +1 and type 2 where s = -1; a vertical wall from (i, j) to
    (i, j + 1) is type 4 where s = +1 and type 3 where s = -1.

    Args:
        beam_designs: 4 :class:`~hmenv.design.Design`, the ``network-1`` ... ``network-4``
            results, each in its task's frame (types 3 and 4 along +x with their field along +x;
            they are turned upright by :data:`UPRIGHT`, which takes that field to +z).
        fields: (n_steps, 3) T applied to the whole network; default type 1's (30 mT along +z).
            Fig. 8(d): 50, 100, 150 and 200 mT along +z.
        beam: the wall beam; default Table 6's (17.5 x 8.75 x 0.875 mm, 20 elements).
        cells: (n_x, n_z) cells, each >= 1 (default 2 x 2: 12 walls, 240 elements).
        clamp: "bottom" (default) clamps every node of the bottom row j = 0 (a network
            standing on a substrate); "corner" holds (clamps) node (0, 0) only.

    Each beam was designed as a cantilever, its root clamped. In the network the joints turn
    freely (only the clamped ones are held), so the whole network does not simply repeat the
    single beams' shapes; the task ``chiral-network`` designs the lattice whole (see the
    README, Robots and beam networks).
    """
    beam = paper.beam(width=paper.NETWORK_WIDTH) if beam is None else beam
    designs = list(beam_designs)
    if len(designs) != 4:
        raise ValueError(f"beam_designs: expected 4 designs (types 1-4), got {len(designs)}")
    designs = [_check_design("beam_designs", d, beam) for d in designs]
    cells = tuple(cells)
    if len(cells) != 2 or not all(isinstance(c, int) and c >= 1 for c in cells):
        raise ValueError(f"cells: expected two ints >= 1, got {cells!r}")
    if clamp not in ("corner", "bottom"):
        raise ValueError(f"clamp: expected 'corner' or 'bottom', got {clamp!r}")
    fields = designs[0].fields if fields is None else fields
    length = float(beam.element_lengths().sum())
    nx, nz = cells
    arms, kinds, rotations = [], [], []
    for j in range(nz + 1):
        for i in range(nx + 1):
            root = np.array([i * length, 0.0, j * length])
            s = (-1) ** (i + j)
            if i < nx:
                arms.append(_arm(beam, np.eye(3), root))
                kinds.append(0 if s > 0 else 1)
                rotations.append(np.eye(3))
            if j < nz:
                arms.append(_arm(beam, UPRIGHT, root))
                kinds.append(3 if s > 0 else 2)
                rotations.append(UPRIGHT)
    held = [(0.0, 0.0, 0.0)] if clamp == "corner" else [(i * length, 0, 0) for i in range(nx + 1)]
    return _assemble("chiral-network", arms, [], held, designs, kinds, rotations, fields, beam)
