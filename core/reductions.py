"""One-pass reductions over particle arrays that a solver's step runs several times (a speed for its time step, its
blow-up test and its shift; a finite test of what it computed).

numpy does each in several passes with temporaries: np.sqrt((v ** 2).sum(axis=1)).max() of 3 200 (n, 2) velocities
is four passes and three arrays, about 25 us, where one compiled pass takes a few; the fluid step ran some
30 such reductions. The results are those of the numpy expressions to the bit: the same products and sums in the
same order (sqrt is correctly rounded and monotonic, so the largest root is the root of the largest sum).
"""
import math

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True)
def _largest_norm(a):
    best = 0.0
    for i in range(a.shape[0]):
        s = a[i, 0] * a[i, 0] + a[i, 1] * a[i, 1]
        if s > best or s != s:   # a NaN wins, as it does in numpy's max
            best = s
            if s != s:
                break
    return math.sqrt(best)


def largest_norm(a: np.ndarray) -> float:
    """max_i |a_i| of an (n, 2) array: float(np.sqrt((a ** 2).sum(axis=1)).max()), 0 for n = 0 (numpy would
    raise), NaN if any component is NaN."""
    if a.shape[0] == 0:
        return 0.0
    return float(_largest_norm(np.ascontiguousarray(a, dtype=np.float64)))


@nb.njit(cache=True, nogil=True)
def _all_finite(flat):
    for i in range(flat.shape[0]):
        if not math.isfinite(flat[i]):
            return False
    return True


def all_finite(a: np.ndarray) -> bool:
    """np.isfinite(a).all() of a float array of any shape, without the array of flags."""
    a = np.asarray(a)
    if a.dtype != np.float64:
        return bool(np.isfinite(a).all())
    return bool(_all_finite(a.reshape(-1)))


@nb.njit(cache=True, nogil=True)
def _any_outside(a, lo0, lo1, hi0, hi1):
    for i in range(a.shape[0]):
        if a[i, 0] < lo0 or a[i, 0] > hi0 or a[i, 1] < lo1 or a[i, 1] > hi1:
            return True
    return False


def any_outside(a: np.ndarray, lo, hi) -> bool:
    """((a < lo) | (a > hi)).any() of an (n, 2) array and a box [lo, hi] (a NaN is outside of nothing, as there)."""
    if a.shape[0] == 0:
        return False
    return bool(_any_outside(np.ascontiguousarray(a, dtype=np.float64), float(lo[0]), float(lo[1]), float(hi[0]),
                             float(hi[1])))
