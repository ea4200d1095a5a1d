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
Indices are cast to unsigned (``uintp``): numba then leaves out the wrap-around of negative
indices, which otherwise costs these short loops about an eighth of their time.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, uintp


@njit(cache=True)
def full_profile(n, bw):
    """(2, n) int64 profile of a full band of half-bandwidth ``bw``: no zeros skipped."""
    profile = np.empty((2, n), np.int64)
    for i in range(n):
        profile[0, i] = max(0, i - bw)
        profile[1, i] = min(n - 1, i + bw)
    return profile


@njit(cache=True, inline="always")
def _factor_row(band, first, i):
    """Row i of the Cholesky factor, in place, the rows above it factored: a forward
    substitution against them, then its pivot (stored as its reciprocal). False where the
    pivot is not positive."""
    row = uintp(i)
    j0 = first[i]
    for j in range(j0, i):
        s = band[row, uintp(i - j)]
        for q in range(max(j0, first[j]), j):
            s -= band[row, uintp(i - q)] * band[uintp(j), uintp(j - q)]
        band[row, uintp(i - j)] = s * band[uintp(j), 0]
    s = band[row, 0]
    for q in range(j0, i):
        v = band[row, uintp(i - q)]
        s -= v * v
    if not (s > 0.0):
        return False
    band[row, 0] = 1.0 / math.sqrt(s)
    return True


@njit(cache=True)
def cholesky_inplace(band, profile):
    """Overwrite ``band`` with its Cholesky factor L (A = L L^T), diagonal as reciprocals.

    Returns -1 on success, or the index of the first non-positive pivot: the matrix is then
    not positive definite (the state is not a stable equilibrium, or the step overshoots), and
    the rows from that index on are left partly factored. ``profile`` (2, n) as in the module
    docstring.
    """
    first = profile[0]
    for i in range(band.shape[0]):
        if not _factor_row(band, first, i):
            return i
    return -1


@njit(cache=True)
def cholesky_shifted_into(source, band, profile, diag, shift):
    """:func:`cholesky_inplace` of ``source + shift diag(diag)`` into ``band``, ``source``
    kept: each row is copied just before it is factored, the same floating-point result as
    copying the whole matrix first, in one pass over it. ``diag`` (n,) the shift's metric;
    ``shift`` >= 0 (0: none). Where it fails, the rows below are not copied."""
    first = profile[0]
    width = band.shape[1]
    for i in range(band.shape[0]):
        row = uintp(i)
        for k in range(width):
            band[row, uintp(k)] = source[row, uintp(k)]
        if shift > 0.0:
            band[row, 0] += shift * diag[i]
        if not _factor_row(band, first, i):
            return i
    return -1


@njit(cache=True)
def cholesky_solve_inplace(band, profile, rhs):
    """Solve L L^T x = rhs in place, with ``band`` holding L from :func:`cholesky_inplace`."""
    n = band.shape[0]
    first, last = profile[0], profile[1]
    for i in range(n):
        row = uintp(i)
        s = rhs[row]
        for q in range(first[i], i):
            s -= band[row, uintp(i - q)] * rhs[uintp(q)]
        rhs[row] = s * band[row, 0]
    for i in range(n - 1, -1, -1):
        s = rhs[uintp(i)]
        for r in range(i + 1, last[i] + 1):
            s -= band[uintp(r), uintp(r - i)] * rhs[uintp(r)]
        rhs[uintp(i)] = s * band[uintp(i), 0]


@njit(cache=True)
def cholesky_solve2_inplace(band, profile, rhs_a, rhs_b):
    """:func:`cholesky_solve_inplace` for two right-hand sides in one pass over the factor
    (the same floating-point results; their two chains of dependent operations overlap)."""
    n = band.shape[0]
    first, last = profile[0], profile[1]
    for i in range(n):
        row = uintp(i)
        sa = rhs_a[row]
        sb = rhs_b[row]
        for q in range(first[i], i):
            lv = band[row, uintp(i - q)]
            sa -= lv * rhs_a[uintp(q)]
            sb -= lv * rhs_b[uintp(q)]
        rhs_a[row] = sa * band[row, 0]
        rhs_b[row] = sb * band[row, 0]
    for i in range(n - 1, -1, -1):
        row = uintp(i)
        sa = rhs_a[row]
        sb = rhs_b[row]
        for r in range(i + 1, last[i] + 1):
            lv = band[uintp(r), uintp(r - i)]
            sa -= lv * rhs_a[uintp(r)]
            sb -= lv * rhs_b[uintp(r)]
        rhs_a[row] = sa * band[row, 0]
        rhs_b[row] = sb * band[row, 0]
