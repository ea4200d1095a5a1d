"""numba helpers for the kernels' arrays: a decorator that compiles a kernel without reference
counts, views that numba does not count, and the kernels' array copy.

:func:`njit_uncounted` compiles a function without numba's reference counting (NRT). numba
counts a reference to an array's memory each time a compiled function takes it as an argument
or makes a view of it (``x[a]``, ``ws[3]``), with an atomic increment and decrement. The 3-D
element code does that a few hundred times per element and per Newton iteration: a fifth of a
3-D static solve's time went to those atomic operations. A kernel that allocates no array and
returns none needs no count: its arrays are its caller's, which keeps them alive for the call.
A kernel that must allocate (the static solve) hands its steps :func:`borrowed` views of its
arrays instead, and holds the arrays themselves to its end (:func:`keep_alive`).

numba compiles ``dst[...] = src`` (a slice assigned from an array) with a shape check whose error
message is built from strings: about 2 s of compile time for each pair of array ranks, and the
static solver had six. :func:`copy_into` is one flat loop, compiled in a fraction of a second.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic, overload


def njit_uncounted(**options: Any) -> Callable[[Callable], Any]:
    """``numba.njit(cache=True, **options)`` without reference counting (numba's ``_nrt``
    target option off), for a kernel that allocates no array (numba refuses to compile one
    that does) and returns no array, nor a tuple holding one: its caller would release a
    reference that was never taken (tests/test_kernels.py checks every such kernel's return
    types)."""
    return njit(cache=True, _nrt=False, **options)  # type: ignore[call-overload]  # a target option numba keeps private


@njit_uncounted()
def copy_into(dst, src):
    """``dst[...] = src`` for two C-contiguous arrays of the same shape (any rank)."""
    flat_dst = dst.reshape(dst.size)
    flat_src = src.reshape(src.size)
    for i in range(flat_dst.size):
        flat_dst[i] = flat_src[i]


def borrowed(array):
    """``array`` itself, as a view that numba does not count (no memory owner): its views and
    the tuples that hold it cost no atomic count either. The caller must keep ``array``'s
    owner alive while the view is in use. In plain Python (``NUMBA_DISABLE_JIT=1``), the
    array."""
    return array


@overload(borrowed)
def _borrowed_compiled(array):
    if isinstance(array, types.Array):
        return lambda array: _without_owner(array)
    return None


@intrinsic
def _without_owner(typingctx, array):
    """``array`` with its meminfo and parent set to null."""
    if not isinstance(array, types.Array):
        return None

    def codegen(context, builder, signature, args):
        source = context.make_array(array)(context, builder, value=args[0])
        view = context.make_array(array)(context, builder)
        for name in ("nitems", "itemsize", "data", "shape", "strides"):
            setattr(view, name, getattr(source, name))
        view.meminfo = cgutils.get_null_value(view.meminfo.type)
        view.parent = cgutils.get_null_value(view.parent.type)
        return view._getvalue()

    return array(array), codegen


@njit(cache=True)
def keep_alive(owners):
    """Nothing: a use of ``owners`` (a tuple of arrays) that keeps them alive to this call,
    for the :func:`borrowed` views of them made before it."""
