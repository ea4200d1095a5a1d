"""The comparisons' gradients with respect to the nodes and to the targets, against central
differences of their own errors (Eq. 14 through the whole-node, Kabsch and per-arm views)."""

from __future__ import annotations

import numpy as np
import pytest

from hmenv.objective import Aligned, Arms, Whole, step_errors

RNG = np.random.default_rng(1)
ARMS = Arms(
    np.array([[0, 1, 2, 3], [0, 4, 5, 6]]),
    np.stack([np.eye(3), np.linalg.qr(RNG.normal(size=(3, 3)))[0]]),
    1.0,
)


def _central_difference(f, a, h=1e-6):
    out = np.zeros_like(a)
    for idx in np.ndindex(a.shape):
        up, down = a.copy(), a.copy()
        up[idx] += h
        down[idx] -= h
        out[idx] = (f(up) - f(down)) / (2 * h)
    return out


@pytest.mark.parametrize("comparison", [Whole(), Aligned(), ARMS], ids=["whole", "aligned", "arms"])
def test_gradients_match_central_differences(comparison):
    nodes, targets = RNG.normal(size=(2, 7, 3)), RNG.normal(size=(2, 7, 3))

    def total(x, t):
        return step_errors(x, t, comparison).sum()

    fd_nodes = _central_difference(lambda x: total(x, targets), nodes)
    fd_targets = _central_difference(lambda t: total(nodes, t), targets)
    np.testing.assert_allclose(comparison.gradient(nodes, targets), fd_nodes, atol=1e-8)
    np.testing.assert_allclose(comparison.target_gradient(nodes, targets), fd_targets, atol=1e-8)
