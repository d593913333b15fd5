"""Sub-particle-scale turbulence of the fluid, Smagorinsky type after Gotoh et al. (METHOD Eq. 3).

nu_T = (z Delta)^2 sqrt(2 S_ij S_ij), S = (grad u + grad u^T)/2, Delta = h. Only the strain rate enters, so a
rigid rotation (antisymmetric grad u) gets no eddy viscosity. The result is added to the molecular viscosity in
the Morris term (`operators.viscous_morris`, Eq. 11), which takes nu per particle on both sides of a pair.
"""
import math

import numba as nb
import numpy as np

# range of the Smagorinsky coefficient z given with Eq. 3
COEFFICIENT_MIN = 0.1
COEFFICIENT_MAX = 0.25


# elementwise: not worth a threaded loop
@nb.njit(cache=True, nogil=True)
def _sps_viscosity(grad_u, length):
    n = grad_u.shape[0]
    nu_t = np.empty(n)
    for a in range(n):
        s00 = grad_u[a, 0, 0]
        s11 = grad_u[a, 1, 1]
        s01 = 0.5 * (grad_u[a, 0, 1] + grad_u[a, 1, 0])
        nu_t[a] = length * length * math.sqrt(2.0 * (s00 * s00 + s11 * s11 + 2.0 * s01 * s01))
    return nu_t


def sps_viscosity(grad_u, h, coefficient):
    """Eddy viscosity nu_T per particle (Eq. 3) from grad_u (n,2,2), grad_u[a][i, j] = du_i/dx_j, Delta = h and
    z = coefficient in [0.1, 0.25]."""
    if not COEFFICIENT_MIN <= coefficient <= COEFFICIENT_MAX:
        raise ValueError(
            f"SPS coefficient z must lie in [{COEFFICIENT_MIN}, {COEFFICIENT_MAX}], got {coefficient}")
    if not (h > 0.0 and math.isfinite(h)):
        raise ValueError(f"smoothing length h must be positive and finite, got {h}")
    grad_u = np.ascontiguousarray(grad_u, dtype=np.float64)
    if grad_u.ndim != 3 or grad_u.shape[1:] != (2, 2):
        raise ValueError(f"grad_u must have shape (n, 2, 2), got {grad_u.shape}")
    return _sps_viscosity(grad_u, float(coefficient) * float(h))


class SPSTurbulence:
    """Scene part `turbulence = {model = "sps", coefficient = z}`."""

    def __init__(self, coefficient):
        self.coefficient = float(coefficient)

    def eddy_viscosity(self, grad_u, h):
        return sps_viscosity(grad_u, h, self.coefficient)
