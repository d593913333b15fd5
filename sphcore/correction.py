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


@nb.njit(cache=True, parallel=True)
def correction_matrices(pos_a, pos_b, vol_b, offsets, neighbours, gradw):
    """Correction matrix per query particle from a CSR neighbour list into source set b.

    gradw[k] is grad_a W for pair k. Returns (L (n,2,2), corrected (n,) bool).
    """
    n = offsets.shape[0] - 1
    out = np.empty((n, 2, 2))
    ok = np.empty(n, dtype=np.bool_)
    for a in nb.prange(n):
        m00 = 0.0
        m01 = 0.0
        m10 = 0.0
        m11 = 0.0
        for k in range(offsets[a], offsets[a + 1]):
            b = neighbours[k]
            rx = vol_b[b] * (pos_b[b, 0] - pos_a[a, 0])
            ry = vol_b[b] * (pos_b[b, 1] - pos_a[a, 1])
            m00 += gradw[k, 0] * rx
            m01 += gradw[k, 0] * ry
            m10 += gradw[k, 1] * rx
            m11 += gradw[k, 1] * ry
        i00, i01, i10, i11, good = invert_or_identity(m00, m01, m10, m11)
        out[a, 0, 0] = i00
        out[a, 0, 1] = i01
        out[a, 1, 0] = i10
        out[a, 1, 1] = i11
        ok[a] = good
    return out, ok
