"""The shape error of paper Eq. 14 and its multi-step sum, Eq. 17."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt


def relative_error(nodes: npt.ArrayLike, target_nodes: npt.ArrayLike) -> np.ndarray:
    """Eq. 14: ``sum_i |x_target_i - x_i| / sum_i |x_target_i|`` (3-D Euclidean norms).

    ``nodes``: (..., n_nodes, 3) m; ``target_nodes``: (n_nodes, 3) or broadcastable. Returns a
    float array of shape ``...`` (a 0-d array for one shape). Dimensionless (1.0 = 100 %).
    """
    nodes = np.asarray(nodes, float)
    target = np.asarray(target_nodes, float)
    if nodes.shape[-2:] != target.shape[-2:]:
        raise ValueError(f"target_nodes: shape {target.shape} does not match nodes {nodes.shape}")
    num = np.linalg.norm(nodes - target, axis=-1).sum(axis=-1)
    den = np.linalg.norm(target, axis=-1).sum(axis=-1)
    return num / den


def total_error(nodes: npt.ArrayLike, targets: npt.ArrayLike) -> np.ndarray:
    """Eq. 17: the sum over field steps of Eq. 14.

    ``nodes``: (..., n_steps, n_nodes, 3) m; ``targets``: (n_steps, n_nodes, 3) m.
    """
    return relative_error(nodes, targets).sum(axis=-1)


def relative_error_gradient(nodes: npt.ArrayLike, target_nodes: npt.ArrayLike) -> np.ndarray:
    """d(Eq. 14)/d(nodes), per m, shape of ``nodes`` (..., n_nodes, 3).

    ``(x_i - x_target_i) / |x_i - x_target_i| / sum_j |x_target_j|``; 0 at a node that sits on
    its target (a subgradient: the norm has no derivative there).
    """
    nodes = np.asarray(nodes, float)
    target = np.asarray(target_nodes, float)
    diff = nodes - target
    dist = np.linalg.norm(diff, axis=-1, keepdims=True)
    den = np.linalg.norm(target, axis=-1).sum(axis=-1)[..., None, None]
    return np.divide(diff, dist * den, out=np.zeros_like(diff), where=dist > 0)
