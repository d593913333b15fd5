"""Mechanical energy of the fluid (per metre of depth, J/m): what a run records each output instant and what its
energy guard watches (a closed system's total can only fall: viscosity, shifting's regularisation and the
projection dissipate; a total that rises beyond the work put in is an instability)."""
import numpy as np


def kinetic(density: float, vol: np.ndarray, v: np.ndarray) -> float:
    """1/2 rho sum_a V_a |u_a|^2."""
    return 0.5 * density * float(vol @ np.einsum("ij,ij->i", v, v)) if len(vol) else 0.0


def potential(density: float, vol: np.ndarray, x: np.ndarray, gravity) -> float:
    """-rho sum_a V_a g . r_a (zero at the origin)."""
    if not len(vol):
        return 0.0
    return -density * float(vol @ (x @ np.asarray(gravity, dtype=np.float64)))


def boundary_power(force: np.ndarray, v: np.ndarray) -> float:
    """The power a boundary set puts into the fluid: its particles feel the pressure forces `force` from the fluid
    and push back with -force while moving at v, so -sum_w F_w . u_w."""
    return -float(np.einsum("ij,ij->", force, v)) if len(force) else 0.0
