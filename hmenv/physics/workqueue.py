"""Dynamic scheduling for a batch solve's threads: a shared counter that they draw from.

Designs in a population differ in cost by a factor of 300 (a planar solve against a long 3-D
continuation), so a fixed share of the designs per thread keeps one thread busy long after the
others have finished. :func:`next_index` lets each thread take the next unclaimed design
instead. (The threads are Python's, each running a compiled worker without the GIL: a numba
``prange`` loop costs minutes more to compile.)
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache

import numpy as np
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic, overload


@lru_cache(maxsize=4)
def thread_pool(n_workers: int) -> ThreadPoolExecutor:
    """The threads of the batch solve and the batch adjoint, started once per process and size."""
    return ThreadPoolExecutor(max_workers=n_workers, thread_name_prefix="hmenv-solve")


def next_index(counter: np.ndarray) -> int:
    """Add 1 to ``counter[0]`` (int64 array (1,)) and return its previous value: atomically in
    compiled code; in plain Python (``NUMBA_DISABLE_JIT=1``, for debugging) under the GIL,
    not atomically."""
    value = int(counter[0])
    counter[0] = value + 1
    return value


@overload(next_index)
def _next_index_compiled(counter):
    if isinstance(counter, types.Array) and counter.dtype == types.int64:
        return lambda counter: _atomic_increment(counter)
    return None


@intrinsic
def _atomic_increment(typingctx, counter):
    """Atomically add 1 to ``counter[0]`` (int64 array) and return its previous value."""
    if not (isinstance(counter, types.Array) and counter.dtype == types.int64):
        return None
    sig = types.int64(counter)

    def codegen(context, builder, signature, args):
        array_type = signature.args[0]
        array = context.make_array(array_type)(context, builder, args[0])
        zero = context.get_constant(types.intp, 0)
        slot = cgutils.get_item_pointer(context, builder, array_type, array, [zero])
        one = context.get_constant(types.int64, 1)
        return builder.atomic_rmw("add", slot, one, "monotonic")

    return sig, codegen
