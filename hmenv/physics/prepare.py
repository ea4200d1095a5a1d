"""The structure's kernel model: what the static solver, the adjoint and the equilibrium gap share.

A structure's free-DOF numbering (:class:`DofMap`), the kernel :data:`newton.Model` built from it
and the default element constants (a :class:`StructureModel`) are made once per structure
(structures are immutable) and cached here, so every caller factors the same tangent in the same
DOF order. The public prepared model, :class:`hmenv.PreparedModel` (``hmenv.prepare``), builds
on it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import reverse_cuthill_mckee

from ..layout import OUT_OF_PLANE_COMPONENTS, PLANAR_COMPONENTS, SPATIAL_COMPONENTS
from . import newton
from .kernels import Rod

if TYPE_CHECKING:
    from ..design import Design, DesignBatch
    from ..structure import Structure


@dataclass(frozen=True, eq=False)
class DofMap:
    """Free-DOF numbering: ``index[node, c]`` is the equation of component c of ``node``
    (0-2: translations, N; 3-5: rotations, N m), or -1 where it is held (a clamp, a pin's
    translations, or the symmetry of a planar problem). Nodes are ordered by reverse
    Cuthill-McKee for a narrow band; ``node_index`` numbers the nodes that can move (-1: fixed
    in place) in the same order. ``profile`` (2, n_dofs) and ``node_profile`` (2, movable
    nodes) are the envelopes of the tangent and of the node graph (see :mod:`.banded`).
    """

    index: np.ndarray
    n_dofs: int
    bandwidth: int
    planar: bool
    node_index: np.ndarray
    node_bandwidth: int
    profile: np.ndarray
    node_profile: np.ndarray

    @classmethod
    def of(
        cls, structure: Structure, planar: bool = False, components: Sequence[int] | None = None
    ) -> DofMap:
        """The numbering of ``structure``'s free DOFs: the x-z plane's (``planar``), all six
        per node, or the node ``components`` given (e.g. layout.OUT_OF_PLANE_COMPONENTS)."""
        conn = structure.elements
        adj = sp.coo_matrix(
            (np.ones(conn.shape[0]), (conn[:, 0], conn[:, 1])), shape=(structure.n_nodes,) * 2
        )
        order = reverse_cuthill_mckee((adj + adj.T).tocsr(), symmetric_mode=True)
        if order[0] > order[-1]:
            order = order[::-1]  # a chain keeps its natural order (same bandwidth)
        if components is None:
            components = PLANAR_COMPONENTS if planar else SPATIAL_COMPONENTS
        active = np.zeros((structure.n_nodes, 6), bool)
        active[:, list(components)] = True
        active[structure.pinned, :3] = False
        active[structure.clamped] = False
        index = -np.ones((structure.n_nodes, 6), np.int64)
        ordered = active[order]
        index[order] = np.where(ordered, np.cumsum(ordered).reshape(ordered.shape) - 1, -1)
        ends = index[conn].reshape(conn.shape[0], 12).astype(float)
        ends[ends < 0] = np.nan
        spread = np.nanmax(ends, axis=1) - np.nanmin(ends, axis=1)
        bandwidth = int(np.nanmax(spread, initial=0)) if np.any(np.isfinite(spread)) else 0
        movable = np.asarray(active[:, :3].any(axis=1))
        node_index = -np.ones(structure.n_nodes, np.int64)
        node_index[order[movable[order]]] = np.arange(int(movable.sum()))
        both = (node_index[conn[:, 0]] >= 0) & (node_index[conn[:, 1]] >= 0)
        node_spread = np.abs(node_index[conn[both, 0]] - node_index[conn[both, 1]])
        n_dofs = int(active.sum())
        return cls(
            index=index,
            n_dofs=n_dofs,
            bandwidth=bandwidth,
            planar=planar,
            node_index=node_index,
            node_bandwidth=int(node_spread.max(initial=0)),
            profile=envelope(n_dofs, index[conn].reshape(conn.shape[0], 12)),
            node_profile=envelope(int(movable.sum()), node_index[conn]),
        )


def envelope(n: int, groups: np.ndarray) -> np.ndarray:
    """(2, n) int64 profile (see :mod:`.banded`) of a symmetric n x n matrix in which the
    indices in each row of ``groups`` (k, g) int (-1: none) are coupled to one another."""
    first = np.arange(n)
    coupled = groups >= 0
    low = np.where(coupled, groups, n).min(axis=1, keepdims=True)  # each group's first index
    np.minimum.at(first, groups[coupled], np.broadcast_to(low, groups.shape)[coupled])
    # Column i may be nonzero down to the last row whose first column is at or before i.
    reach = np.full(n, -1)
    np.maximum.at(reach, first, np.arange(n))
    return np.stack([first, np.maximum.accumulate(reach)]).astype(np.int64)


@lru_cache(maxsize=64)
def structure_is_planar(structure: Structure) -> bool:
    """True if every node is at y = 0 and every element's width axis d2 is along y."""
    return not structure.nodes[:, 1].any() and bool(
        np.allclose(np.abs(structure.frames[:, 1, 1]), 1.0, rtol=0, atol=1e-12)
    )


def is_planar(structure: Structure, designs: Sequence[Design | DesignBatch]) -> bool:
    """True if the problem is symmetric about the x-z plane: nodes at y = 0, every element's
    width axis d2 along y, and all magnetizations and fields in the x-z plane. Such a problem's
    equilibrium path stays in the plane (the paper's explicit dynamics keeps it there exactly)."""
    # count_nonzero: a third of the time of any() on these small strided views.
    return structure_is_planar(structure) and all(
        not np.count_nonzero(d.magnetization[..., 1]) and not np.count_nonzero(d.fields[..., 1])
        for d in designs
    )


class StructureModel(NamedTuple):
    """A structure's kernel inputs: ``model`` the :data:`newton.Model` (its DOF numbering,
    bands and envelopes) and ``properties`` (n_elements, 7) its default element constants
    (layout.PROPERTY_COLUMNS, under the structure's own shear moduli)."""

    model: newton.Model
    properties: np.ndarray


@lru_cache(maxsize=64)
def prepared_model(structure: Structure, planar: bool) -> StructureModel:
    """The :class:`StructureModel` of ``structure``, in the x-z plane's DOFs (``planar``, with
    the out-of-plane numbering that certifies 3-D stability) or in all six per node; made once
    per structure."""
    dofs = DofMap.of(structure, planar=planar)
    out = DofMap.of(structure, components=OUT_OF_PLANE_COMPONENTS) if planar else None
    model = newton.Model(
        nodes0=structure.nodes,
        conn=structure.elements,
        frames=structure.frames,
        dof=dofs.index,
        n=dofs.n_dofs,
        bw=dofs.bandwidth,
        profile=dofs.profile,
        planar=dofs.planar,
        node_index=dofs.node_index,
        node_bw=dofs.node_bandwidth,
        node_profile=dofs.node_profile,
        inv_len=newton.inverse_node_lengths(structure.nodes, structure.elements),
        dof_out=dofs.index if out is None else out.index,
        n_out=0 if out is None else out.n_dofs,
        bw_out=0 if out is None else out.bandwidth,
        profile_out=np.zeros((2, 0), np.int64) if out is None else out.profile,
        chain=False,
    )
    return StructureModel(model, structure.element_properties())


def kernel_rod(
    structure: Structure,
    properties: np.ndarray,
    magnetization: np.ndarray,
    dof: np.ndarray,
    planar: bool,
) -> Rod:
    """The kernels' :data:`~hmenv.physics.kernels.Rod` of ``structure`` (not a chain), with
    ``properties`` (n_elements, 7) and ``magnetization`` (n_elements, 3) A/m under the DOF
    numbering ``dof`` (n_nodes, 6), its arrays of the types the solver's own rod has (the
    properties read-only): a kernel called from Python then reuses the solver's compiled code,
    where another type would compile it again (about 20 s cold)."""
    props = np.ascontiguousarray(properties, float).view()
    props.setflags(write=False)
    mag = np.array(magnetization, float, order="C")
    return Rod(structure.elements, structure.frames, props, mag, dof, planar, False)


def design_properties(structure: Structure, design: Design, default: np.ndarray) -> np.ndarray:
    """(n_elements, 7) element constants of ``design`` on ``structure``: ``default`` (the
    :class:`StructureModel`'s ``properties``) unless the design sets its own shear moduli."""
    if design.shear_modulus is None:
        return default
    return structure.element_properties(design.shear_modulus)
