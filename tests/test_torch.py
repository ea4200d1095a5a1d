"""hmenv.torch: the static solver as an autograd layer, checked by finite differences.

gradcheck compares the layer's backward (the exact adjoint) with central differences of the
layer's own forward solves: a reference the adjoint does not produce.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import hmenv.paper
import hmenv.tasks

torch = pytest.importorskip("torch", reason="needs the torch (or rl) extra")
hmtorch = pytest.importorskip("hmenv.torch")


def _planar_designs(task, n, seed):
    """(n, d) design vectors of ``task`` whose solves converge, stay planar and have a
    defined gradient, away from the set coordinates' bin edges (so that finite differences
    do not cross one)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        x = rng.uniform(-0.9, 0.9, task.dimension)
        k = task.space.levels
        centre = -1 + (2 * np.floor((x + 1) * k / 2) + 1) / np.maximum(k, 1)
        x = np.where(k > 0, centre, x)
        _, info = task.evaluate_one(x)
        _, grad = task.value_and_grad(x[None])
        if info["converged"].all() and not info["left_plane"].any() and np.isfinite(grad).all():
            out.append(x)
    return np.stack(out)


@pytest.mark.parametrize("name", ["table1", "table3", "swimmer-parabola"])
def test_gradcheck_design(name):
    task = hmenv.tasks.make(name)
    x = torch.tensor(_planar_designs(task, 2, seed=3), requires_grad=True)
    assert torch.autograd.gradcheck(
        lambda u: hmtorch.solve(task, u), (x,), eps=1e-6, atol=1e-6, rtol=1e-4, fast_mode=True
    )
    assert torch.autograd.gradcheck(
        lambda u: hmtorch.error(task, u), (x,), eps=1e-6, atol=1e-6, rtol=1e-4
    )


def test_gradcheck_targets():
    """With respect to the targets too, on the published Table 3 design."""
    task = hmenv.tasks.make("table3")
    x = torch.tensor(task.space.encode(hmenv.paper.published_design("table3-pso"))[None])
    rng = np.random.default_rng(0)
    targets = task.targets[None] + 1e-4 * rng.standard_normal((1, *task.targets.shape))
    t = torch.tensor(targets, requires_grad=True)
    assert torch.autograd.gradcheck(
        lambda tt: hmtorch.error(task, x, tt), (t,), atol=1e-6, fast_mode=True
    )


def test_error_matches_the_task():
    """The layer's error is the task's Eq. 17 error (the published Table 3 PSO design's in the
    paper's planar idealisation within the paper's rounding, 0.37-0.41 %)."""
    task = hmenv.tasks.make("table3", symmetry="planar")
    x = np.stack([task.space.encode(hmenv.paper.published_design("table3-pso")),
                  *_planar_designs(task, 2, seed=5)])  # fmt: skip
    err = hmtorch.error(task, torch.tensor(x)).numpy()
    np.testing.assert_allclose(err, task.evaluate(x), rtol=1e-12)
    assert 0.0030 < err[0] < 0.0045


def test_float32_in_float32_out():
    task = hmenv.tasks.make("table1")
    x = torch.tensor(_planar_designs(task, 2, seed=1), dtype=torch.float32, requires_grad=True)
    err = hmtorch.error(task, x)
    err.sum().backward()
    assert err.dtype == torch.float32 and x.grad.dtype == torch.float32
    x64 = x.detach().double().requires_grad_()
    hmtorch.error(task, x64).sum().backward()
    np.testing.assert_allclose(x.grad.numpy(), x64.grad.numpy(), rtol=1e-4, atol=1e-6)


def test_straight_through_moves_the_levels():
    """Set coordinates (|M| levels) get 0 exactly, and with straight_through the slope of the
    error in |M| (a central difference of designs in SI) times d|M|/du of the relaxation."""
    task = hmenv.tasks.make("table3")
    x0 = _planar_designs(task, 1, seed=7)
    held = task.space.levels > 0
    x = torch.tensor(x0, requires_grad=True)
    hmtorch.error(task, x).sum().backward()
    assert np.all(x.grad.numpy()[0, held] == 0.0)
    x = torch.tensor(x0, requires_grad=True)
    hmtorch.error(task, x, straight_through=True).sum().backward()
    grad = x.grad.numpy()[0]
    design = task.space.decode(x0[0])
    segment_of = task.space.element_segment()
    seg_m = np.stack([design.magnetization[segment_of == k][0] for k in range(10)])
    seg = int(np.flatnonzero(np.linalg.norm(seg_m, axis=-1) > 0)[0])  # a magnetised segment
    elements = segment_of == seg
    direction = seg_m[seg] / np.linalg.norm(seg_m[seg])
    h = 50.0  # A/m
    errors = []
    for sign in (1, -1):
        m = design.magnetization.copy()
        m[elements] += sign * h * direction
        errors.append(task.solve(hmenv.Design(m, design.fields), record_path=False).error)
    slope = (errors[0] - errors[1]) / (2 * h)
    span = max(task.space.magnetization.magnitudes) - min(task.space.magnetization.magnitudes)
    assert grad[2 * seg] == pytest.approx(slope * span / 2, rel=1e-4)


def test_nonconverged_rows_are_nan(monkeypatch):
    """A row whose solve did not converge is NaN, with a warning, and never raises; its
    gradient is NaN where its incoming gradient is not zero, 0 where it is."""
    task = hmenv.tasks.make("table1")
    real = hmtorch.simulate_batch

    def failing_first(*args, **kwargs):
        res = real(*args, **kwargs)
        res.converged[0] = False
        return res

    monkeypatch.setattr(hmtorch, "simulate_batch", failing_first)
    x = torch.tensor(_planar_designs(task, 2, seed=2), requires_grad=True)
    with pytest.warns(RuntimeWarning, match="1 of 2 designs did not converge"):
        err = hmtorch.error(task, x)
    assert torch.isnan(err[0]) and torch.isfinite(err[1])
    err.nansum().backward()  # the NaN row's incoming gradient is 0
    assert torch.all(x.grad[0] == 0) and torch.isfinite(x.grad[1]).all()
    x.grad = None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        hmtorch.error(task, x).sum().backward()
    assert torch.isnan(x.grad[0]).all() and torch.isfinite(x.grad[1]).all()


@pytest.mark.parametrize(
    ("x", "match"),
    [
        (np.zeros((1, 10)), "x: expected a torch.Tensor"),
        (torch.zeros(10, dtype=torch.float64), r"x: expected shape \(B, 10\)"),
        (torch.zeros((1, 10), dtype=torch.int64), "x: expected float32 or float64"),
        (torch.full((1, 10), float("nan"), dtype=torch.float64), "x: contains NaN"),
    ],
)
def test_bad_designs_name_x(x, match):
    with pytest.raises(ValueError, match=match):
        hmtorch.solve(hmenv.tasks.make("table1"), x)


def test_bad_targets_name_targets():
    task = hmenv.tasks.make("table1")
    x = torch.zeros((2, task.dimension), dtype=torch.float64)
    with pytest.raises(ValueError, match="targets"):
        hmtorch.error(task, x, torch.zeros((1, *task.targets.shape), dtype=torch.float64))
