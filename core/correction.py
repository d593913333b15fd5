"""Kernel-gradient correction matrix (METHOD Eq. 13-14, after Oger et al.).

L_a = ( sum_b V_b gradW_ab (x) (r_b - r_a) )^-1, so that the corrected gradient L_a gradW_ab reproduces the
gradient of any linear field exactly, also at free surfaces and corners where the kernel support is truncated.
(The tensor product is ordered gradW (x) r so that sum_b V_b (f_b - f_a) L_a gradW_ab = grad f for f linear.)

Where the moment matrix is near-singular (a particle with few or collinear neighbours: splash, a corner of a
one-particle-thick layer) its inverse would amplify noise without bound. There the correction falls back to the
identity, i.e. the uncorrected gradient; the test is det(M) below MIN_DET (a full kernel support gives det = 1)
or a condition number above MAX_COND. The returned flag array marks those particles.
"""
import numba as nb
import numpy as np

MIN_DET = 0.05
MAX_COND = 100.0


@nb.njit(cache=True, inline="always")
def invert_or_identity(m00, m01, m10, m11):
    """Inverse of a 2x2 moment matrix, or the identity where it is near-singular. Returns (inv, ok)."""
    det = m00 * m11 - m01 * m10
    frob2 = m00 * m00 + m01 * m01 + m10 * m10 + m11 * m11
    # for 2x2, sigma1/sigma2 + sigma2/sigma1 = frob^2 / |det|, a cheap condition measure
    if det < MIN_DET or frob2 > MAX_COND * det:
        return 1.0, 0.0, 0.0, 1.0, False
    inv = 1.0 / det
    return m11 * inv, -m01 * inv, -m10 * inv, m00 * inv, True


@nb.njit(cache=True, parallel=True, nogil=True)
def invert_moments(M):
    """L_a = M_a^-1 for every particle, the identity where M_a is near-singular (splash, thin filaments).

    Returns (L (n,2,2), ok (n,) bool); ok is False where the identity fallback was taken."""
    n = M.shape[0]
    L = np.empty((n, 2, 2))
    ok = np.empty(n, dtype=np.bool_)
    for a in nb.prange(n):
        i00, i01, i10, i11, good = invert_or_identity(M[a, 0, 0], M[a, 0, 1], M[a, 1, 0], M[a, 1, 1])
        L[a, 0, 0] = i00
        L[a, 0, 1] = i01
        L[a, 1, 0] = i10
        L[a, 1, 1] = i11
        ok[a] = good
    return L, ok


@nb.njit(cache=True, parallel=True, nogil=True)
def correction_matrices(pos_a, pos_b, vol_b, offsets, neighbours, gradw):
    """Correction matrix per query particle from a CSR neighbour list into source set b.

    gradw[k] is grad_a W for pair k. Returns (L (n,2,2), corrected (n,) bool).
    """
    n = offsets.shape[0] - 1
    M = np.zeros((n, 2, 2))
    for a in nb.prange(n):
        for k in range(offsets[a], offsets[a + 1]):
            b = neighbours[k]
            rx = vol_b[b] * (pos_b[b, 0] - pos_a[a, 0])
            ry = vol_b[b] * (pos_b[b, 1] - pos_a[a, 1])
            M[a, 0, 0] += gradw[k, 0] * rx
            M[a, 0, 1] += gradw[k, 0] * ry
            M[a, 1, 0] += gradw[k, 1] * rx
            M[a, 1, 1] += gradw[k, 1] * ry
    return invert_moments(M)


@nb.njit(cache=True, parallel=True, nogil=True)
def first_order_gradient_weights(pos, vol, offsets, neighbours, gradw, L):
    """Per-pair gradient weights G_ab = V_b L_a gradW_ab, so that grad f_a = sum_b (f_b - f_a) G_ab (Eq. 13-14)."""
    n = offsets.shape[0] - 1
    G = np.empty((neighbours.shape[0], 2))
    for a in nb.prange(n):
        for k in range(offsets[a], offsets[a + 1]):
            b = neighbours[k]
            G[k, 0] = vol[b] * (L[a, 0, 0] * gradw[k, 0] + L[a, 0, 1] * gradw[k, 1])
            G[k, 1] = vol[b] * (L[a, 1, 0] * gradw[k, 0] + L[a, 1, 1] * gradw[k, 1])
    return G


@nb.njit(cache=True, inline="always")
def _quadratic_basis(pos, a, b, h, p):
    """Taylor basis of f_b - f_a: (dx, dy, dx^2/2, dx dy, dy^2/2), lengths scaled by h for conditioning."""
    dx = (pos[b, 0] - pos[a, 0]) / h
    dy = (pos[b, 1] - pos[a, 1]) / h
    p[0] = dx
    p[1] = dy
    p[2] = 0.5 * dx * dx
    p[3] = dx * dy
    p[4] = 0.5 * dy * dy


@nb.njit(cache=True, parallel=True, nogil=True)
def second_order_gradient_weights(pos, vol, offsets, neighbours, wab, h, fallback):
    """Per-pair gradient weights exact for quadratic fields: weighted least squares of the Taylor expansion
    f_b - f_a = grad f . d + 1/2 d^T H d over the kernel support (weights V_b W_ab, d = r_b - r_a).

    The first-order correction reproduces linear fields only; next to a free surface its stencil is one-sided
    and the gradient of a quadratic field (bending) is then evaluated at the stencil's centroid, about one
    spacing inside the surface, which makes coarse plates far too flexible. Fitting the curvature terms
    removes that bias. Where the 5x5 moment matrix is ill-conditioned (too few neighbours) the first-order
    weights `fallback` are kept. Returns (G (npairs, 2), second_order (n,) bool)."""
    n = offsets.shape[0] - 1
    G = fallback.copy()
    ok = np.zeros(n, dtype=np.bool_)
    for a in nb.prange(n):
        M = np.zeros((5, 5))
        p = np.empty(5)
        for k in range(offsets[a], offsets[a + 1]):
            b = neighbours[k]
            _quadratic_basis(pos, a, b, h, p)
            wk = vol[b] * wab[k]
            for i in range(5):
                for j in range(5):
                    M[i, j] += wk * p[i] * p[j]
        scale = 0.0
        for i in range(5):
            scale = max(scale, M[i, i])
        if scale <= 0.0:
            continue
        ev = np.linalg.eigvalsh(M)
        if ev[0] < 1e-4 * ev[4]:
            continue
        Minv = np.linalg.inv(M)
        for k in range(offsets[a], offsets[a + 1]):
            b = neighbours[k]
            _quadratic_basis(pos, a, b, h, p)
            wk = vol[b] * wab[k] / h
            gx = 0.0
            gy = 0.0
            for j in range(5):
                gx += Minv[0, j] * p[j]
                gy += Minv[1, j] * p[j]
            G[k, 0] = wk * gx
            G[k, 1] = wk * gy
        ok[a] = True
    return G, ok


def reverse_pairs(offsets, neighbours):
    """rev[k] is the index of pair (b, a) for pair k = (a, b) of a symmetric neighbour list."""
    first = np.repeat(np.arange(offsets.shape[0] - 1, dtype=np.int64), np.diff(offsets))
    n = offsets.shape[0] - 1
    key = first * n + neighbours
    rkey = neighbours * n + first
    order = np.argsort(key)
    pos = np.searchsorted(key[order], rkey)
    if pos.max(initial=0) >= len(key) or not np.array_equal(key[order][pos], rkey):
        raise ValueError("neighbour list is not symmetric")
    return order[pos]
