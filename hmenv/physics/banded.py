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
indices, which otherwise costs these short loops about an eighth of their time. Rows of 3 to 5
entries (a planar chain's) run through helpers inlined with their length as a constant, whose
loops unroll: the same operations in the same order, 1.3-1.5x faster on the factor and about
1.2x on the substitutions than with the length read at run time.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, uintp

from .arrays import njit_uncounted


@njit(cache=True)
def full_profile(n, bw):
    """(2, n) int64 profile of a full band of half-bandwidth ``bw``: no zeros skipped."""
    profile = np.empty((2, n), np.int64)
    for i in range(n):
        profile[0, i] = max(0, i - bw)
        profile[1, i] = min(n - 1, i + bw)
    return profile


@njit(cache=True, inline="always")
def _factor_row_of(band, i, k):
    """:func:`_factor_row` of a row of ``k`` entries left of the diagonal where every row
    it reaches starts at or before it (each inner sum then runs from column i - k): the same
    operations in the same order, indexed from i. Inlined with a constant ``k``, its loops
    have constant trip counts and unroll."""
    row = uintp(i)
    for jj in range(k):
        j = uintp(i - k + jj)
        s = band[row, uintp(k - jj)]
        for qq in range(jj):
            s -= band[row, uintp(k - qq)] * band[j, uintp(jj - qq)]
        band[row, uintp(k - jj)] = s * band[j, 0]
    s = band[row, 0]
    for qq in range(k):
        v = band[row, uintp(k - qq)]
        s -= v * v
    if not (s > 0.0):
        return False
    band[row, 0] = 1.0 / math.sqrt(s)
    return True


@njit(cache=True, inline="always")
def _factor_row(band, first, i):
    """Row i of the Cholesky factor, in place, the rows above it factored: a forward
    substitution against them, then its pivot (stored as its reciprocal). False where the
    pivot is not positive. Rows of 3 to 5 entries whose rows all start at or before theirs
    (a planar chain's) go to :func:`_factor_row_of` with that length fixed."""
    row = uintp(i)
    j0 = first[i]
    k = i - j0
    if 3 <= k <= 5:
        nested = True
        for j in range(j0, i):
            nested &= first[j] <= j0
        if nested:
            if k == 3:
                return _factor_row_of(band, i, 3)
            if k == 4:
                return _factor_row_of(band, i, 4)
            return _factor_row_of(band, i, 5)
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


@njit_uncounted(nogil=True)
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


@njit_uncounted()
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


@njit(cache=True, inline="always")
def _row_terms(s, band, x, i, k):
    """s minus sum over q = i - k .. i - 1 (ascending) of L[i, q] x[q]."""
    for qq in range(k):
        s -= band[uintp(i), uintp(k - qq)] * x[uintp(i - k + qq)]
    return s


@njit(cache=True, inline="always")
def _column_terms(s, band, x, i, m):
    """s minus sum over r = i + 1 .. i + m (ascending) of L[r, i] x[r]."""
    for rr in range(1, m + 1):
        s -= band[uintp(i + rr), uintp(rr)] * x[uintp(i + rr)]
    return s


@njit(cache=True, inline="always")
def _row_terms2(sa, sb, band, xa, xb, i, k):
    """:func:`_row_terms` of two right-hand sides in one pass."""
    for qq in range(k):
        lv = band[uintp(i), uintp(k - qq)]
        sa -= lv * xa[uintp(i - k + qq)]
        sb -= lv * xb[uintp(i - k + qq)]
    return sa, sb


@njit(cache=True, inline="always")
def _column_terms2(sa, sb, band, xa, xb, i, m):
    """:func:`_column_terms` of two right-hand sides in one pass."""
    for rr in range(1, m + 1):
        lv = band[uintp(i + rr), uintp(rr)]
        sa -= lv * xa[uintp(i + rr)]
        sb -= lv * xb[uintp(i + rr)]
    return sa, sb


# The substitutions reach the helpers above through these, with the row's length as a constant
# where it is 3, 4 or 5 (a planar chain's rows), so their loops unroll; any other length as it is.


@njit(cache=True, inline="always")
def _row_terms_at(s, band, x, i, k):
    if k == 3:
        return _row_terms(s, band, x, i, 3)
    if k == 4:
        return _row_terms(s, band, x, i, 4)
    if k == 5:
        return _row_terms(s, band, x, i, 5)
    return _row_terms(s, band, x, i, k)


@njit(cache=True, inline="always")
def _column_terms_at(s, band, x, i, m):
    if m == 3:
        return _column_terms(s, band, x, i, 3)
    if m == 4:
        return _column_terms(s, band, x, i, 4)
    if m == 5:
        return _column_terms(s, band, x, i, 5)
    return _column_terms(s, band, x, i, m)


@njit(cache=True, inline="always")
def _row_terms2_at(sa, sb, band, xa, xb, i, k):
    if k == 3:
        return _row_terms2(sa, sb, band, xa, xb, i, 3)
    if k == 4:
        return _row_terms2(sa, sb, band, xa, xb, i, 4)
    if k == 5:
        return _row_terms2(sa, sb, band, xa, xb, i, 5)
    return _row_terms2(sa, sb, band, xa, xb, i, k)


@njit(cache=True, inline="always")
def _column_terms2_at(sa, sb, band, xa, xb, i, m):
    if m == 3:
        return _column_terms2(sa, sb, band, xa, xb, i, 3)
    if m == 4:
        return _column_terms2(sa, sb, band, xa, xb, i, 4)
    if m == 5:
        return _column_terms2(sa, sb, band, xa, xb, i, 5)
    return _column_terms2(sa, sb, band, xa, xb, i, m)


@njit_uncounted(nogil=True)
def cholesky_solve_inplace(band, profile, rhs):
    """Solve L L^T x = rhs in place, with ``band`` holding L from :func:`cholesky_inplace`."""
    n = band.shape[0]
    first, last = profile[0], profile[1]
    for i in range(n):
        s = _row_terms_at(rhs[uintp(i)], band, rhs, i, i - first[i])
        rhs[uintp(i)] = s * band[uintp(i), 0]
    for i in range(n - 1, -1, -1):
        s = _column_terms_at(rhs[uintp(i)], band, rhs, i, last[i] - i)
        rhs[uintp(i)] = s * band[uintp(i), 0]


@njit_uncounted()
def cholesky_solve2_inplace(band, profile, rhs_a, rhs_b):
    """:func:`cholesky_solve_inplace` for two right-hand sides in one pass over the factor
    (the same floating-point results; their two chains of dependent operations overlap)."""
    n = band.shape[0]
    first, last = profile[0], profile[1]
    for i in range(n):
        row = uintp(i)
        sa, sb = _row_terms2_at(rhs_a[row], rhs_b[row], band, rhs_a, rhs_b, i, i - first[i])
        rhs_a[row] = sa * band[row, 0]
        rhs_b[row] = sb * band[row, 0]
    for i in range(n - 1, -1, -1):
        row = uintp(i)
        sa, sb = _column_terms2_at(rhs_a[row], rhs_b[row], band, rhs_a, rhs_b, i, last[i] - i)
        rhs_a[row] = sa * band[row, 0]
        rhs_b[row] = sb * band[row, 0]
