"""numba kernels for symmetric banded matrices: Cholesky factorisation and solves.

Storage is lower-banded: ``band[i, k] = A[i, i - k]`` for ``k = 0 .. bw`` (shape (n, bw + 1)).
The factor L is stored the same way, except that its diagonal is kept as reciprocals
(``band[i, 0] = 1 / L[i, i]``), so that the factorisation and the substitutions multiply where
they would divide: a division's latency is what bounds these short, dependent loops.
Every kernel takes the matrix's *profile* (2, n) int: ``profile[0, i]`` is the first column
of row i that may be nonzero, ``profile[1, i]`` the last row that may be nonzero in column i.
Cholesky keeps zeros ahead of a row's first nonzero (fill-in stays inside the envelope), so
the loops skip them: only exact zeros are left out, and the results are those of the full band
to the last bit. A chain of planar elements (3 unknowns per node, bw = 5) has rows of 3, 4 and
5 entries left of the diagonal: half the factorisation's work of the full band.
Cost is O(n bw^2): linear in the number of degrees of freedom for a fixed bandwidth.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def full_profile(n, bw):
    """(2, n) int64 profile of a full band of half-bandwidth ``bw``: no zeros skipped."""
    profile = np.empty((2, n), np.int64)
    for i in range(n):
        profile[0, i] = max(0, i - bw)
        profile[1, i] = min(n - 1, i + bw)
    return profile


@njit(cache=True)
def cholesky_inplace(band, profile):
    """Overwrite ``band`` with its Cholesky factor L (A = L L^T), diagonal as reciprocals.

    Returns -1 on success, or the index of the first non-positive pivot: the matrix is then
    not positive definite (the state is not a stable equilibrium, or the step overshoots), and
    the rows from that index on are left partly factored.

    Row by row: each row is a forward substitution against the rows above it, then its pivot.
    ``profile`` (2, n) as in the module docstring.
    """
    first = profile[0]
    for i in range(band.shape[0]):
        j0 = first[i]
        for j in range(j0, i):
            s = band[i, i - j]
            for q in range(max(j0, first[j]), j):
                s -= band[i, i - q] * band[j, j - q]
            band[i, i - j] = s * band[j, 0]
        s = band[i, 0]
        for q in range(j0, i):
            v = band[i, i - q]
            s -= v * v
        if not (s > 0.0):
            return i
        band[i, 0] = 1.0 / math.sqrt(s)
    return -1


@njit(cache=True)
def cholesky_solve_inplace(band, profile, rhs):
    """Solve L L^T x = rhs in place, with ``band`` holding L from :func:`cholesky_inplace`."""
    n = band.shape[0]
    first, last = profile[0], profile[1]
    for i in range(n):
        s = rhs[i]
        for q in range(first[i], i):
            s -= band[i, i - q] * rhs[q]
        rhs[i] = s * band[i, 0]
    for i in range(n - 1, -1, -1):
        s = rhs[i]
        for r in range(i + 1, last[i] + 1):
            s -= band[r, r - i] * rhs[r]
        rhs[i] = s * band[i, 0]


@njit(cache=True)
def cholesky_solve2_inplace(band, profile, rhs_a, rhs_b):
    """:func:`cholesky_solve_inplace` for two right-hand sides in one pass over the factor
    (the same floating-point results; their two chains of dependent operations overlap)."""
    n = band.shape[0]
    first, last = profile[0], profile[1]
    for i in range(n):
        sa = rhs_a[i]
        sb = rhs_b[i]
        for q in range(first[i], i):
            lv = band[i, i - q]
            sa -= lv * rhs_a[q]
            sb -= lv * rhs_b[q]
        rhs_a[i] = sa * band[i, 0]
        rhs_b[i] = sb * band[i, 0]
    for i in range(n - 1, -1, -1):
        sa = rhs_a[i]
        sb = rhs_b[i]
        for r in range(i + 1, last[i] + 1):
            lv = band[r, r - i]
            sa -= lv * rhs_a[r]
            sb -= lv * rhs_b[r]
        rhs_a[i] = sa * band[i, 0]
        rhs_b[i] = sb * band[i, 0]
