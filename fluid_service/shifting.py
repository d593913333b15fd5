"""Particle shifting of the fluid (METHOD section 3, Eq. 22-33).

A scene picks one variant: none (the caller shifts nothing), `standard_shift` (Eq. 24-25 everywhere), or
`standard_shift` followed by `free_surface_shift` (the paper's Eq. 26-32). `taylor_correct` then carries pressure
and velocity to the shifted positions (Eq. 22, 33).

Sign and scale of Eq. 24, Dr_a = eps * rbar_a with rbar_a = sum_b V_b r_ab W_ab (Eq. 23, r_ab = r_a - r_b,
`operators.mean_relative_position`):
- Sign +. A close neighbour b has a larger W_ab (r W(r) decreases with r beyond q = 0.52, and lattice neighbours
  sit at q >= 0.83), so its term r_ab W_ab points from b towards a: rbar points away from clusters, and +eps rbar
  moves the particle towards lower particle concentration.
- No extra factor. V_b W_ab is dimensionless, so eps rbar already is a length. Its size: for a particle displaced
  by d from its site in a lattice, d rbar / d d = (sum_b V_b W_ab + 1/2 sum_b V_b r_ab dW/dr) I. In the continuum
  with the particle itself included both sums are 1 and -1 and cancel; the neighbour lists exclude the particle,
  so what is left is -V_a W(0) = -(10 / 7 pi) (dx/h)^2 = -0.316 at h = 1.2 dx (measured on the lattice: -0.304).
  So Dr = -0.30 eps d: independent of resolution, 3-6 % of the disorder per call for eps = 0.1-0.2 (a 0.1 dx
  displacement is shifted back by 0.003-0.006 dx). Applied every step this relaxes the disorder over some
  15-30 steps without overshoot, and the shift stays far below dx, where the first-order Taylor transfer of
  Eq. 22 is accurate. Normalising by sum_b V_b W_ab would only scale this by 1/0.68 and was not adopted.
- The cap |Dr| <= 0.2 h (after Lind et al.) shortens the vector and keeps its direction. With eps <= 0.2 it is
  hardly ever reached (|rbar| <= 0.35 h measured for a lattice jittered by +-0.45 dx); it guards against
  particles that come very close, and against a larger eps.
- At a flat free surface rbar = 0.22 dx points straight out of the fluid (the missing half of the support looks
  like an empty region), so the standard shift moves the surface row outward by 0.044 dx per call at eps = 0.2:
  the drift that `free_surface_shift` removes.

All functions are elementwise over particles; a threaded loop would cost more to compile and launch than it saves,
so none is parallel.
"""
import math

import numba as nb
import numpy as np

from sphfsi.fluid_service.free_surface import FREE_SURFACE, NEAR_SURFACE, SPLASH

# Largest shift as a fraction of h (Lind et al.).
MAX_SHIFT_FACTOR = 0.2


@nb.njit(cache=True, inline="always")
def _capped(sx, sy, cap):
    s = math.sqrt(sx * sx + sy * sy)
    if s > cap:
        f = cap / s
        return sx * f, sy * f
    return sx, sy


@nb.njit(cache=True, nogil=True)
def base_shift(rbar, h, eps):
    """Dr_a = eps * rbar_a (Eq. 24-25), capped at |Dr_a| <= 0.2 h. rbar: (n,2) over all source sets."""
    if not (eps > 0.0 and eps < math.inf):
        raise ValueError("shifting coefficient eps must be positive and finite")
    if not (h > 0.0 and h < math.inf):
        raise ValueError("smoothing length h must be positive and finite")
    n = rbar.shape[0]
    dr = np.empty((n, 2))
    cap = MAX_SHIFT_FACTOR * h
    for a in range(n):
        dr[a, 0], dr[a, 1] = _capped(eps * rbar[a, 0], eps * rbar[a, 1], cap)
    return dr


@nb.njit(cache=True, nogil=True)
def standard_shift(rbar, n_neighbours, h, eps):
    """The base shift wherever the particle has kernel neighbours (counted over all source sets), zero for
    splash particles, with no free-surface treatment: surface particles are pushed out of the fluid."""
    dr = base_shift(rbar, h, eps)
    for a in range(dr.shape[0]):
        if n_neighbours[a] == 0:
            dr[a, 0] = 0.0
            dr[a, 1] = 0.0
    return dr


@nb.njit(cache=True, nogil=True)
def free_surface_shift(dr, cls, normal):
    """The paper's correction (Eq. 26-32): interior particles keep dr; FREE_SURFACE and NEAR_SURFACE particles
    keep only its tangential part dr (I - n (x) n); SPLASH particles get zero.

    cls, normal as returned by `free_surface.classify`. A surface particle without a normal (grad psi = 0, a
    symmetric filament) has no tangent to slide along, so it is not shifted at all rather than pushed off the
    surface in an arbitrary direction."""
    n = dr.shape[0]
    out = np.empty((n, 2))
    for a in range(n):
        c = cls[a]
        sx = dr[a, 0]
        sy = dr[a, 1]
        if c == SPLASH:
            sx = 0.0
            sy = 0.0
        elif c == FREE_SURFACE or c == NEAR_SURFACE:
            nx = normal[a, 0]
            ny = normal[a, 1]
            m = math.sqrt(nx * nx + ny * ny)
            if m > 0.0:
                nx /= m
                ny /= m
                dn = sx * nx + sy * ny
                sx -= dn * nx
                sy -= dn * ny
            else:
                sx = 0.0
                sy = 0.0
        out[a, 0] = sx
        out[a, 1] = sy
    return out


@nb.njit(cache=True, nogil=True)
def taylor_correct(dr, grad_p, grad_u, p, u):
    """First-order transfer to the shifted position (Eq. 22, 33): p' = p + grad p . dr and
    u'_i = u_i + (du_i/dx_j) dr_j, grad_u[a][i, j] = du_i/dx_j as from `operators.velocity_gradient`.
    Returns new arrays (p', u')."""
    n = dr.shape[0]
    p_new = np.empty(n)
    u_new = np.empty((n, 2))
    for a in range(n):
        dx = dr[a, 0]
        dy = dr[a, 1]
        p_new[a] = p[a] + grad_p[a, 0] * dx + grad_p[a, 1] * dy
        u_new[a, 0] = u[a, 0] + grad_u[a, 0, 0] * dx + grad_u[a, 0, 1] * dy
        u_new[a, 1] = u[a, 1] + grad_u[a, 1, 0] * dx + grad_u[a, 1, 1] * dy
    return p_new, u_new


class StandardShifting:
    """Scene part `shifting = "standard"`: Eq. 24-25 everywhere, no surface treatment. `displacement` takes the
    step's travel (dt times the largest fluid speed), which the per-step variants do not use, and an eps that
    replaces theirs (for PerTravel)."""
    name = "standard"

    def __init__(self, eps):
        self.eps = float(eps)

    def displacement(self, rbar, n_neighbours, cls, normal, h, travel=None, eps=None, dt=None):
        return standard_shift(rbar, n_neighbours, h, self.eps if eps is None else eps)


class FreeSurfaceShifting(StandardShifting):
    """Scene part `shifting = "free_surface"`: the paper's Eq. 26-32 on top of the standard shift."""
    name = "free_surface"

    def displacement(self, rbar, n_neighbours, cls, normal, h, travel=None, eps=None, dt=None):
        return free_surface_shift(standard_shift(rbar, n_neighbours, h, self.eps if eps is None else eps), cls,
                                  normal)


# The step's travel at which a PerTravel shift equals the per-step one: a CFL-limited step at the default
# fluid.time_step.cfl = 0.25, whose fastest particle moves 0.25 h.
REFERENCE_TRAVEL = 0.25


class PerTravel:
    """Scene part `shifting_per = "travel"`: the variant's shift scaled by the step's travel over 0.25 h,
    eps_step = eps * dt max|u| / (0.25 h), so that the shift per unit of time (and of distance moved) does not
    depend on the time step, as in Xu et al.'s original form (2009), where the shift is proportional to
    max|u| dt. The paper's shift (`shifting_per = "step"`) is a fixed fraction per step, so that halving dt
    doubles the shifting a flow receives over a given time. Both agree at the default CFL when it sets dt."""

    def __init__(self, base):
        self.base = base
        self.name = f"{base.name} per travel"
        self.eps = base.eps

    def displacement(self, rbar, n_neighbours, cls, normal, h, travel=None, eps=None, dt=None):
        factor = travel / (REFERENCE_TRAVEL * h)
        if not factor > 0.0:   # a fluid at rest moves nothing, and is shifted nothing
            return np.zeros_like(rbar)
        return self.base.displacement(rbar, n_neighbours, cls, normal, h, eps=self.base.eps * factor)


class PerTime:
    """Scene part `shifting_per = "time"`: the variant's shift scaled by dt U / (0.25 h), U the larger of the scene's
    speed scale (sqrt(2 g H), the fastest prescribed wall) and the fastest particle's speed: the shift per unit of
    time does not depend on the step, as with PerTravel, but a fluid slower than its speed scale (at rest, or
    sloshing) keeps being shifted as the scale says. Equal to the per-step shift at CFL-limited steps of the default
    CFL 0.25 in a flow at least as fast as its scale; half of it at half that CFL. A scene without a speed scale (no
    gravity, no moving wall) is shifted as PerTravel."""

    def __init__(self, base, speed):
        if not (speed >= 0.0 and math.isfinite(speed)):
            raise ValueError(f"shifting per time needs a speed scale >= 0, got {speed!r}")
        self.base = base
        self.speed = float(speed)
        self.name = f"{base.name} per time"
        self.eps = base.eps

    def displacement(self, rbar, n_neighbours, cls, normal, h, travel=None, eps=None, dt=None):
        factor = max(dt * self.speed, travel) / (REFERENCE_TRAVEL * h)
        if not factor > 0.0:   # no speed scale and a fluid at rest: nothing to shift
            return np.zeros_like(rbar)
        return self.base.displacement(rbar, n_neighbours, cls, normal, h, eps=self.base.eps * factor)
