"""numpy's own arithmetic written for numba, for the other compiled kernels: its pairwise
summation (so a mean or a variance is numpy's to the bit) and fmin / fmax (a NaN operand yields
the other one).

Import only from the compiled kernels (importing this module imports numba).
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["fmax", "fmin", "pairwise_plan", "pairwise_sum"]


_PW_BLOCK = 128  # numpy's PW_BLOCKSIZE


@intrinsic
def _lanes8(typingctx, a, start, stop):
    """numpy's 8-accumulator loop over a[start:stop] (stop - start a positive multiple of 8)
    on one <8 x double> vector: lane k adds a[start + k], a[start + 8 + k], ... in order,
    then the lanes combine as ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7)).

    A vector add is eight IEEE additions lane by lane, so this is numpy's arithmetic to the
    bit; numba's scalar code for the same loop (eight named accumulators) is not vectorised
    by LLVM and takes about 6x as long. On machines with narrower vectors LLVM splits the
    vector into 2 x 4 or 4 x 2 lanes, which changes nothing in the result.
    """
    if not (isinstance(a, types.Array) and a.dtype == types.float64 and a.layout == "C"
            and a.ndim == 1):
        return None
    sig = types.float64(a, types.intp, types.intp)

    def codegen(context, builder, signature, args):
        data = context.make_array(signature.args[0])(context, builder, args[0]).data
        lo, hi = args[1], args[2]
        vty = ir.VectorType(ir.DoubleType(), 8)

        def load(idx):
            ptr = builder.bitcast(builder.gep(data, [idx]), vty.as_pointer())
            return builder.load(ptr, align=8)

        acc = cgutils.alloca_once_value(builder, load(lo))
        eight = ir.Constant(lo.type, 8)
        with cgutils.for_range_slice(builder, builder.add(lo, eight), hi, eight) as (idx, _):
            builder.store(builder.fadd(builder.load(acc), load(idx)), acc)
        v = builder.load(acc)
        r = [builder.extract_element(v, ir.Constant(ir.IntType(32), k)) for k in range(8)]
        return builder.fadd(builder.fadd(builder.fadd(r[0], r[1]), builder.fadd(r[2], r[3])),
                            builder.fadd(builder.fadd(r[4], r[5]), builder.fadd(r[6], r[7])))

    return sig, codegen


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _block(a, start, n):
    """numpy's pairwise sum of the n <= 128 terms a[start:start + n] (`a` C-contiguous
    float64)."""
    if n < 8:
        res = 0.0
        for i in range(start, start + n):
            res += a[i]
        return res
    stop = start + n - n % 8
    res = _lanes8(a, start, stop)
    for i in range(stop, start + n):
        res += a[i]
    return res


def pairwise_plan(n: int) -> np.ndarray:
    """The leaves of numpy's pairwise summation tree over n terms, left to right, as an
    (L, 3) int64 array of (start, length, depth).

    numpy recurses: sum(a, n) = sum(a, n2) + sum(a + n2, n - n2) with n2 = n // 2 rounded
    down to a multiple of 8, down to blocks of at most 128. The tree depends on n only, so
    the caller builds it once per scan length (cached here) and the kernel walks the leaves
    (:func:`pairwise_sum`).
    """
    plan = _PLANS.get(n)
    if plan is None:
        leaves: list[tuple[int, int, int]] = []
        todo = [(0, n, 0)]
        while todo:
            s, m, d = todo.pop()
            if m <= _PW_BLOCK:
                leaves.append((s, m, d))
                continue
            h = m // 2
            h -= h % 8
            todo.append((s + h, m - h, d + 1))  # popped after the left half
            todo.append((s, h, d + 1))
        plan = np.array(leaves, dtype=np.int64).reshape(-1, 3)
        plan.flags.writeable = False
        if len(_PLANS) >= 64:
            _PLANS.clear()
        _PLANS[n] = plan
    return plan


_PLANS: dict[int, np.ndarray] = {}


@njit(cache=True, nogil=True, error_model="numpy")
def pairwise_sum(a, plan, vals, depths):
    """numpy's pairwise sum of `a` along its tree `plan` (:func:`pairwise_plan`);
    `vals` / `depths` are float64 / int64 scratch of at least the tree's depth + 1.

    The leaves are summed left to right; a finished subtree at depth d whose left sibling
    (the stack top, also at depth d) is done merges with it as left + right, exactly the
    additions of numpy's recursion.
    """
    sp = 0
    for j in range(plan.shape[0]):
        val = _block(a, plan[j, 0], plan[j, 1])
        d = plan[j, 2]
        while sp > 0 and depths[sp - 1] == d:
            sp -= 1
            val = vals[sp] + val
            d -= 1
        vals[sp] = val
        depths[sp] = d
        sp += 1
    return vals[0]


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def fmin(a, b):
    # numpy.fmin: a NaN operand yields the other one
    if math.isnan(a):
        return b
    if math.isnan(b):
        return a
    return a if a <= b else b


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def fmax(a, b):
    if math.isnan(a):
        return b
    if math.isnan(b):
        return a
    return a if a >= b else b
