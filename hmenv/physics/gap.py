"""The equilibrium gap: where a design would move a planar beam held at its target, to first order.

Inverse statics turns the design problem around. Hold the beam in the target shape and ask what
out-of-balance load a design leaves there: the energy gradient g(x_t; M, B, G) of the discrete
rod at the target state. One Newton step of the elastic tangent, delta = K^-1 g, is how far the
beam moves off the target to first order, so ``x_t - delta`` predicts the design's equilibrium
without a solve. The magnetic potential is bilinear in M and B and every stiffness is
proportional to G, so g is linear in G and bilinear in (M, B), and with K fixed at the target the
prediction for any design is a few matrix products (microseconds, against a solve's 0.2 ms).

The target state. The target nodes are first made inextensible (each chord rescaled to its
element's length, the beam keeping its directions), then each node's rotation follows from the
Kirchhoff constraint: a uniform field puts no net force on any part of the beam, so every element
carries no shear and no stretch at equilibrium, which holds its nodes' mean rotation along its
chord (theta_A + theta_B = 2 beta_e, from the clamp). At that state the elastic forces vanish
exactly and only moments are out of balance; at a design's own equilibrium the gap is zero.

What it does not know: stability in 3-D and the path. A design can hold the target as an
equilibrium that the field ramp from the straight beam never reaches (another branch), or that
is unstable; only a solve tells. It is a proposal for a search, which the true solves then rank.

Scope: a chain of elements clamped at node 0, in the x-z plane (the paper's cantilevers), with
magnetizations and fields in that plane.
"""

from __future__ import annotations

from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from ..layout import STIFFNESS_COLUMNS
from ..validation import finite_array
from .banded import cholesky_inplace, cholesky_solve_inplace
from .kernels import GRADIENT, HESSIAN, Rod, assemble, element_workspace, magnetic_gradient
from .prepare import kernel_rod, prepared_model, structure_is_planar

if TYPE_CHECKING:
    from ..structure import Structure

#: The in-plane components (x, z) of magnetizations and fields the gap is linear in.
IN_PLANE = (0, 2)


def _chain_clamped_at_0(structure: Structure) -> bool:
    conn = structure.elements
    chain = np.array_equal(conn, np.stack([np.arange(len(conn)), np.arange(1, len(conn) + 1)], 1))
    return chain and np.array_equal(np.asarray(structure.clamped), [0])


def chord_rotations(reference: np.ndarray, chords: np.ndarray) -> np.ndarray:
    """(n_el,) rad: how far each of ``chords`` (n_el, 3) is turned from its ``reference`` chord
    (n_el, 3) in the x-z plane, about +y (which turns x towards -z), unwrapped along the chain."""
    return np.unwrap(
        np.arctan2(-chords[:, 2], chords[:, 0]) - np.arctan2(-reference[:, 2], reference[:, 0])
    )


def kirchhoff_state(structure: Structure, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(nodes (n_nodes, 3) m, rotations (n_nodes, 3, 3)): the inextensible, unshearable planar
    state closest to ``target`` (n_nodes, 3) m, as the module docstring describes."""
    ref = np.diff(structure.nodes, axis=0)
    chord = np.diff(target, axis=0)
    lengths = np.linalg.norm(ref, axis=1)
    chord = chord / np.linalg.norm(chord, axis=1)[:, None] * lengths[:, None]
    nodes = np.vstack([target[:1], target[0] + np.cumsum(chord, axis=0)])
    beta = chord_rotations(ref, chord)
    theta = np.zeros(len(nodes))
    for e, b in enumerate(beta):
        theta[e + 1] = 2.0 * b - theta[e]
    c, s = np.cos(theta), np.sin(theta)
    rot = np.zeros((len(nodes), 3, 3))
    rot[:, 0, 0] = rot[:, 2, 2] = c
    rot[:, 0, 2], rot[:, 2, 0], rot[:, 1, 1] = s, -s, 1.0
    return np.ascontiguousarray(nodes), rot


class EquilibriumGap:
    """Predicted equilibria of designs of a planar cantilever, from its targets (module docs).

    Args:
        structure: a chain of elements clamped at node 0, in the x-z plane (a
            :class:`hmenv.Beam`).
        targets: (n_steps, n_nodes, 3) m, the target nodes of each field step (y = 0).

    For a design (magnetization (n_el, 3) A/m, fields (n_steps, 3) T, shear modulus (n_el,) Pa
    or None for the structure's), :meth:`predicted_nodes` is x_t - K^-1 g per step and
    :meth:`value_and_grad` the gap's size, the sum over steps of n_nodes |x - x_target|^2 /
    (sum_i |x_target_i|)^2 (the square of Eq. 14's error where every node is equally far off,
    and an upper bound of it otherwise), with its exact derivatives.
    """

    def __init__(self, structure: Structure, targets: np.ndarray) -> None:
        if not (structure_is_planar(structure) and _chain_clamped_at_0(structure)):
            raise ValueError(
                "structure: the equilibrium gap needs a chain of elements clamped at node 0 in "
                "the x-z plane"
            )
        n_nodes, n_el = structure.n_nodes, structure.n_elements
        targets = finite_array("targets", targets, (None, n_nodes, 3))
        if np.abs(targets[..., 1]).max() > 0.0:
            raise ValueError("targets: the equilibrium gap needs planar targets (y = 0)")
        self.structure = structure
        self.targets = targets
        model, props = prepared_model(structure, True)
        n = model.n
        self.shear_modulus = np.broadcast_to(np.asarray(structure.shear_modulus, float), (n_el,))
        ws = element_workspace()
        band = np.empty((n, model.bw + 1))
        no_band = np.empty((0, model.bw + 1))  # a gradient-only assembly writes no tangent
        steps = targets.shape[0]
        # Predicted node offsets: x - x_target = offset - elastic @ s - sum magnetic M B.
        self.offset = np.zeros((steps, n_nodes, 3))
        self.elastic = np.zeros((steps, n_nodes, 3, n_el))
        self.magnetic = np.zeros((steps, n_nodes, 3, n_el, 2, 2))
        place = [(node, c, model.dof[node, c]) for node in range(n_nodes) for c in IN_PLANE]
        place = [(node, c, g) for node, c, g in place if g >= 0]
        zero = np.zeros((n_el, 3))

        def planar_rod(properties: np.ndarray, magnetization: np.ndarray) -> Rod:
            return kernel_rod(structure, properties, magnetization, model.dof, True)

        for k in range(steps):
            x, r = kirchhoff_state(structure, targets[k])
            self.offset[k] = x - targets[k]
            assemble(x, r, planar_rod(props, zero), np.zeros(3), HESSIAN, np.empty(n), band, ws)
            if cholesky_inplace(band, model.profile) >= 0:
                raise ValueError(f"targets: step {k}'s shape has no definite elastic tangent")

            def displacement(g: np.ndarray, out: np.ndarray) -> None:
                cholesky_solve_inplace(band, model.profile, g)
                for node, c, j in place:
                    out[node, c] = g[j]

            for e in range(n_el):
                alone = props.copy()
                alone[np.arange(n_el) != e, STIFFNESS_COLUMNS] = 0.0
                g = np.zeros(n)
                assemble(x, r, planar_rod(alone, zero), np.zeros(3), GRADIENT, g, no_band, ws)
                displacement(g, self.elastic[k, :, :, e])
                for i, mc in enumerate(IN_PLANE):
                    unit = zero.copy()
                    unit[e, mc] = 1.0
                    rod = planar_rod(props, unit)
                    for j, bc in enumerate(IN_PLANE):
                        field = np.zeros(3)
                        field[bc] = 1.0
                        magnetic_gradient(r, rod, field, g, ws)
                        displacement(g, self.magnetic[k, :, :, e, i, j])
        self.scale = n_nodes / np.linalg.norm(targets, axis=-1).sum(axis=-1) ** 2  # (steps,)

    @property
    def n_steps(self) -> int:
        return self.targets.shape[0]

    def _check(
        self, magnetization: np.ndarray, fields: np.ndarray, shear_modulus: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n_el = self.structure.n_elements
        m = finite_array("magnetization", magnetization, (n_el, 3))
        b = finite_array("fields", fields, (self.n_steps, 3))
        if np.abs(m[:, 1]).max(initial=0.0) > 0.0 or np.abs(b[:, 1]).max(initial=0.0) > 0.0:
            raise ValueError(
                "magnetization: the equilibrium gap is planar (no y components in it or the fields)"
            )
        s = np.ones(n_el)
        if shear_modulus is not None:
            s = finite_array("shear_modulus", shear_modulus, (n_el,)) / self.shear_modulus
        return m[:, IN_PLANE], b[:, IN_PLANE], s

    def offsets(
        self, magnetization: np.ndarray, fields: np.ndarray, shear_modulus: np.ndarray | None = None
    ) -> np.ndarray:
        """(n_steps, n_nodes, 3) m: predicted nodes minus target nodes."""
        m, b, s = self._check(magnetization, fields, shear_modulus)
        return (
            self.offset
            - self.elastic @ s
            - np.einsum("knceij,ei,kj->knc", self.magnetic, m, b, optimize=True)
        )

    def predicted_nodes(
        self, magnetization: np.ndarray, fields: np.ndarray, shear_modulus: np.ndarray | None = None
    ) -> np.ndarray:
        """(n_steps, n_nodes, 3) m: the equilibrium the gap predicts, step by step."""
        return self.targets + self.offsets(magnetization, fields, shear_modulus)

    def value_and_grad(
        self, magnetization: np.ndarray, fields: np.ndarray, shear_modulus: np.ndarray | None = None
    ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """(value, d/dM (n_el, 3) per A/m, d/dB (n_steps, 3) per T, d/dG (n_el,) per Pa)."""
        m, b, _ = self._check(magnetization, fields, shear_modulus)
        off = self.offsets(magnetization, fields, shear_modulus)
        weighted = 2.0 * self.scale[:, None, None] * off
        value = float((self.scale * (off**2).sum(axis=(1, 2))).sum())
        d_m = np.zeros((self.structure.n_elements, 3))
        d_b = np.zeros((self.n_steps, 3))
        mb = np.einsum("knc,knceij->keij", weighted, self.magnetic, optimize=True)
        d_m[:, IN_PLANE] = -np.einsum("keij,kj->ei", mb, b)
        d_b[:, IN_PLANE] = -np.einsum("keij,ei->kj", mb, m)
        d_g = -np.einsum("knc,knce->e", weighted, self.elastic) / self.shear_modulus
        return value, d_m, d_b, d_g

    @cached_property
    def _flat(self) -> np.ndarray:
        return self.magnetic.reshape(self.n_steps, -1, self.structure.n_elements, 2, 2)

    def linear_form(
        self, fields: np.ndarray, shear_modulus: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(a (p,), J (p, n_el, 2)) with the gap's value ``|a - J . M_xz|^2`` at fixed ``fields``
        and shear modulus, M_xz (n_el, 2) the in-plane magnetization: a least-squares form for
        searches over sets of magnetizations (p = n_steps * n_nodes * 3)."""
        zeros = np.zeros((self.structure.n_elements, 3))
        _, b, s = self._check(zeros, fields, shear_modulus)
        w = np.sqrt(self.scale)[:, None]
        a = w * (self.offset - self.elastic @ s).reshape(self.n_steps, -1)
        jac = w[:, :, None, None] * np.einsum("kpeij,kj->kpei", self._flat, b)
        return a.ravel(), jac.reshape(-1, self.structure.n_elements, 2)
