"""The shape error of paper Eq. 14, its multi-step sum (Eq. 17) and the penalised score.

:func:`score` charges a field step whose solve did not converge :func:`nonconverged_error`
instead of its Eq. 14 error. A *comparison* says which nodes are compared with which:
:data:`WHOLE` (the default, every node as solved: the paper's cantilevers), :class:`Aligned`
(every node after the best rigid alignment of the whole structure, Kabsch) or :class:`Arms`
(each arm in its own frame; the error of a step is the mean over arms of Eq. 14).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from .validation import finite_array, positive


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


def relative_error_target_gradient(nodes: npt.ArrayLike, target_nodes: npt.ArrayLike) -> np.ndarray:
    """d(Eq. 14)/d(target_nodes), per m, shape (..., n_nodes, 3) of the broadcast pair.

    With D = sum_j |x_target_j| and E the error: ``-(x_i - x_target_i) / |x_i - x_target_i| / D
    - E x_target_i / |x_target_i| / D`` (each norm's subgradient 0 where it vanishes).
    """
    nodes = np.asarray(nodes, float)
    target = np.broadcast_to(np.asarray(target_nodes, float), nodes.shape)
    norm = np.linalg.norm(target, axis=-1, keepdims=True)
    den = norm.sum(axis=-2, keepdims=True)
    error = relative_error(nodes, target)[..., None, None]
    unit = np.divide(target, norm, out=np.zeros_like(target), where=norm > 0)
    return -relative_error_gradient(nodes, target) - error * unit / den


def nonconverged_error(targets: npt.ArrayLike, length: float) -> np.ndarray:
    """Error charged to a non-converged step: ``1 + (N + 1) L / sum_i |x_target_i|``.

    ``targets``: (..., n_steps, n_nodes, 3) m; returns (..., n_steps). For a cantilever of
    length L every node lies within L of the clamp, so this is at least the error of any shape
    it can take.
    """
    t = np.asarray(targets, float)
    return 1.0 + t.shape[-2] * float(length) / np.linalg.norm(t, axis=-1).sum(axis=-1)


def _kabsch_rotation(x: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, S) of :func:`kabsch`: the rotation (..., 3, 3) and the symmetric ``R^T H^T`` (..., 3, 3),
    with H the covariance of the centred ``x`` and ``t`` (..., n, 3)."""
    h = np.einsum("...ni,...nj->...ij", x, t)  # (..., 3, 3) covariance
    u, sigma, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.einsum("...ij,...jk->...ik", u, vt)))
    flip = np.ones((*d.shape, 3))
    flip[..., 2] = np.where(d == 0, 1.0, d)
    r = np.einsum("...ji,...j,...kj->...ik", vt, flip, u)  # V diag(1, 1, d) U^T
    s = np.einsum("...ij,...j,...kj->...ik", u, flip * sigma, u)  # U diag(1, 1, d) Σ U^T
    return r, s


def kabsch(nodes: npt.ArrayLike, targets: npt.ArrayLike) -> np.ndarray:
    """``nodes`` moved rigidly onto ``targets`` by the least-squares rotation and shift (Kabsch).

    ``nodes``: (..., n, 3) m; ``targets``: (n, 3) or (..., n, 3) m; returns (..., n, 3) m,
    ``R (x - mean x) + mean t`` with R the proper rotation minimising ``sum |R x_i + c - t_i|²``.
    """
    x = np.asarray(nodes, float)
    t = np.broadcast_to(np.asarray(targets, float), x.shape)
    cx, ct = x.mean(axis=-2, keepdims=True), t.mean(axis=-2, keepdims=True)
    r, _ = _kabsch_rotation(x - cx, t - ct)
    return np.einsum("...ij,...nj->...ni", r, x - cx) + ct


def kabsch_vjp(nodes: npt.ArrayLike, targets: npt.ArrayLike, grad: npt.ArrayLike) -> np.ndarray:
    """The gradient with respect to ``nodes`` of a loss of ``kabsch(nodes, targets)``.

    ``grad``: (..., n, 3), the loss's gradient with respect to the aligned nodes; returns
    (..., n, 3). The rotation's derivative is that of the polar factor: with ``H^T = R S``,
    ``R^T dR = [w]_x`` and ``((tr S) I - S) w = axial(R^T dH^T - dH R)``. Undefined (inf or
    NaN) where the alignment is not unique (``tr S I - S`` singular: a degenerate shape).
    """
    direct, dl_dh, _, tc = _kabsch_pullback(nodes, targets, grad)
    return direct + np.einsum("...ij,...nj->...ni", dl_dh, tc)


def kabsch_target_vjp(
    nodes: npt.ArrayLike, targets: npt.ArrayLike, grad: npt.ArrayLike
) -> np.ndarray:
    """The gradient with respect to ``targets`` (..., n, 3) of a loss of
    ``kabsch(nodes, targets)`` through the alignment alone (the centroid it moves onto and
    the rotation); ``grad`` as in :func:`kabsch_vjp`."""
    _, dl_dh, xc, _ = _kabsch_pullback(nodes, targets, grad)
    g = np.asarray(grad, float)
    shift = np.broadcast_to(g.mean(axis=-2, keepdims=True), g.shape)  # d(mean t)/dt_i = I / n
    return shift + np.einsum("...ji,...nj->...ni", dl_dh, xc)  # H = sum_i xc_i tc_i^T


def _kabsch_pullback(nodes, targets, grad) -> tuple[np.ndarray, ...]:
    """(direct, dL/dH, xc, tc) of :func:`kabsch_vjp`: the gradient on the centred nodes at a
    fixed rotation, the gradient on the covariance ``H = sum_i xc_i tc_i^T`` (..., 3, 3), and
    the centred nodes and targets."""
    x = np.asarray(nodes, float)
    t = np.broadcast_to(np.asarray(targets, float), x.shape)
    g = np.asarray(grad, float)
    xc = x - x.mean(axis=-2, keepdims=True)
    tc = t - t.mean(axis=-2, keepdims=True)
    r, s = _kabsch_rotation(xc, tc)
    direct = np.einsum("...ji,...nj->...ni", r, g)  # R^T g_i
    direct -= direct.mean(axis=-2, keepdims=True)
    # dL = <C, R^T dR> with C = R^T P^T, P = sum_i x_i g_i^T; only C's skew part counts.
    c = np.einsum("...ji,...nk,...nj->...ik", r, xc, g)  # R^T (sum_i g_i x_i^T)
    c_axial = np.stack(
        [c[..., 2, 1] - c[..., 1, 2], c[..., 0, 2] - c[..., 2, 0], c[..., 1, 0] - c[..., 0, 1]],
        axis=-1,
    )
    k = np.trace(s, axis1=-2, axis2=-1)[..., None, None] * np.eye(3) - s
    z = np.linalg.solve(k, c_axial[..., None])[..., 0]
    zx = np.zeros((*z.shape[:-1], 3, 3))
    zx[..., 0, 1], zx[..., 0, 2], zx[..., 1, 2] = -z[..., 2], z[..., 1], -z[..., 0]
    zx[..., 1, 0], zx[..., 2, 0], zx[..., 2, 1] = z[..., 2], -z[..., 1], z[..., 0]
    dl_dh = -np.einsum("...ij,...kj->...ik", zx, r)  # -[z]_x R^T
    return direct, dl_dh, xc, tc


@dataclass(frozen=True)
class Whole:
    """Compare every node as solved with its target (the paper's cantilevers)."""

    def parts(self, nodes: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(..., 1, n_nodes, 3) nodes and targets, one part."""
        return nodes[..., None, :, :], np.asarray(targets, float)[..., None, :, :]

    def gradient(self, nodes: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """d(step error)/d(nodes), (..., n_nodes, 3) per m."""
        return relative_error_gradient(nodes, targets)

    def target_gradient(self, nodes: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """d(step error)/d(targets), (..., n_nodes, 3) per m."""
        return relative_error_target_gradient(nodes, targets)

    def reach(self, length: float) -> float:
        """m, the distance bound of :func:`nonconverged_error` for a structure of ``length``."""
        return length


@dataclass(frozen=True)
class Aligned:
    """Compare every node after the best rigid alignment of the whole structure onto its
    target (:func:`kabsch`): a free structure's shape, wherever and however turned it is."""

    def parts(self, nodes: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.broadcast_to(np.asarray(targets, float), nodes.shape)
        return kabsch(nodes, t)[..., None, :, :], t[..., None, :, :]

    def gradient(self, nodes: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """d(step error)/d(nodes), (..., n_nodes, 3) per m, through the alignment."""
        t = np.broadcast_to(np.asarray(targets, float), nodes.shape)
        return kabsch_vjp(nodes, t, relative_error_gradient(kabsch(nodes, t), t))

    def target_gradient(self, nodes: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """d(step error)/d(targets), (..., n_nodes, 3) per m: directly and through the
        alignment."""
        t = np.broadcast_to(np.asarray(targets, float), nodes.shape)
        aligned = kabsch(nodes, t)
        pull = kabsch_target_vjp(nodes, t, relative_error_gradient(aligned, t))
        return relative_error_target_gradient(aligned, t) + pull

    def reach(self, length: float) -> float:
        # A node lies within ``length`` (the total rod length) of any other, and the aligned
        # centroid sits on the target's, itself within ``length`` of the clamp.
        return 2.0 * length


@dataclass(frozen=True, eq=False)
class Arms:
    """Compare each arm in its own frame, ``Q^T (x - x_root)`` (as
    :meth:`hmenv.robots.Robot.arm_shapes`): the step error is the mean over arms of Eq. 14.

    Attributes:
        nodes: (k, n + 1) int, each arm's nodes from its root. rotations: (k, 3, 3), each
        arm's frame. length: m, an arm's length.
    """

    nodes: np.ndarray
    rotations: np.ndarray
    length: float

    def __post_init__(self):
        nodes = finite_array("nodes", self.nodes, (None, None), dtype=np.int64)
        rot = finite_array("rotations", self.rotations, (nodes.shape[0], 3, 3))
        object.__setattr__(self, "nodes", nodes)
        object.__setattr__(self, "rotations", rot)
        object.__setattr__(self, "length", float(positive("length", self.length)))

    def _frame(self, x: np.ndarray) -> np.ndarray:
        arm = x[..., self.nodes, :]
        arm = arm - arm[..., :1, :]
        return np.einsum("kji,...knj->...kni", self.rotations, arm)

    def parts(self, nodes: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._frame(nodes), self._frame(np.asarray(targets, float))

    def gradient(self, nodes: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """d(step error)/d(nodes), (..., n_nodes, 3) per m: the mean over arms, each through
        its frame (nodes of no arm get 0)."""
        x, t = self.parts(nodes, targets)
        return self._pull_back(relative_error_gradient(x, t), nodes.shape)

    def target_gradient(self, nodes: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """d(step error)/d(targets), (..., n_nodes, 3) per m, as :meth:`gradient`."""
        x, t = self.parts(nodes, targets)
        shape = np.broadcast_shapes(nodes.shape, np.shape(targets))
        return self._pull_back(relative_error_target_gradient(x, t), shape)

    def _pull_back(self, g_frame: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
        """The world-axes gradient (``shape``: (..., n_nodes, 3)) of the mean over arms of a
        per-arm error, from its gradient in the arm frames (..., k, n + 1, 3)."""
        g_frame = g_frame / self.nodes.shape[0]
        g_arm = np.einsum("kij,...knj->...kni", self.rotations, g_frame)  # Q g, world axes
        g_arm[..., :, 0, :] -= g_arm.sum(axis=-2)  # the root moves the whole arm
        lead = shape[:-2]
        out = np.zeros((int(np.prod(lead)), shape[-2], 3))
        per_node = np.moveaxis(g_arm.reshape(out.shape[0], -1, 3), 1, 0)  # (k (n + 1), L, 3)
        np.add.at(np.moveaxis(out, 1, 0), self.nodes.ravel(), per_node)  # a view of out
        return out.reshape(shape)

    def reach(self, length: float) -> float:
        return self.length


#: The default comparison: every node as solved.
WHOLE = Whole()
Comparison = Whole | Aligned | Arms


def step_errors(
    nodes: np.ndarray, targets: npt.ArrayLike, comparison: Comparison = WHOLE
) -> np.ndarray:
    """(..., n_steps) each step's error: the mean over the comparison's parts of Eq. 14.

    ``nodes``: (..., n_steps, n_nodes, 3) m; ``targets``: the same shape or broadcastable to it
    (e.g. (n_steps, n_nodes, 3)). Rows holding NaN give NaN.
    """
    return relative_error(*comparison.parts(nodes, np.asarray(targets, float))).mean(axis=-1)


class Score(NamedTuple):
    """Penalised errors of D designs over S steps (dimensionless)."""

    error: np.ndarray  # (D,) shape_error + penalty
    shape_error: np.ndarray  # (D,) Eq. 14 summed over the steps that converged
    penalty: np.ndarray  # (D,) nonconverged_error summed over the steps that did not
    step_errors: np.ndarray  # (D, S) Eq. 14, or the penalty where a step did not converge
    converged: np.ndarray  # (D, S) bool: converged with finite nodes and error


def _mean_of_parts(errors: np.ndarray) -> np.ndarray:
    """The mean over the last axis (a comparison's parts): ``errors.mean(axis=-1)`` to the
    bit (numpy's mean is this sum and division), without its Python wrapper, which costs
    more than the sum on a few steps of one design."""
    return errors.sum(axis=-1) / errors.shape[-1]


def score(
    nodes: npt.ArrayLike,
    converged: npt.ArrayLike,
    targets: npt.ArrayLike,
    length: float,
    comparison: Comparison = WHOLE,
) -> Score:
    """Eq. 17 with non-converged steps charged :func:`nonconverged_error`; never NaN.

    ``nodes``: (D, S, n_nodes, 3) m; ``converged``: (D, S) bool; ``targets``: (S, n_nodes, 3)
    or (D, S, n_nodes, 3) m; ``length``: m, the structure's total length. A step's error is
    the mean over the comparison's parts of Eq. 14 (one part but for :class:`Arms`).
    """
    nodes = np.asarray(nodes, float)
    ok = np.asarray(converged, bool) & np.isfinite(nodes).all(axis=(-2, -1))
    with np.errstate(over="ignore", invalid="ignore"):
        x, t = comparison.parts(np.where(ok[..., None, None], nodes, 0.0), np.asarray(targets))
        raw = _mean_of_parts(relative_error(x, t))  # step_errors, keeping the parts for the bound
    ok &= np.isfinite(raw)
    if ok.all():  # no step to charge: the bound, made from the targets, is not needed
        shape_error = raw.sum(axis=-1)
        return Score(shape_error.copy(), shape_error, np.zeros(shape_error.shape), raw, ok)
    bound = _mean_of_parts(nonconverged_error(t, comparison.reach(length)))  # broadcasts to ok
    shape_error = np.where(ok, raw, 0.0).sum(axis=-1)
    penalty = np.where(ok, 0.0, bound).sum(axis=-1)
    return Score(shape_error + penalty, shape_error, penalty, np.where(ok, raw, bound), ok)
