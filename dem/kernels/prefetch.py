"""Software prefetch for the hot loops: ``_prefetch(a, i)`` asks the CPU to bring the cache line
that holds row ``i`` of array ``a`` (element ``i`` of a 1-d array) into its caches, without
waiting for it and without any effect on results (LLVM's ``llvm.prefetch``: a read, kept in
every cache level).

Why: the friction pass walks the half list in memory order, one layer of cells after the other,
and reads the particles j of the next layer as it goes, a layer ahead of the rows themselves;
on a machine whose shared cache is busy with other work they come from memory: on the 2-core
AMD EPYC VM the pass took 1.7-2x per contact on the whole bed what it takes with its rows in
the core's own cache (benchmarks/friction_pass.py). Asking for the next layer's particles some
rows ahead cuts the pass there to 0.79-0.93 of its time without (medians of 3 runs of the pass
alone, side by side); in whole steps of the hooke+friction benchmark the gain is within the
VM's noise: rate with / without 0.94-1.15 (1 thread) and 0.87-1.10 (2 threads) as medians of 4
runs of 3-8 rounds, 1.03 / 1.02 in the longest (benchmarks/friction_pass.py times both). Only
the friction pass uses it: the same prefetches in the frictionless pass
(kernels.pairs._half_rows, whose rows cost a third as much) slowed the whole step of the
linear-spring case to 0.84 of its rate at one thread and 0.95 at two (pairwise medians of 4
alternating rounds of 1000 steps, AMD EPYC). And on a scene whose data fit in a core's cache
there is nothing to fetch: the engine uses it from dem.simulation.PREFETCH_MIN_PARTICLES on.

Private numba kernels on plain arrays (see :mod:`dem.kernels`)."""

from __future__ import annotations

import llvmlite.binding as llvm
import llvmlite.ir as ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

# the intrinsic's name mangles its pointer type: opaque pointers ("p0") from LLVM 15 on
_NAME = "llvm.prefetch.p0" if llvm.llvm_version_info[0] >= 15 else "llvm.prefetch.p0i8"
_READ, _KEEP_IN_ALL_CACHES, _DATA = 0, 3, 1


@intrinsic
def _prefetch(typingctx, a, i):
    """Prefetch the cache line of row (or element) ``i`` of the C-contiguous array ``a``; no
    bounds check: the caller keeps ``i`` within the first axis."""
    if not isinstance(a, types.Array) or not isinstance(i, types.Integer):
        return None
    sig = types.void(a, i)

    def codegen(context, builder, signature, args):
        aty = signature.args[0]
        arr = context.make_array(aty)(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, aty, arr, [args[1]],
                                       wraparound=False, boundscheck=False)
        i8p = ir.IntType(8).as_pointer()
        i32 = ir.IntType(32)
        fn = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32]), _NAME)
        builder.call(fn, [builder.bitcast(ptr, i8p), ir.Constant(i32, _READ),
                          ir.Constant(i32, _KEEP_IN_ALL_CACHES), ir.Constant(i32, _DATA)])
        return context.get_dummy_value()

    return sig, codegen
