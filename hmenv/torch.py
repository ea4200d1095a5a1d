"""The static solver as a torch autograd layer: design vectors in, solved nodes or errors out.

Needs torch (the ``torch`` extra, or the ``rl`` extra that includes it)::

    import hmenv.tasks, hmenv.torch, torch

    task = hmenv.tasks.make("table3")
    x = torch.zeros(4, task.dimension, dtype=torch.float64, requires_grad=True)
    hmenv.torch.error(task, x).sum().backward()  # x.grad: (4, 20), the exact adjoint

The forward pass is one batch solve of the task's physics (its ``symmetry``, on all cores); the
backward pass is the exact adjoint (:func:`hmenv.physics.adjoint.adjoint_batch`): one
back-substitution per design and field step with the tangent at the equilibrium, on all cores.
Tensors are CPU tensors of float64 or float32 (solved in float64 either way).

Rows where the gradient does not exist are NaN, never an exception mid-batch: a design whose
solve did not converge gives NaN nodes and error (with one warning per batch), and NaN
gradients where its row's incoming gradient is non-zero; a step that jumped (snap-through) or
landed on an unstable state gives NaN gradients. Mask such rows (``torch.isfinite``) before
reducing a loss. :meth:`hmenv.tasks.Task.evaluate` instead charges a non-converged step a finite
penalty, for the search agents.

Set coordinates (the |M| levels of a hybrid or discrete domain) are piecewise constant: their
exact gradient is 0. ``straight_through=True`` gives them instead the gradient of the task's
continuous relaxation (:meth:`hmenv.spaces.DesignSpace.relaxed`) at the same design, the
straight-through estimator that lets a network move them.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from .extras import TORCH

try:
    import torch
except ImportError as exc:  # without the torch extra
    raise ImportError(f"hmenv.torch {TORCH} ({exc})") from exc

from .design import DesignBatch
from .objective import step_errors
from .physics.adjoint import adjoint_batch
from .physics.simulate import simulate_batch
from .tasks import Task
from .validation import finite_array

__all__ = ["error", "solve"]


def solve(task: Task, x: torch.Tensor, *, straight_through: bool = False) -> torch.Tensor:
    """Solved nodes (B, n_steps, n_nodes, 3) m of the design vectors ``x`` (B, D).

    ``x`` is in the agents' coordinates, clipped to [-1, 1]; its dtype is the output's. NaN
    rows: see the module docstring.
    """
    _check_task(task)
    return _Solve.apply(_check_designs(task, x), task, bool(straight_through))


def error(
    task: Task,
    x: torch.Tensor,
    targets: torch.Tensor | None = None,
    *,
    straight_through: bool = False,
) -> torch.Tensor:
    """The task's shape error (B,) of the design vectors ``x`` (B, D): Eq. 17, the sum over
    field steps of each step's error by the task's comparison (a fraction: 0.01 = 1 %).

    ``targets``: (B, n_steps, n_nodes, 3) m, one target per design in place of the task's own;
    the error is differentiable with respect to them too. NaN rows: see the module docstring.
    """
    nodes = solve(task, x, straight_through=straight_through)
    if targets is None:
        target = torch.tensor(task.targets, dtype=nodes.dtype).expand_as(nodes)
    else:
        if not isinstance(targets, torch.Tensor):
            raise ValueError(f"targets: expected a torch.Tensor, got {type(targets).__name__}")
        finite_array("targets", targets.detach().cpu().numpy(), tuple(nodes.shape))
        target = targets.to(nodes.dtype)
    return _Error.apply(nodes, target, task)


def _check_task(task: Any) -> None:
    if not isinstance(task, Task):
        raise ValueError(f"task: expected an hmenv Task, got {type(task).__name__}")


def _check_designs(task: Task, x: Any) -> torch.Tensor:
    if not isinstance(x, torch.Tensor):
        raise ValueError(f"x: expected a torch.Tensor, got {type(x).__name__}")
    if x.device.type != "cpu":
        raise ValueError(f"x: expected a CPU tensor, got one on {x.device}")
    if x.dtype not in (torch.float32, torch.float64):
        raise ValueError(f"x: expected float32 or float64, got {x.dtype}")
    if x.ndim != 2 or x.shape[1] != task.dimension or x.shape[0] == 0:
        raise ValueError(f"x: expected shape (B, {task.dimension}), got {tuple(x.shape)}")
    return x


def _to_numpy(t: torch.Tensor) -> np.ndarray:
    return t.detach().cpu().numpy().astype(np.float64)


class _Solve(torch.autograd.Function):
    """x (B, D) -> nodes (B, n_steps, n_nodes, 3); backward: the batch adjoint."""

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor, task: Task, straight_through: bool) -> torch.Tensor:
        u = task.space.clip(_to_numpy(x), "x", batched=True)
        designs = DesignBatch(*task.space.decode_arrays(u))
        result = simulate_batch(task.structure, designs, symmetry=task.symmetry)
        ok = result.converged.all(axis=1) & np.isfinite(result.nodes).all(axis=(1, 2, 3))
        if not ok.all():
            warnings.warn(
                f"{int((~ok).sum())} of {len(ok)} designs did not converge: their rows are NaN",
                RuntimeWarning,
                stacklevel=4,
            )
        ctx.state = (task, straight_through, u, designs, result, ok)
        nodes = np.where(ok[:, None, None, None], result.nodes, np.nan)
        return torch.from_numpy(nodes).to(x.dtype)

    @staticmethod
    def backward(ctx: Any, grad_nodes: torch.Tensor) -> tuple[torch.Tensor | None, None, None]:
        task, straight_through, u, designs, result, ok = ctx.state
        g = _to_numpy(grad_nodes)
        finite = np.isfinite(g).all(axis=(1, 2, 3))
        live = g.any(axis=(1, 2, 3)) | ~finite  # rows whose incoming gradient is not zero
        solvable = ok & finite & live
        dloss = np.where(solvable[:, None, None, None], g, 0.0)  # the others: no adjoint
        grads = adjoint_batch(task.structure, designs, result, dloss)
        out = np.where(live[:, None], np.nan, 0.0) * np.ones_like(u)
        relaxed = task.space.relaxed() if straight_through else None
        held = task.space.levels > 0
        for i in np.flatnonzero(solvable):
            grad = grads[i]
            parts = (grad.magnetization, grad.fields, grad.shear_modulus)
            out[i] = task.space.decode_vjp(u[i], *parts)
            if relaxed is not None:
                out[i, held] = relaxed.decode_vjp(u[i], *parts)[held]
        return torch.from_numpy(out).to(grad_nodes.dtype), None, None


class _Error(torch.autograd.Function):
    """(nodes, targets) -> the task's error (B,); backward: its gradients on both."""

    @staticmethod
    def forward(ctx: Any, nodes: torch.Tensor, targets: torch.Tensor, task: Task) -> torch.Tensor:
        x, t = _to_numpy(nodes), _to_numpy(targets)
        ctx.state = (x, t, task.comparison)
        with np.errstate(invalid="ignore"):
            err = step_errors(x, t, task.comparison).sum(axis=-1)
        return torch.from_numpy(err).to(nodes.dtype)

    @staticmethod
    def backward(
        ctx: Any, grad_error: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor | None, None]:
        x, t, comparison = ctx.state
        w = _to_numpy(grad_error)[:, None, None, None]
        ok = np.isfinite(x).all(axis=(1, 2, 3))[:, None, None, None]
        safe = np.where(ok, x, t)  # a NaN row gets 0 where its weight is 0, else NaN
        dead = np.where(w == 0, 0.0, np.nan)
        dtype = grad_error.dtype
        d_nodes = torch.from_numpy(np.where(ok, w * comparison.gradient(safe, t), dead)).to(dtype)
        if not ctx.needs_input_grad[1]:  # the task's own targets, or ones held fixed
            return d_nodes, None, None
        d_targets = np.where(ok, w * comparison.target_gradient(safe, t), dead)
        return d_nodes, torch.from_numpy(d_targets).to(dtype), None
