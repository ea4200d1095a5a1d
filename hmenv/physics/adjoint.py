"""Exact adjoint sensitivities of a loss on the static equilibria to every input of a Design.

At a converged equilibrium u_k of field step k the energy gradient vanishes,
g(u_k; M, B_k, G) = 0. By the implicit function theorem du_k/dp = -K_k^-1 dg/dp, with K_k the
exact tangent (Hessian) there, so for a loss L of the node positions

    dL/dp = -sum_k lambda_k . dg/dp,   K_k lambda_k = dL/dx_k   (one back-substitution per step).

Each step's equilibrium depends on the design directly: the previous step only picks the branch
the ramp follows, so while the branch is kept there is no chain through earlier steps. The
magnetic potential is bilinear in M and B, so dg/dM and dg/dB are exact; every stiffness is
proportional to the element's shear modulus G, so dg/dG_e is element e's elastic gradient over
G_e. Where a step jumped (a snap-through or a departure from an unstable state: a small change
of the design can move the landing discontinuously) or its tangent is not positive definite, the
gradient is undefined: it is NaN, with the reason in :attr:`DesignGradient.reason`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numba import get_num_threads

from ..design import Design, DesignBatch
from ..validation import finite_array
from .banded import cholesky_inplace, cholesky_solve_inplace
from .kernels import HESSIAN, assemble, design_sensitivities, element_workspace
from .prepare import design_properties, is_planar, kernel_rod, prepared_model
from .result import BatchResult, SimulationResult
from .workqueue import thread_pool

if TYPE_CHECKING:
    from ..structure import Structure


@dataclass(frozen=True, eq=False)
class DesignGradient:
    """Derivatives of a loss with respect to the inputs of a :class:`~hmenv.design.Design`.

    Attributes:
        magnetization: (n_elements, 3) dL/dM, per A/m (reference frame).
        fields: (n_steps, 3) dL/dB_k, per T.
        shear_modulus: (n_elements,) dL/dG_e, per Pa.
        reason: per step, "" where its contribution is defined, otherwise why not (those
            steps make ``fields[k]`` and every magnetization and shear-modulus entry NaN).
    """

    magnetization: np.ndarray
    fields: np.ndarray
    shear_modulus: np.ndarray
    reason: tuple[str, ...]

    @property
    def defined(self) -> bool:
        return not any(self.reason)


def adjoint(
    structure: Structure, design: Design, result: SimulationResult, dloss_dnodes: np.ndarray
) -> DesignGradient:
    """dL/d(design) at the equilibria of ``result``, given ``dloss_dnodes`` = dL/dx.

    Args:
        structure: the :class:`hmenv.Structure` the result was solved on.
        design: the :class:`hmenv.Design` it was solved for.
        result: its static :class:`SimulationResult` (every step converged).
        dloss_dnodes: (n_steps, n_nodes, 3) dL/dx_k, per m: the loss's derivative with respect
            to each step's node positions.

    Planar equilibria (a problem symmetric about the x-z plane that stayed in it) under a loss
    with no y component use the in-plane tangent, every other state the full 3-D tangent.
    """
    if not isinstance(result, SimulationResult):
        raise ValueError(f"result: expected a SimulationResult, got {type(result).__name__}")
    design.check_fits(structure)
    n_steps, n_nodes = design.n_steps, structure.n_nodes
    shape = (n_steps, n_nodes, 3)
    if result.nodes.shape != shape:
        raise ValueError(f"result: holds nodes {result.nodes.shape}, the design needs {shape}")
    dloss = finite_array("dloss_dnodes", dloss_dnodes, shape)
    if result.solver != "static":
        raise ValueError("result: the adjoint needs the static solver's exact equilibria")
    failed = np.flatnonzero(~np.asarray(result.converged, bool))
    if failed.size:
        k = int(failed[0])
        raise ValueError(f"result: field step {k} did not converge ({result.reason[k]})")
    state = _State(result.nodes, result.rotations, result.jumped, result.left_plane)
    return _gradient(structure, design, state, dloss)


def adjoint_batch(
    structure: Structure, designs: DesignBatch, result: BatchResult, dloss_dnodes: np.ndarray
) -> list[DesignGradient]:
    """:func:`adjoint` of every design of a batch solve, on all cores.

    Args:
        structure: the :class:`hmenv.Structure` the batch was solved on.
        designs: the :class:`~hmenv.design.DesignBatch` of D designs it was solved for.
        result: its static :class:`BatchResult`.
        dloss_dnodes: (D, n_steps, n_nodes, 3) dL/dx per m, one row per design.

    A design whose row of ``dloss_dnodes`` is zero gets a zero gradient without a solve; one
    with a step that did not converge gets NaN, with the reason per step.
    """
    if not isinstance(result, BatchResult):
        raise ValueError(f"result: expected a BatchResult, got {type(result).__name__}")
    n = len(designs)
    shape = (n, designs.n_steps, structure.n_nodes, 3)
    if result.nodes.shape != shape:
        raise ValueError(f"result: holds nodes {result.nodes.shape}, the designs need {shape}")
    dloss = finite_array("dloss_dnodes", dloss_dnodes, shape)
    if result.solver != "static":
        raise ValueError("result: the adjoint needs the static solver's exact equilibria")
    batch_designs = [designs[i] for i in range(n)]
    batch_designs[0].check_fits(structure)

    def row(i: int) -> DesignGradient:
        design = batch_designs[i]
        if not result.converged[i].all():
            return _filled(structure, design, result.converged[i], np.nan)
        if not dloss[i].any():
            return _filled(structure, design, result.converged[i], 0.0)
        state = _State(result.nodes[i], result.rotations[i], result.jumped[i],
                       result.left_plane[i])  # fmt: skip
        return _gradient(structure, design, state, dloss[i])

    n_workers = min(get_num_threads(), n)
    if n_workers <= 1:
        return [row(i) for i in range(n)]
    return list(thread_pool(n_workers).map(row, range(n)))


class _State(NamedTuple):
    """The converged equilibria of one design: what :func:`_gradient` reads of a result."""

    nodes: np.ndarray  # (n_steps, n_nodes, 3) m
    rotations: np.ndarray  # (n_steps, n_nodes, 3, 3)
    jumped: np.ndarray  # (n_steps,) bool
    left_plane: np.ndarray  # (n_steps,) bool


def _filled(
    structure: Structure, design: Design, converged: np.ndarray, fill: float
) -> DesignGradient:
    """A gradient of ``fill`` everywhere (0: no loss on the design; NaN: a step did not
    converge, named in the reasons)."""
    reason = tuple("" if ok or fill == 0.0 else "the step did not converge" for ok in converged)
    return DesignGradient(
        np.full((structure.n_elements, 3), fill),
        np.full((design.n_steps, 3), fill),
        np.full(structure.n_elements, fill),
        reason,
    )


def _gradient(
    structure: Structure, design: Design, state: _State, dloss: np.ndarray
) -> DesignGradient:
    """The adjoint of one design at its converged ``state`` (checked by the callers)."""
    n_steps = design.n_steps
    props = design_properties(structure, design, prepared_model(structure, False).properties)
    symmetric = is_planar(structure, [design])
    grad_m = np.zeros((structure.n_elements, 3))
    grad_b = np.zeros((n_steps, 3))
    grad_s = np.zeros(structure.n_elements)
    reasons = []
    ws = element_workspace()
    for k in range(n_steps):
        reason = ""
        if state.jumped[k]:
            reason = "the step jumped: its landing state is not differentiable"
        # In the plane, the in-plane tangent alone is exact where the loss does not pull out of
        # it: the out-of-plane response then contributes nothing (d/dM_y = d/dB_y = 0).
        planar = symmetric and not state.left_plane[k] and not dloss[k, :, 1].any()
        model = prepared_model(structure, planar).model  # the solver's DOF numbering
        rod = kernel_rod(structure, props, design.magnetization, model.dof, planar)
        x = np.ascontiguousarray(state.nodes[k])
        r = np.ascontiguousarray(state.rotations[k])
        field = np.ascontiguousarray(design.fields[k], float)
        n, bw = model.n, model.bw
        band = np.empty((n, bw + 1))
        assemble(x, r, rod, field, HESSIAN, np.empty(n), band, ws)
        if not reason and cholesky_inplace(band, model.profile) >= 0:
            reason = "the tangent is not positive definite: not a stable equilibrium"
        reasons.append(reason)
        if reason:
            grad_b[k] = np.nan
            grad_m[:] = np.nan
            grad_s[:] = np.nan
            continue
        lam = np.zeros(n)
        for c in range(3):
            held = model.dof[:, c]
            free = held >= 0
            lam[held[free]] = dloss[k, free, c]
        cholesky_solve_inplace(band, model.profile, lam)
        d_mag, d_field, d_stiff = np.zeros_like(grad_m), np.zeros(3), np.zeros_like(grad_s)
        design_sensitivities(x, r, rod, field, lam, d_mag, d_field, d_stiff, ws)
        grad_m -= d_mag
        grad_b[k] = -d_field
        grad_s -= d_stiff
    # Every stiffness is proportional to G: dg/dG_e = g_e^elastic / G_e.
    shear = _shear_modulus(structure, design)
    return DesignGradient(grad_m, grad_b, grad_s / shear, tuple(reasons))


def _shear_modulus(structure: Structure, design: Design) -> np.ndarray:
    """(n_elements,) Pa, the shear modulus each element is solved with."""
    g = structure.shear_modulus if design.shear_modulus is None else design.shear_modulus
    return np.broadcast_to(np.asarray(g, float), (structure.n_elements,))
