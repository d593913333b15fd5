"""Free-surface detection of the fluid: PPE blending weights (Eq. 20-21) and the particle classes of the
free-surface-aware shifting (METHOD section 3, Fig. 2), all from the uncorrected divergence of position.
"""
import math

import numba as nb
import numpy as np

from sphfsi.core.neighbours import neighbour_lists

# div r thresholds of the PPE blending (Eq. 20-21)
ALPHA_LOW = 1.4
ALPHA_HIGH = 1.6
# threshold of the free-surface class (section 3)
CHI = 1.4

INTERIOR = 0
NEAR_SURFACE = 1
FREE_SURFACE = 2
SPLASH = 3


# elementwise and cheap: a threaded loop would cost more to compile and launch than it saves
@nb.njit(cache=True, nogil=True)
def ppe_weights(div_r):
    """alpha_a of the PPE row A_aa P_a + alpha_a sum_b A_ab P_b = alpha_a B_a (Eq. 20-21).

    The cosine ramp between 1.4 and 1.6 lets a particle approaching the surface lose its PPE coupling
    gradually instead of switching to P = 0 in one step, which would make the pressure flicker."""
    n = div_r.shape[0]
    alpha = np.empty(n)
    for a in range(n):
        d = div_r[a]
        if d >= ALPHA_HIGH:
            alpha[a] = 1.0
        elif d > ALPHA_LOW:
            alpha[a] = 0.5 * (1.0 - math.cos(math.pi * (d - ALPHA_LOW) / (ALPHA_HIGH - ALPHA_LOW)))
        else:
            alpha[a] = 0.0
    return alpha


@nb.njit(cache=True, nogil=True)
def surface_normals(grad_psi):
    """n_a = -grad psi_a / |grad psi_a| (Eq. 27); zero where grad psi vanishes (a symmetric support has no
    direction, and dividing by round-off would give an arbitrary unit vector)."""
    n = grad_psi.shape[0]
    out = np.zeros((n, 2))
    for a in range(n):
        gx = grad_psi[a, 0]
        gy = grad_psi[a, 1]
        g = math.sqrt(gx * gx + gy * gy)
        if g > 0.0:
            out[a, 0] = -gx / g
            out[a, 1] = -gy / g
    return out


@nb.njit(cache=True, nogil=True)
def _first_pass(div_r, n_neighbours, chi):
    n = div_r.shape[0]
    cls = np.empty(n, dtype=np.int8)
    for a in range(n):
        if n_neighbours[a] == 0:
            cls[a] = SPLASH
        elif div_r[a] < chi:
            cls[a] = FREE_SURFACE
        else:
            cls[a] = INTERIOR
    return cls


@nb.njit(cache=True, parallel=True, nogil=True)
def _near_surface(cls, pos, normals, fs_index, cand_index, offsets, nbrs, normal_out):
    # candidates: interior particles; sources: the free-surface subset, searched within h
    for c in nb.prange(cand_index.shape[0]):
        a = cand_index[c]
        best = -1
        best_d2 = np.inf
        for k in range(offsets[c], offsets[c + 1]):
            f = fs_index[nbrs[k]]
            dx = pos[a, 0] - pos[f, 0]
            dy = pos[a, 1] - pos[f, 1]
            d2 = dx * dx + dy * dy
            # ties (equidistant surface particles) go to the lowest index, so the result does not depend on
            # the neighbour search's cell order
            if d2 < best_d2 or (d2 == best_d2 and f < best):
                best_d2 = d2
                best = f
        if best >= 0:
            cls[a] = NEAR_SURFACE
            normal_out[a, 0] = normals[best, 0]
            normal_out[a, 1] = normals[best, 1]


@nb.njit(cache=True, parallel=True, nogil=True)
def _near_surface_in_lists(cls, pos, normals, h, offsets, nbrs, normal_out):
    # the fluid's own lists (within 2h, a superset of the h of the class): interior particles take the nearest
    # free-surface neighbour closer than h, ties to the lowest index, as _near_surface over a search within h
    h2 = h * h
    for a in nb.prange(cls.shape[0]):
        if cls[a] != INTERIOR:
            continue
        best = -1
        best_d2 = np.inf
        for k in range(offsets[a], offsets[a + 1]):
            f = nbrs[k]
            if cls[f] != FREE_SURFACE:
                continue
            dx = pos[a, 0] - pos[f, 0]
            dy = pos[a, 1] - pos[f, 1]
            d2 = dx * dx + dy * dy
            if d2 < h2 and (d2 < best_d2 or (d2 == best_d2 and f < best)):
                best_d2 = d2
                best = f
        if best >= 0:
            normal_out[a, 0] = normals[best, 0]
            normal_out[a, 1] = normals[best, 1]
            cls[a] = NEAR_SURFACE


def classify(div_r, n_neighbours, pos, normals, h, chi=CHI, lists=None):
    """Particle classes of section 3 (Fig. 2).

    div_r: uncorrected div r over all source sets (fluid, wall, structure); n_neighbours: kernel neighbours
    counted over all source sets; normals: n = -grad psi/|grad psi| per particle (see `surface_normals`).
    SPLASH: no neighbour in the kernel support. FREE_SURFACE: div r < chi, keeps its own normal.
    NEAR_SURFACE: div r >= chi and closer than h to a free-surface particle, takes the normal of the nearest one.
    INTERIOR: the rest. Returns (cls (n,) int8, normal (n,2)), the normal zero for interior and splash.
    lists: the particles' CSR neighbour lists among themselves within at least h (a step's, within 2h), which
    spare the search for the nearest free-surface particle; the same classes either way.
    """
    div_r = np.ascontiguousarray(div_r, dtype=np.float64)
    n_neighbours = np.ascontiguousarray(n_neighbours, dtype=np.int64)
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    normals = np.ascontiguousarray(normals, dtype=np.float64)
    n = div_r.shape[0]
    if n_neighbours.shape != (n,) or pos.shape != (n, 2) or normals.shape != (n, 2):
        raise ValueError("classify: div_r, n_neighbours, pos and normals must describe the same particles")
    cls = _first_pass(div_r, n_neighbours, chi)
    normal = np.zeros((n, 2))
    fs = np.flatnonzero(cls == FREE_SURFACE)
    normal[fs] = normals[fs]
    if lists is not None:
        _near_surface_in_lists(cls, pos, normals, float(h), *lists, normal)
        return cls, normal
    cand = np.flatnonzero(cls == INTERIOR)
    if fs.size and cand.size:
        offsets, nbrs = neighbour_lists(pos[cand], h, pos[fs])
        _near_surface(cls, pos, normals, fs, cand, offsets, nbrs, normal)
    return cls, normal
