"""SPH operators of the fluid (METHOD sections 1-3), one source set per call.

Every operator ADDS the contribution of one source set b to `out` for each query particle a, so that
fluid-fluid, fluid-wall and fluid-structure interactions are separate calls of the same function with different
source arrays; the caller zeroes `out` once before the first call. The neighbour lists are the CSR pair lists
(offsets, nbrs) of `sphfsi.core.neighbours.neighbour_lists(pos_a, SUPPORT * h, pos_b)`, and `grad` the kernel
gradients of their pairs, `sphfsi.core.kernel.pair_gradients(pos_a, pos_b, offsets, nbrs, h)`: grad[k] = gradW_ab
of pair k. A step reads each list's gradients a dozen times (correction, div r, viscosity, divergence, PPE,
projection, shifting), and the kernel's square root and divisions cost six times the read (the dam break's 61 000
fluid pairs: 0.62 ms a pass evaluating the kernel, 0.10 ms reading it), so they are evaluated once per list.

Self-pairs need no special treatment: the lists exclude self for a set searched against itself, and every term
below vanishes for b = a anyway (r_ab = 0 gives gradW_ab = 0, and all terms carry gradW_ab or r_ab).

Conventions: r_ab = r_a - r_b, gradW_ab = grad_a W(|r_ab|) (so r_ab . gradW_ab <= 0), L_a the kernel-gradient
correction (Eq. 13-14) as a (n, 2, 2) array; pass identity matrices for the uncorrected operator.
"""
import numba as nb

from sphfsi.core.correction import invert_moments  # noqa: F401  (part of this module's API: moments, then inversion)

# Regulariser of the 1/r_ab^2 in the Laplacian forms (Eq. 11-12), as a fraction of h.
ETA_FACTOR = 0.1


@nb.njit(cache=True, parallel=True, nogil=True)
def moment_matrix(pos_a, pos_b, vol_b, offsets, nbrs, grad, out):
    """out[a] += sum_b V_b gradW_ab (x) (r_b - r_a); its inverse is L_a (Eq. 13-14).

    Accumulated over all source sets before inversion, so that walls and structure complete the moments of the
    fluid particles next to them."""
    n = offsets.shape[0] - 1
    for a in nb.prange(n):
        m00 = 0.0
        m01 = 0.0
        m10 = 0.0
        m11 = 0.0
        xa = pos_a[a, 0]
        ya = pos_a[a, 1]
        for k in range(offsets[a], offsets[a + 1]):
            b = nbrs[k]
            dx = xa - pos_b[b, 0]
            dy = ya - pos_b[b, 1]
            gx = grad[k, 0]
            gy = grad[k, 1]
            v = vol_b[b]
            m00 -= v * gx * dx
            m01 -= v * gx * dy
            m10 -= v * gy * dx
            m11 -= v * gy * dy
        out[a, 0, 0] += m00
        out[a, 0, 1] += m01
        out[a, 1, 0] += m10
        out[a, 1, 1] += m11


@nb.njit(cache=True, inline="always")
def _corrected(L, a, gx, gy):
    return L[a, 0, 0] * gx + L[a, 0, 1] * gy, L[a, 1, 0] * gx + L[a, 1, 1] * gy


@nb.njit(cache=True, parallel=True, nogil=True)
def divergence(pos_a, vel_a, L_a, pos_b, vel_b, vol_b, offsets, nbrs, grad, out):
    """out[a] += sum_b V_b (u_b - u_a) . (L_a gradW_ab)   (Eq. 7, corrected: exact for linear u)."""
    n = offsets.shape[0] - 1
    for a in nb.prange(n):
        s = 0.0
        ua = vel_a[a, 0]
        va = vel_a[a, 1]
        for k in range(offsets[a], offsets[a + 1]):
            b = nbrs[k]
            gx = grad[k, 0]
            gy = grad[k, 1]
            cx, cy = _corrected(L_a, a, gx, gy)
            s += vol_b[b] * ((vel_b[b, 0] - ua) * cx + (vel_b[b, 1] - va) * cy)
        out[a] += s


@nb.njit(cache=True, parallel=True, nogil=True)
def scalar_gradient(pos_a, f_a, L_a, pos_b, f_b, vol_b, offsets, nbrs, grad, out):
    """out[a] (n,2) += sum_b V_b (f_b - f_a) L_a gradW_ab   (Eq. 7, corrected)."""
    n = offsets.shape[0] - 1
    for a in nb.prange(n):
        sx = 0.0
        sy = 0.0
        fa = f_a[a]
        for k in range(offsets[a], offsets[a + 1]):
            b = nbrs[k]
            gx = grad[k, 0]
            gy = grad[k, 1]
            cx, cy = _corrected(L_a, a, gx, gy)
            df = vol_b[b] * (f_b[b] - fa)
            sx += df * cx
            sy += df * cy
        out[a, 0] += sx
        out[a, 1] += sy


@nb.njit(cache=True, parallel=True, nogil=True)
def velocity_gradient(pos_a, vel_a, L_a, pos_b, vel_b, vol_b, offsets, nbrs, grad, out):
    """out[a][i, j] += sum_b V_b (u_b - u_a)_i (L_a gradW_ab)_j, i.e. (grad u)_ij = du_i/dx_j."""
    n = offsets.shape[0] - 1
    for a in nb.prange(n):
        s00 = 0.0
        s01 = 0.0
        s10 = 0.0
        s11 = 0.0
        ua = vel_a[a, 0]
        va = vel_a[a, 1]
        for k in range(offsets[a], offsets[a + 1]):
            b = nbrs[k]
            gx = grad[k, 0]
            gy = grad[k, 1]
            cx, cy = _corrected(L_a, a, gx, gy)
            v = vol_b[b]
            du = v * (vel_b[b, 0] - ua)
            dv = v * (vel_b[b, 1] - va)
            s00 += du * cx
            s01 += du * cy
            s10 += dv * cx
            s11 += dv * cy
        out[a, 0, 0] += s00
        out[a, 0, 1] += s01
        out[a, 1, 0] += s10
        out[a, 1, 1] += s11


@nb.njit(cache=True, parallel=True, nogil=True)
def pressure_gradient(pos_a, p_a, pos_b, p_b, vol_b, offsets, nbrs, grad, out):
    """out[a] (n,2) += sum_b V_b (p_a + p_b) gradW_ab   (Eq. 8).

    Deliberately uncorrected: with gradW_ba = -gradW_ab the pair terms V_a V_b (p_a + p_b) gradW_ab are
    antisymmetric, so the pressure forces conserve momentum exactly and the fluid-structure pair forces are
    equal and opposite (Eq. 46-47)."""
    n = offsets.shape[0] - 1
    for a in nb.prange(n):
        sx = 0.0
        sy = 0.0
        pa = p_a[a]
        for k in range(offsets[a], offsets[a + 1]):
            b = nbrs[k]
            gx = grad[k, 0]
            gy = grad[k, 1]
            c = vol_b[b] * (pa + p_b[b])
            sx += c * gx
            sy += c * gy
        out[a, 0] += sx
        out[a, 1] += sy


@nb.njit(cache=True, parallel=True, nogil=True)
def viscous_morris(pos_a, vel_a, rho_a, nu_a, pos_b, vel_b, rho_b, nu_b, vol_b, offsets, nbrs, grad, h, out):
    """out[a] (n,2) += sum_b V_b (rho_a nu_a + rho_b nu_b)/rho_a (r_ab . gradW_ab)/(r_ab^2 + eta^2) (u_a - u_b)

    (Eq. 11, Morris et al.), eta = 0.1 h. With r_ab . gradW_ab <= 0 this is +div(nu grad u): at a velocity
    minimum u_a - u_b < 0 and the term is positive. nu_a, nu_b may include the sub-particle-scale viscosity."""
    n = offsets.shape[0] - 1
    eta2 = (ETA_FACTOR * h) ** 2
    for a in nb.prange(n):
        sx = 0.0
        sy = 0.0
        xa = pos_a[a, 0]
        ya = pos_a[a, 1]
        ua = vel_a[a, 0]
        va = vel_a[a, 1]
        mua = rho_a[a] * nu_a[a]
        inv_rho = 1.0 / rho_a[a]
        for k in range(offsets[a], offsets[a + 1]):
            b = nbrs[k]
            dx = xa - pos_b[b, 0]
            dy = ya - pos_b[b, 1]
            gx = grad[k, 0]
            gy = grad[k, 1]
            c = vol_b[b] * (mua + rho_b[b] * nu_b[b]) * inv_rho * (dx * gx + dy * gy) / (dx * dx + dy * dy + eta2)
            sx += c * (ua - vel_b[b, 0])
            sy += c * (va - vel_b[b, 1])
        out[a, 0] += sx
        out[a, 1] += sy


@nb.njit(cache=True, parallel=True, nogil=True)
def laplacian(pos_a, f_a, pos_b, f_b, vol_b, offsets, nbrs, grad, h, out):
    """out[a] += sum_b 2 V_b (r_ab . gradW_ab)/(r_ab^2 + eta^2) (f_a - f_b)   (Eq. 12), eta = 0.1 h.

    Consistent (reproduces lap f of a quadratic f) only on a regular lattice with a complete kernel support; on a
    disordered cloud or a truncated support its error does not vanish with refinement, which is why the PPE rows
    of surface particles are blended away by alpha (Eq. 20-21)."""
    n = offsets.shape[0] - 1
    eta2 = (ETA_FACTOR * h) ** 2
    for a in nb.prange(n):
        s = 0.0
        xa = pos_a[a, 0]
        ya = pos_a[a, 1]
        fa = f_a[a]
        for k in range(offsets[a], offsets[a + 1]):
            b = nbrs[k]
            dx = xa - pos_b[b, 0]
            dy = ya - pos_b[b, 1]
            gx = grad[k, 0]
            gy = grad[k, 1]
            s += 2.0 * vol_b[b] * (dx * gx + dy * gy) / (dx * dx + dy * dy + eta2) * (fa - f_b[b])
        out[a] += s


@nb.njit(cache=True, parallel=True, nogil=True)
def position_divergence(pos_a, pos_b, vol_b, offsets, nbrs, grad, out):
    """out[a] += -sum_b V_b r_ab . gradW_ab, the uncorrected div r: about 2 in a full 2-D kernel support,
    about 1 on a flat free surface (Eq. 20-21 and the particle classes of section 3)."""
    n = offsets.shape[0] - 1
    for a in nb.prange(n):
        s = 0.0
        xa = pos_a[a, 0]
        ya = pos_a[a, 1]
        for k in range(offsets[a], offsets[a + 1]):
            b = nbrs[k]
            dx = xa - pos_b[b, 0]
            dy = ya - pos_b[b, 1]
            gx = grad[k, 0]
            gy = grad[k, 1]
            s -= vol_b[b] * (dx * gx + dy * gy)
        out[a] += s


@nb.njit(cache=True, parallel=True, nogil=True)
def kernel_gradient_sum(pos_a, pos_b, vol_b, offsets, nbrs, grad, out):
    """out[a] (n,2) += sum_b V_b gradW_ab = grad psi_a (Eq. 28); it points into the fluid at a surface, so the
    outward normal is -grad psi/|grad psi| (Eq. 27, see free_surface.surface_normals)."""
    n = offsets.shape[0] - 1
    for a in nb.prange(n):
        sx = 0.0
        sy = 0.0
        for k in range(offsets[a], offsets[a + 1]):
            b = nbrs[k]
            gx = grad[k, 0]
            gy = grad[k, 1]
            sx += vol_b[b] * gx
            sy += vol_b[b] * gy
        out[a, 0] += sx
        out[a, 1] += sy


@nb.njit(cache=True, parallel=True, nogil=True)
def mean_relative_position(pos_a, pos_b, vol_b, offsets, nbrs, wab, out):
    """out[a] (n,2) += sum_b V_b r_ab W_ab (Eq. 23): zero in a uniform distribution, pointing away from
    clusters of neighbours (the direction of the shift, Eq. 24). wab: the pairs' kernel values
    (kernel.pair_kernels, which gives their gradients in the same pass)."""
    n = offsets.shape[0] - 1
    for a in nb.prange(n):
        sx = 0.0
        sy = 0.0
        xa = pos_a[a, 0]
        ya = pos_a[a, 1]
        for k in range(offsets[a], offsets[a + 1]):
            b = nbrs[k]
            dx = xa - pos_b[b, 0]
            dy = ya - pos_b[b, 1]
            c = vol_b[b] * wab[k]
            sx += c * dx
            sy += c * dy
        out[a, 0] += sx
        out[a, 1] += sy
