"""Total-Lagrangian SPH operators for a plane-strain elastic solid (METHOD Eq. 34-44).

All sums run over the neighbour list built once on the reference configuration X. The reference gradient
enters only through per-pair weights G_ab, built once, such that grad f_a = sum_b (f_b - f_a) G_ab on X:
G_ab = V_b L_a grad W_ab for the corrected kernel of Eq. 13-14 (sphfsi.core.correction has the variants).

Forces are the exact derivative of the discrete strain energy sum_a V_a psi(F_a), which gives the symmetric
form of Eq. 44 and, for the first-order weights, is identical to it:
    m_a du_a/dt = sum_b ( V_a P_a G_ab - V_b P_b G_ba )
where G_ba is the weight of the reverse pair (b, a). Every pair term is antisymmetric: momentum is conserved,
and with an energy-derived stress the semi-discrete system conserves energy.
"""
import math

import numba as nb
import numpy as np

# status codes returned by the kernels; the solver turns them into messages
OK = 0
NON_POSITIVE_JACOBIAN = 1
NON_FINITE = 2


@nb.njit(cache=True, parallel=True, nogil=True)
def deformation_and_stress(x, vol, offsets, nbrs, G, lam, mu, F, sigma, P, C):
    """F_a = sum_b (x_b - x_a) (x) G_ab (Eq. 36), Green-Lagrange E = (F^T F - I)/2 (Eq. 39, equal to
    (H^T + H + H^T H)/2 with H = F - I), Euler-Almansi e = F^-T E F^-1 (Eq. 38), plane-strain Hooke
    sigma = lam tr(e) I + 2 mu e (Eq. 37), P = J sigma F^-T (Eq. 35). C = J F^-T (cofactor of F) is kept to
    push the artificial viscosity to the reference frame (Eq. 43).

    Fills F, sigma, P, C in place. Returns (index of the first particle with det F <= 0 or a non-finite F, or
    -1; the stress work of the update, sum_a V_a (P_old + P_new)/2 : (F_new - F_old), trapezoidal). The work
    is taken here, while the old F and P are still in the arrays, to avoid copying them every step."""
    n = x.shape[0]
    bad = np.full(n, False)
    # each particle's part of the work, summed in particle order after the loop: a reduction across the threads
    # adds partial sums whose rounding depends on how the loop was split among them (TBB steals work, so the split
    # changes from run to run)
    work_parts = np.zeros(n)
    for a in nb.prange(n):
        f00 = 0.0
        f01 = 0.0
        f10 = 0.0
        f11 = 0.0
        for k in range(offsets[a], offsets[a + 1]):
            b = nbrs[k]
            dx = x[b, 0] - x[a, 0]
            dy = x[b, 1] - x[a, 1]
            f00 += dx * G[k, 0]
            f01 += dx * G[k, 1]
            f10 += dy * G[k, 0]
            f11 += dy * G[k, 1]
        d00 = f00 - F[a, 0, 0]
        d01 = f01 - F[a, 0, 1]
        d10 = f10 - F[a, 1, 0]
        d11 = f11 - F[a, 1, 1]
        po00 = P[a, 0, 0]
        po01 = P[a, 0, 1]
        po10 = P[a, 1, 0]
        po11 = P[a, 1, 1]
        F[a, 0, 0] = f00
        F[a, 0, 1] = f01
        F[a, 1, 0] = f10
        F[a, 1, 1] = f11
        j = f00 * f11 - f01 * f10
        if not (j > 0.0) or not math.isfinite(j):
            bad[a] = True
            continue
        i00 = f11 / j
        i01 = -f01 / j
        i10 = -f10 / j
        i11 = f00 / j
        e00 = 0.5 * (f00 * f00 + f10 * f10 - 1.0)
        e01 = 0.5 * (f00 * f01 + f10 * f11)
        e11 = 0.5 * (f01 * f01 + f11 * f11 - 1.0)
        # Euler-Almansi F^-T E F^-1
        m00 = e00 * i00 + e01 * i10
        m01 = e00 * i01 + e01 * i11
        m10 = e01 * i00 + e11 * i10
        m11 = e01 * i01 + e11 * i11
        a00 = i00 * m00 + i10 * m10
        a01 = i00 * m01 + i10 * m11
        a11 = i01 * m01 + i11 * m11
        tr = a00 + a11
        s00 = lam * tr + 2.0 * mu * a00
        s01 = 2.0 * mu * a01
        s11 = lam * tr + 2.0 * mu * a11
        sigma[a, 0, 0] = s00
        sigma[a, 0, 1] = s01
        sigma[a, 1, 0] = s01
        sigma[a, 1, 1] = s11
        c00 = f11
        c01 = -f10
        c10 = -f01
        c11 = f00
        C[a, 0, 0] = c00
        C[a, 0, 1] = c01
        C[a, 1, 0] = c10
        C[a, 1, 1] = c11
        p00 = s00 * c00 + s01 * c10
        p01 = s00 * c01 + s01 * c11
        p10 = s01 * c00 + s11 * c10
        p11 = s01 * c01 + s11 * c11
        P[a, 0, 0] = p00
        P[a, 0, 1] = p01
        P[a, 1, 0] = p10
        P[a, 1, 1] = p11
        work_parts[a] = 0.5 * vol[a] * ((po00 + p00) * d00 + (po01 + p01) * d01 + (po10 + p10) * d10
                                        + (po11 + p11) * d11)
    work = 0.0
    for a in range(n):
        work += work_parts[a]
    for a in range(n):
        if bad[a]:
            return a, work
    return -1, work


@nb.njit(cache=True, parallel=True, nogil=True)
def accelerations(x, v, vol, rho, offsets, nbrs, Ga, Gb, P, C, alpha, beta, c, h, f_ext, gx, gy, acc):
    """du_a/dt = 1/(rho V_a) sum_b [ (P_a Ga_ab - P_b Gb_ab)                              stress, Eq. 44
                                    - rho Pi_ab / 2 (C_a Ga_ab - C_b Gb_ab) ]              viscosity, Eq. 41-43
               + f_ext_a / (rho V_a) + g,
    with the pair weights Ga_ab = V_a G_ab and Gb_ab = V_b G_ba (see pair_weights).
    Pi_ab = -alpha c phi + beta phi^2 for approaching pairs (else 0), phi = h (v_ab . x_ab)/(|x_ab|^2 + 0.01 h^2)
    in the current configuration; C = J F^-T maps it to the reference frame.
    Returns the index of the first particle with a non-finite acceleration, or -1."""
    n = x.shape[0]
    eta2 = 0.01 * h * h
    use_av = alpha > 0.0 or beta > 0.0
    bad = np.full(n, False)
    for a in nb.prange(n):
        ax = 0.0
        ay = 0.0
        pa00 = P[a, 0, 0]
        pa01 = P[a, 0, 1]
        pa10 = P[a, 1, 0]
        pa11 = P[a, 1, 1]
        for k in range(offsets[a], offsets[a + 1]):
            b = nbrs[k]
            gax = Ga[k, 0]
            gay = Ga[k, 1]
            gbx = Gb[k, 0]
            gby = Gb[k, 1]
            ax += pa00 * gax + pa01 * gay - P[b, 0, 0] * gbx - P[b, 0, 1] * gby
            ay += pa10 * gax + pa11 * gay - P[b, 1, 0] * gbx - P[b, 1, 1] * gby
            if use_av:
                rx = x[a, 0] - x[b, 0]
                ry = x[a, 1] - x[b, 1]
                vr = (v[a, 0] - v[b, 0]) * rx + (v[a, 1] - v[b, 1]) * ry
                if vr < 0.0:
                    phi = h * vr / (rx * rx + ry * ry + eta2)
                    q = 0.5 * rho * (-alpha * c * phi + beta * phi * phi)
                    ax -= q * (C[a, 0, 0] * gax + C[a, 0, 1] * gay - C[b, 0, 0] * gbx - C[b, 0, 1] * gby)
                    ay -= q * (C[a, 1, 0] * gax + C[a, 1, 1] * gay - C[b, 1, 0] * gbx - C[b, 1, 1] * gby)
        inv_m = 1.0 / (rho * vol[a])
        ax = (ax + f_ext[a, 0]) * inv_m + gx   # g: the body's own weight per unit mass (0 where switched off)
        ay = (ay + f_ext[a, 1]) * inv_m + gy
        acc[a, 0] = ax
        acc[a, 1] = ay
        if not (math.isfinite(ax) and math.isfinite(ay)):
            bad[a] = True
    for a in range(n):
        if bad[a]:
            return a
    return -1


def pair_weights(vol, offsets, nbrs, G, rev):
    """Ga_ab = V_a G_ab and Gb_ab = V_b G_ba, stored per pair: the reference weights never change, so the
    reverse-pair lookup and the volume products are paid once instead of every step."""
    first = np.repeat(np.arange(offsets.shape[0] - 1), np.diff(offsets))
    return vol[first, None] * G, vol[nbrs, None] * G[rev]
