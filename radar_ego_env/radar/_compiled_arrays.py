"""Array helpers of the compiled radar pass (:mod:`radar_ego_env.radar._compiled`),
written as loops: numba compiles them in a fraction of the time it takes for
``np.argsort`` and for slice assignments (whose shape check formats an error message
that alone takes seconds to compile), with the same results."""

from __future__ import annotations

import numba
import numpy as np
from numba import types

__all__ = ["first_columns", "stable_argsort"]

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}
_f8 = types.float64[::1]
_i8 = types.int64[::1]
_f8_2 = types.float64[:, ::1]


@numba.njit(types.void(_f8, types.int64, _i8, _i8), **_JIT)
def stable_argsort(key, n, order, scratch):
    """``order[:n] = np.argsort(key[:n], kind="mergesort")`` (stable: equal keys keep
    their order; no NaN keys): a bottom-up merge sort, compiled in a fraction of the time
    numba takes for ``np.argsort`` (the same order, so the same cycles)."""
    for i in range(n):
        order[i] = i
    width = 1
    passes = 0
    src, dst = order, scratch
    while width < n:
        for lo in range(0, n, 2 * width):
            mid = min(lo + width, n)
            hi = min(lo + 2 * width, n)
            i, j = lo, mid
            for k in range(lo, hi):
                if i < mid and (j >= hi or key[src[i]] <= key[src[j]]):
                    dst[k] = src[i]
                    i += 1
                else:
                    dst[k] = src[j]
                    j += 1
        src, dst = dst, src
        width *= 2
        passes += 1
    if passes % 2:  # the sorted order is in scratch
        for i in range(n):
            order[i] = scratch[i]


@numba.njit(_f8_2(_f8_2, types.int64), **_JIT)
def first_columns(a, n):
    """A C-contiguous copy of ``a[:, :n]`` (``n`` clipped to the columns there are, as
    the slice; a loop: no slice-assignment shape check, whose error message alone takes
    seconds to compile)."""
    n = min(n, a.shape[1])
    out = np.empty((a.shape[0], n))
    for row in range(a.shape[0]):
        for i in range(n):
            out[row, i] = a[row, i]
    return out
