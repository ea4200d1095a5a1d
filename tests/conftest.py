"""Shared fixtures. Helper functions and the paper's data live in tests/helpers.py."""

from __future__ import annotations

import sys

import pytest
from helpers import paper_beam


def pytest_configure(config):
    """Fill numba's cache before the tests start, two kernel groups at a time (once per
    checkout): pytest-xdist's workers then load the kernels instead of each compiling them."""
    if hasattr(config, "workerinput"):  # a worker: the controller has compiled them
        return
    from hmenv.physics.compilecache import KERNEL_GROUPS, kernels_cached
    from hmenv.physics.warmup import compile_groups

    if not kernels_cached(KERNEL_GROUPS):
        print("compiling hmenv's kernels into numba's cache (once per checkout)", file=sys.stderr)
        compile_groups(KERNEL_GROUPS, jobs=2)


@pytest.fixture(scope="session")
def beam():
    """The paper's cantilever at 20 elements (:func:`hmenv.paper.beam`)."""
    return paper_beam()
