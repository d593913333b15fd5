"""Cubic B-spline kernel in 2-D (METHOD Eq. 5), support radius 2h.

W(r, h) = a_d * (2/3 - q^2 + q^3/2)   for 0 <= q < 1
          a_d * (2 - q)^3 / 6          for 1 <= q < 2
          0                            otherwise,     q = r/h, a_d = 15 / (7 pi h^2).
"""
import math

import numba as nb
import numpy as np

SUPPORT = 2.0  # kernel support radius in units of h
_NORM_2D = 15.0 / (7.0 * math.pi)


@nb.njit(cache=True, inline="always")
def w(r, h):
    q = r / h
    a = _NORM_2D / (h * h)
    if q < 1.0:
        return a * (2.0 / 3.0 - q * q + 0.5 * q * q * q)
    if q < 2.0:
        t = 2.0 - q
        return a * t * t * t / 6.0
    return 0.0


@nb.njit(cache=True, inline="always")
def dw_dr(r, h):
    """Radial derivative dW/dr (<= 0)."""
    q = r / h
    a = _NORM_2D / (h * h * h)
    if q < 1.0:
        return a * (-2.0 * q + 1.5 * q * q)
    if q < 2.0:
        t = 2.0 - q
        return -0.5 * a * t * t
    return 0.0


@nb.njit(cache=True, inline="always")
def grad_w(dx, dy, h):
    """Gradient of W(|r_a - r_b|) with respect to r_a, given (dx, dy) = r_a - r_b."""
    r = math.sqrt(dx * dx + dy * dy)
    if r < 1e-12 * h:
        return 0.0, 0.0
    f = dw_dr(r, h) / r
    return f * dx, f * dy


@nb.njit(cache=True, parallel=True, nogil=True)
def pair_kernels(pos_a, pos_b, offsets, neighbours, h):
    """Kernel value and gradient (w.r.t. the first particle) for every pair of a CSR neighbour list of query set
    pos_a into source set pos_b (pos_b may be pos_a).

    Returns (w_ab, gradw_ab) with shapes (npairs,) and (npairs, 2); pair k of particle a is
    (a, neighbours[k]) for offsets[a] <= k < offsets[a+1].
    """
    n = offsets.shape[0] - 1
    npairs = neighbours.shape[0]
    wab = np.empty(npairs)
    gab = np.empty((npairs, 2))
    for a in nb.prange(n):
        for k in range(offsets[a], offsets[a + 1]):
            b = neighbours[k]
            dx = pos_a[a, 0] - pos_b[b, 0]
            dy = pos_a[a, 1] - pos_b[b, 1]
            wab[k] = w(math.sqrt(dx * dx + dy * dy), h)
            gx, gy = grad_w(dx, dy, h)
            gab[k, 0] = gx
            gab[k, 1] = gy
    return wab, gab


@nb.njit(cache=True, parallel=True, nogil=True)
def pair_gradients(pos_a, pos_b, offsets, neighbours, h):
    """gradW_ab (w.r.t. the query particle a) of every pair of a CSR neighbour list of query set pos_a into source
    set pos_b (pos_b may be pos_a): (npairs, 2), row k for pair k. What the fluid's operators read instead of
    evaluating the kernel in each of their passes (fluid_service/operators.py)."""
    n = offsets.shape[0] - 1
    grad = np.empty((neighbours.shape[0], 2))
    for a in nb.prange(n):
        xa = pos_a[a, 0]
        ya = pos_a[a, 1]
        for k in range(offsets[a], offsets[a + 1]):
            b = neighbours[k]
            gx, gy = grad_w(xa - pos_b[b, 0], ya - pos_b[b, 1], h)
            grad[k, 0] = gx
            grad[k, 1] = gy
    return grad


def self_value(h: float) -> float:
    """W(0, h): the particle's own contribution to kernel sums (neighbour lists exclude self)."""
    return _NORM_2D / (h * h) * 2.0 / 3.0
