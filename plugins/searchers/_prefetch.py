"""A software prefetch for compiled kernels: ask for a cache line before it is read.

A climb's next sweep reads table costs and seen-set cells at addresses known one sweep
earlier (the move is decided by costs alone), so the kernels name them then and the loads
of the next sweep find them in cache instead of waiting on memory. A prefetch is a hint
only: it changes no value, and a wrong guess costs one wasted line.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic

#: a cost table larger than this (bytes) has its next reads prefetched; smaller ones stay in
#: the caches, where a prefetch is only work (measured)
FAR_TABLE_BYTES = 1 << 22


def far(table: np.ndarray) -> bool:
    """Whether reads from ``table`` are worth prefetching (:data:`FAR_TABLE_BYTES`)."""
    return table.nbytes > FAR_TABLE_BYTES


def _codegen(context, builder, signature, args):
    """``llvm.prefetch`` of the element ``args[1:]`` of the array ``args[0]``: for writing
    (rw = 1), kept in every cache level (locality = 3), data (cache type = 1)."""
    aryty = signature.args[0]
    ary = context.make_array(aryty)(context, builder, args[0])
    idx = [
        context.cast(builder, a, t, types.intp)
        for a, t in zip(args[1:], signature.args[1:], strict=True)
    ]
    ptr = cgutils.get_item_pointer(context, builder, aryty, ary, idx, wraparound=False)
    i8p = builder.bitcast(ptr, ir.IntType(8).as_pointer())
    i32 = ir.IntType(32)
    fnty = ir.FunctionType(ir.VoidType(), [i8p.type, i32, i32, i32])
    # named as this llvmlite mangles an overloaded intrinsic (p0i8, or p0 when opaque)
    fn = builder.module.declare_intrinsic("llvm.prefetch", [i8p.type], fnty)
    builder.call(fn, [i8p, i32(1), i32(3), i32(1)])
    return context.get_dummy_value()


@intrinsic
def prefetch(typingctx, arr, i):  # pragma: no cover - compiled
    """Fetch the line holding ``arr[i]`` of a 1-D array."""
    return types.void(arr, i), _codegen


@intrinsic
def prefetch2(typingctx, arr, i, j):  # pragma: no cover - compiled
    """Fetch the line holding ``arr[i, j]`` of a 2-D array."""
    return types.void(arr, i, j), _codegen
