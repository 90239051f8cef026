"""numpy's summation order in compiled code.

A mean taken in a numba kernel that must equal, to the bit, the one numpy takes of the
same contiguous float64 array (``np.mean``, ``ndarray.sum``) has to add in numpy's
order: pairwise, in blocks of at most 128 values with eight running sums.
:func:`pairwise_sum` does.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

__all__ = ["pairwise_sum"]


@numba.njit(cache=True)
def _block_sum(a: FloatArray, lo: int, n: int) -> float:
    """``a[lo:lo + n].sum()`` for ``n <= 128`` as numpy sums it: sequentially below
    eight, else with eight running sums."""
    res: float
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@numba.njit(cache=True)
def pairwise_sum(a: FloatArray, lo: int, n: int) -> float:
    """``a[lo:lo + n].sum()`` as numpy sums a contiguous float64 array, so that means
    agree to the bit: blocks of at most 128 (:func:`_block_sum`); a longer run is
    split in two, the first part a multiple of eight, and the two sums added.  The
    recursion runs on an explicit stack (a recursive kernel loaded from numba's cache
    crashed)."""
    if n <= 128:
        return _block_sum(a, lo, n)
    s_lo = np.empty(64, dtype=np.int64)
    s_n = np.empty(64, dtype=np.int64)
    s_stage = np.empty(64, dtype=np.int64)  # 0: fresh, 1: first half asked, 2: second
    s_first = np.empty(64)
    sp = 0
    s_lo[0], s_n[0], s_stage[0] = lo, n, 0
    ret = 0.0
    while sp >= 0:
        c_lo, c_n = s_lo[sp], s_n[sp]
        if c_n <= 128:
            ret = _block_sum(a, c_lo, c_n)
            sp -= 1
            continue
        half = c_n // 2
        half -= half % 8
        stage = s_stage[sp]
        if stage == 0:
            s_stage[sp] = 1
            sp += 1
            s_lo[sp], s_n[sp], s_stage[sp] = c_lo, half, 0
        elif stage == 1:
            s_first[sp] = ret
            s_stage[sp] = 2
            sp += 1
            s_lo[sp], s_n[sp], s_stage[sp] = c_lo + half, c_n - half, 0
        else:
            ret = s_first[sp] + ret
            sp -= 1
    return ret
