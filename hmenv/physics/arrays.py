"""A numba helper for the kernels' array copies.

numba compiles ``dst[...] = src`` (a slice assigned from an array) with a shape check whose error
message is built from strings: about 2 s of compile time for each pair of array ranks, and the
static solver had six. :func:`copy_into` is one flat loop, compiled in a fraction of a second.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def copy_into(dst, src):
    """``dst[...] = src`` for two C-contiguous arrays of the same shape (any rank)."""
    flat_dst = dst.reshape(dst.size)
    flat_src = src.reshape(src.size)
    for i in range(flat_dst.size):
        flat_dst[i] = flat_src[i]
