"""Time integration of the TL-SPH solid: central difference with Rayleigh mass-proportional damping (Eq. 45).

Written as kick-drift-kick so that velocities are available at whole steps (the coupling interface needs them)
and so that the step may change between coupling windows:

    v_{n+1/2} = (v_n + dt/2 a_n) / (1 + xi dt/2)
    x_{n+1}   = x_n + dt v_{n+1/2}
    v_{n+1}   = v_{n+1/2} + dt/2 (a_{n+1} - xi v_{n+1/2})

For a constant dt, eliminating the whole-step velocities gives exactly Eq. 45,
U_{n+1} = 4/(2 + xi dt) U_n + (xi dt - 2)/(2 + xi dt) U_{n-1} + 2 dt^2/(2 + xi dt) a_n.
"""
import numba as nb

from .tlsph import NON_FINITE, NON_POSITIVE_JACOBIAN, OK, accelerations, deformation_and_stress


@nb.njit(cache=True, parallel=True, nogil=True)
def _kick_drift(x, v, acc, free, dt, xi):
    damp = 1.0 / (1.0 + 0.5 * xi * dt)
    for i in nb.prange(x.shape[0]):
        if free[i]:
            for d in range(2):
                v[i, d] = (v[i, d] + 0.5 * dt * acc[i, d]) * damp
                x[i, d] += dt * v[i, d]


@nb.njit(cache=True, parallel=True, nogil=True)
def _kick(v, acc, free, dt, xi):
    for i in nb.prange(v.shape[0]):
        if free[i]:
            for d in range(2):
                v[i, d] += 0.5 * dt * (acc[i, d] - xi * v[i, d])


@nb.njit(cache=True, nogil=True)
def run_steps(n_steps, dt, x, v, acc, free, vol, rho, offsets, nbrs, G, Ga, Gb, lam, mu, alpha, beta, c, h, xi,
              f_ext, gx, gy, F, sigma, P, C, work):
    """Advance n_steps steps of size dt in place. `work` is a length-1 array accumulating the stress work.

    Returns (steps_done, status, particle): status OK, NON_POSITIVE_JACOBIAN or NON_FINITE; on failure the
    arrays hold the state of the failed step so that it can be written out for diagnosis."""
    for s in range(n_steps):
        _kick_drift(x, v, acc, free, dt, xi)
        bad, dw = deformation_and_stress(x, vol, offsets, nbrs, G, lam, mu, F, sigma, P, C)
        if bad >= 0:
            return s, NON_POSITIVE_JACOBIAN, bad
        work[0] += dw
        bad = accelerations(x, v, vol, rho, offsets, nbrs, Ga, Gb, P, C, alpha, beta, c, h, f_ext, gx, gy, acc)
        if bad >= 0:
            return s, NON_FINITE, bad
        _kick(v, acc, free, dt, xi)
    return n_steps, OK, -1
