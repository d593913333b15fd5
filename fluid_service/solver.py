"""ISPH fluid solver: one projection step (METHOD Eq. 15-19) over a fluid set and a fixed-wall set, with the
shifting variants of METHOD section 3.

WORK IN PROGRESS, not validated and not reachable from case files (the case loader rejects a [fluid] section).
State of the hydrostatic tank (1 m x 0.5 m water, dx = 0.02, 3 wall layers), measured:
- wall_condition "extrapolation" (below) with the wall velocity in the divergence counts the wall's velocity
  jump twice: the first step from rest gives 1.48 rho g (H - y); without the g term in the wall rows 0.50 (the
  discrete divergence gives only half of the jump to the fluid rows; the other half falls on the wall rows).
- wall_condition "laplacian" (Shao & Lo: wall rows are PPE rows with the wall's own divergence) gives 0.94 after
  one step and 1.015 at the bottom after 20 steps, but the top two rows oscillate (row 1 at P = 0 falls at
  0.065 m/s after 0.04 s) and without shifting the run diverges (t ~ 0.9 s). With the free-surface shifting
  (eps 0.2) it stays bounded to 2 s with the bottom pressure at 1.014 ... 0.980 rho g H, but the largest speed
  reaches 0.15-0.21 sqrt(gH) (target 0.01); "extrapolation" with shifting: bottom 1.08-1.14, speed 0.21.
- "extrapolation" with the wall taking the fluid's Shepard-averaged u* in the divergence (no double count, as
  now coded) and free-surface shifting: bottom 0.975 rho g H at 1 s, median speed 0.0037 sqrt(gH), but the
  particles where the free surface meets the side walls reach 0.17 sqrt(gH): the wall particles above the
  waterline extrapolate a negative (suction) pressure. Clipping the hydrostatic increment to positive values
  made it worse (side walls then push the fluid away: 0.8 sqrt(gH)).
- The corrected symmetric pressure gradient (L_a applied, `corrected_pressure_gradient`) gives the surface row
  the full hydrostatic gradient (uncorrected it sees half of it and falls at g/2 in the first step).
  Also tried and rejected: an active set setting dry wall rows (P_w < 0) to P_w = 0 (fluid leaks through the
  side walls within 1 s); weighting each wall row by the Shepard mean of its fluid neighbours' alpha (median
  speed 0.005, largest 0.12 sqrt(gH) at 1 s with shifting; without shifting the PPE fails at 0.3 s).
- Diagnosis of the corner speeds: in the tank at rest the top-row fluid particle next to a side wall has
  div r = 1.486 over fluid and wall neighbours (the wall above the waterline fills its kernel), so alpha = 0.39
  instead of 0: it keeps a pressure while its row neighbours are at P = 0, and the wall particles above it feed
  pressure into it. Free-surface detection next to walls must not count the dry wall. Tried: counting only wall
  particles that some fluid neighbour reaches (at or above them against gravity) in div r and grad psi, with or
  without P = 0 rows for the dry wall: the corner particles then have alpha = 0 and, since the extrapolation
  mode hides the wall's velocity jump from the divergence, nothing stops them: they leak through the side walls
  within 1 s. The wall condition needs the wall's own normal velocity in the divergence (tangential part from
  the fluid) to keep no-penetration while not double counting. The same dry-wall treatment (wet-only div r,
  P = 0 on dry wall rows) in the "laplacian" mode leaks as well (fluid falls out through the top corners).
  Keeping the dry wall's Laplacian rows but without their divergence source (`dry_wall`: the dry wall's
  pressure is then the harmonic continuation of its neighbours', never a suction) does not leak: at 1 s median
  speed 0.009, 99th percentile 0.07, largest 0.15-0.19 sqrt(gH), with or without `dry_wall_detection`.
- Found: the corner speeds come from the symmetric pressure gradient (Eq. 8). Where the kernel is truncated (the
  surface row at the wall) its P_a sum_b V_b gradW_ab term does not vanish and pushes the particle away from the
  wall. The corrected difference form sum_b V_b (P_b - P_a) L_a gradW_ab (`pressure_gradient = "difference"`,
  now the default; exact for linear pressure fields, pairwise momentum conservation given up) with the
  "extrapolation" walls and free-surface shifting gives over 2 s: largest speed 0.009-0.013 sqrt(gH) (median
  0.0005), bottom pressure 0.982 -> 1.017 rho g (H - y) with H the initial depth, while the surface row rises
  by about 0.9 dx (volume drift to look at). With the "laplacian" walls it does not help (0.2 sqrt(gH)).
  The surface row is 0.32 dx above its start at 1 s. With `shifting = "standard"` the same run stops: the PPE
  finds a group of 15 rows with no free-surface (Dirichlet) row, i.e. particles pushed off the surface formed a
  cluster whose pressure level is undetermined. Traced: it is one fluid particle that has entered the right wall
  (x = 1.0129 with the wall face at 1.0) plus the 14 wall particles whose extrapolation rows see only it;
  without shifting the same happens (33 rows). So the "extrapolation" mode has no no-penetration mechanism
  (it hides the wall's velocity jump from the divergence); it needs the wall's normal velocity in the
  divergence (see below), and the shift must not carry particles towards a wall.
  Taking near-surface particles within 2h of a free-surface particle instead of METHOD's h lowers the rise at
  1 s from 0.0064 m to 0.0040 m (99th-percentile speed 0.0088 -> 0.0057 sqrt(gH)): the rows between h and 2h
  below the surface have truncated supports and their full shift pushes them up. Without shifting the run stops
  at a detached PPE cluster (33 rows) before 1 s.
Next: the surface rise (volume drift), then the hydrostatic targets (bottom pressure within 1 %, speeds below
0.01 sqrt(gH), no splash), a [fluid] case schema, then the dam break.

Wall pressure condition "extrapolation". Wall particles carry PPE rows of their own: the pressure of a wall particle is the
kernel-weighted average of its fluid neighbours' pressures plus the hydrostatic-type increment that the
momentum equation requires along the wall normal (after Adami et al. 2012),
    P_w - sum_f w_wf P_f = rho sum_f w_wf (g - a_w) . (r_w - r_f),   w_wf = W_wf / sum_f W_wf,
solved together with the fluid rows. This is the discrete Neumann condition dP/dn = rho (g - a_w) . n, which a
fluid at rest against a wall satisfies exactly, and it lets the wall push back by just the pressure the fluid
next to it has, so fluid particles cannot penetrate. Wall particles with no fluid neighbour get P = 0 (no fluid
particle sees them).
"""
import math
from dataclasses import dataclass

import numba as nb
import numpy as np
import scipy.sparse as sp

from sphcore.kernel import SUPPORT, w
from sphcore.neighbours import neighbour_lists

from . import operators as op
from .free_surface import ppe_weights
from .ppe import PressureSolver, build_matrix


@dataclass
class FluidModel:
    density: float
    viscosity: float          # kinematic nu [m^2/s]
    gravity: tuple
    h: float
    cfl: float = 0.25
    dt_max: float = 1e-3
    ppe_method: str = "amg"
    ppe_rtol: float = 1e-8
    wall_condition: str = "extrapolation"   # "extrapolation" (Adami-type rows) or "laplacian" (Shao & Lo)
    shifting: str = "free_surface"      # "none", "standard", "free_surface"
    shifting_eps: float = 0.2
    corrected_pressure_gradient: bool = True
    pressure_gradient: str = "difference"  # "difference" (Eq. 7 form, corrected) or "symmetric" (Eq. 8)
    dry_wall: bool = False             # "laplacian" mode: no divergence source on the dry wall (see docstring)
    dry_wall_detection: bool = False   # count only the wet wall in div r


@nb.njit(cache=True, parallel=True)
def _shepard_weights(pos_a, pos_b, offsets, nbrs, h):
    """Per-pair weights W_ab / sum_b W_ab (zero for a particle without neighbours)."""
    n = offsets.shape[0] - 1
    out = np.zeros(nbrs.shape[0])
    for a in nb.prange(n):
        total = 0.0
        for k in range(offsets[a], offsets[a + 1]):
            b = nbrs[k]
            dx = pos_a[a, 0] - pos_b[b, 0]
            dy = pos_a[a, 1] - pos_b[b, 1]
            out[k] = w(math.sqrt(dx * dx + dy * dy), h)
            total += out[k]
        if total > 0.0:
            for k in range(offsets[a], offsets[a + 1]):
                out[k] /= total
    return out


class FluidSolver:
    def __init__(self, x, v, vol, wall_x, model: FluidModel):
        self.x = np.ascontiguousarray(x, dtype=np.float64)
        self.v = np.ascontiguousarray(v, dtype=np.float64)
        self.vol = np.ascontiguousarray(vol, dtype=np.float64)
        self.p = np.zeros(len(x))
        self.wall_x = np.ascontiguousarray(wall_x, dtype=np.float64)
        self.wall_v = np.zeros_like(self.wall_x)
        self.wall_vol = np.full(len(wall_x), float(vol.mean()))
        self.wall_p = np.zeros(len(wall_x))
        self.model = model
        self.ppe = PressureSolver(method=model.ppe_method, rtol=model.ppe_rtol)
        self.t = 0.0
        self.steps = 0
        self.last = {}

    def _shift(self, x, v, p, p_w, radius):
        from .free_surface import classify, surface_normals
        from .shifting import free_surface_shift, standard_shift, taylor_correct
        h = self.model.h
        ff = neighbour_lists(x, radius)
        fw = neighbour_lists(x, radius, self.wall_x)
        rbar = np.zeros_like(x)
        op.mean_relative_position(x, x, self.vol, *ff, h, rbar)
        op.mean_relative_position(x, self.wall_x, self.wall_vol, *fw, h, rbar)
        nn = np.diff(ff[0]) + np.diff(fw[0])
        dr = standard_shift(rbar, nn, h, self.model.shifting_eps)
        if self.model.shifting == "free_surface":
            div_r = np.zeros(len(x))
            op.position_divergence(x, x, self.vol, *ff, h, div_r)
            op.position_divergence(x, self.wall_x, self.wall_vol, *fw, h, div_r)
            gpsi = np.zeros_like(x)
            op.kernel_gradient_sum(x, x, self.vol, *ff, h, gpsi)
            op.kernel_gradient_sum(x, self.wall_x, self.wall_vol, *fw, h, gpsi)
            cls, normal = classify(div_r, nn, x, surface_normals(gpsi), h)
            dr = free_surface_shift(dr, cls, normal)
        M = np.zeros((len(x), 2, 2))
        op.moment_matrix(x, x, self.vol, *ff, h, M)
        op.moment_matrix(x, self.wall_x, self.wall_vol, *fw, h, M)
        L, _ = op.invert_moments(M)
        gp = np.zeros_like(x)
        op.scalar_gradient(x, p, L, x, p, self.vol, *ff, h, gp)
        op.scalar_gradient(x, p, L, self.wall_x, p_w, self.wall_vol, *fw, h, gp)
        gu = np.zeros((len(x), 2, 2))
        op.velocity_gradient(x, v, L, x, v, self.vol, *ff, h, gu)
        op.velocity_gradient(x, v, L, self.wall_x, self.wall_v, self.wall_vol, *fw, h, gu)
        p2, v2 = taylor_correct(dr, gp, gu, p, v)
        return x + dr, v2, p2

    def _wet(self, x, radius):
        """1 for wall particles the fluid reaches (some fluid neighbour at or above them, against gravity), 0 for
        the dry wall above the waterline."""
        g = np.asarray(self.model.gravity, dtype=np.float64)
        if not g.any():
            return np.ones(len(self.wall_x))
        up = -g / np.linalg.norm(g)
        offsets, nbrs = neighbour_lists(self.wall_x, radius, x)
        height = (x[nbrs] - np.repeat(self.wall_x, np.diff(offsets), axis=0)) @ up
        first = np.repeat(np.arange(len(self.wall_x)), np.diff(offsets))
        reach = np.full(len(self.wall_x), -np.inf)
        np.maximum.at(reach, first, height)
        return (reach >= -1e-9 * self.model.h).astype(np.float64)

    def time_step(self) -> float:
        m = self.model
        vmax = float(np.sqrt((self.v ** 2).sum(axis=1)).max()) if len(self.v) else 0.0
        g = math.hypot(*m.gravity)
        dt = m.dt_max
        if vmax > 0:
            dt = min(dt, m.cfl * m.h / vmax)
        if m.viscosity > 0:
            dt = min(dt, 0.125 * m.h * m.h / m.viscosity)
        if g > 0:
            dt = min(dt, 0.25 * math.sqrt(m.h / g))
        return dt

    def step(self, dt: float) -> dict:
        m = self.model
        h, rho = m.h, m.density
        radius = SUPPORT * h
        xs = self.x + dt * self.v                                                  # Eq. 15
        ff = neighbour_lists(xs, radius)
        fw = neighbour_lists(xs, radius, self.wall_x)
        # kernel-gradient correction over fluid and wall neighbours (Eq. 13-14)
        M = np.zeros((len(xs), 2, 2))
        op.moment_matrix(xs, xs, self.vol, *ff, h, M)
        op.moment_matrix(xs, self.wall_x, self.wall_vol, *fw, h, M)
        L, _ = op.invert_moments(M)
        # intermediate velocity, Eq. 16
        acc = np.zeros_like(self.v)
        nu = np.full(len(xs), m.viscosity)
        rho_f = np.full(len(xs), rho)
        if m.viscosity > 0:
            op.viscous_morris(xs, self.v, rho_f, nu, xs, self.v, rho_f, nu, self.vol, *ff, h, acc)
            op.viscous_morris(xs, self.v, rho_f, nu, self.wall_x, self.wall_v, np.full(len(self.wall_x), rho),
                              np.full(len(self.wall_x), m.viscosity), self.wall_vol, *fw, h, acc)
        u_star = self.v + dt * (acc + np.asarray(m.gravity))
        # free surface: div r over all neighbours, PPE weights (Eq. 20-21)
        div_r = np.zeros(len(xs))
        op.position_divergence(xs, xs, self.vol, *ff, h, div_r)
        wet = self._wet(xs, radius) if m.dry_wall else np.ones(len(self.wall_x))
        op.position_divergence(xs, self.wall_x, self.wall_vol * (wet if m.dry_wall_detection else 1.0), *fw, h, div_r)
        alpha = ppe_weights(div_r)
        div_u = np.zeros(len(xs))
        op.divergence(xs, u_star, L, xs, u_star, self.vol, *ff, h, div_u)
        nf, nw = len(xs), len(self.wall_x)
        wf = neighbour_lists(self.wall_x, radius, xs)
        w_first = np.repeat(np.arange(nw), np.diff(wf[0]))
        wall_u = self.wall_v
        if m.wall_condition == "extrapolation":
            # the wall rows carry the normal-momentum condition; the fluid rows must not see the wall's velocity
            # jump a second time, so the wall takes the fluid's (Shepard-averaged) intermediate velocity here
            omega = _shepard_weights(self.wall_x, xs, *wf, h)
            wall_u = np.zeros((nw, 2))
            np.add.at(wall_u, w_first, omega[:, None] * u_star[wf[1]])
        op.divergence(xs, u_star, L, self.wall_x, wall_u, self.wall_vol, *fw, h, div_u)
        # PPE (Eq. 17): fluid rows from the Laplacian, wall rows from the wall condition
        if m.wall_condition == "laplacian":
            ww = neighbour_lists(self.wall_x, radius)
            A = build_matrix([(0, 0, *ff), (0, 1, *fw), (1, 0, *wf), (1, 1, *ww)], [xs, self.wall_x],
                             [self.vol, self.wall_vol], h, alpha=np.concatenate([alpha, np.ones(nw)]))
            div_w = np.zeros(nw)
            op.divergence(self.wall_x, self.wall_v, np.broadcast_to(np.eye(2), (nw, 2, 2)).copy(), xs, u_star,
                          self.vol, *wf, h, div_w)
            b = np.concatenate([-alpha * rho * div_u / dt, -wet * rho * div_w / dt])
        else:
            A_f = build_matrix([(0, 0, *ff), (0, 1, *fw)], [xs, self.wall_x], [self.vol, self.wall_vol], h,
                               alpha=np.concatenate([alpha, np.ones(nw)]))[:nf]
            # P_w - sum_f omega_wf P_f = rho sum_f omega_wf g . (r_w - r_f), scaled like the fluid rows for the
            # preconditioner
            scale = float(A_f.diagonal().mean())
            rise = (self.wall_x[w_first] - xs[wf[1]]) @ np.asarray(m.gravity, dtype=np.float64)
            b_w = rho * np.bincount(w_first, weights=omega * rise, minlength=nw)
            W = sp.coo_matrix((-scale * omega, (w_first, wf[1])), shape=(nw, nf + nw)).tocsr() + \
                sp.csr_matrix((np.full(nw, scale), (np.arange(nw), nf + np.arange(nw))), shape=(nw, nf + nw))
            A = sp.vstack([A_f, W]).tocsr()
            b = np.concatenate([-alpha * rho * div_u / dt, scale * b_w])
        P, info = self.ppe.solve(A, b, np.concatenate([self.p, self.wall_p]))
        p_f, p_w = P[:nf], P[nf:]
        # projection, Eq. 18
        grad_p = np.zeros_like(self.v)
        if m.pressure_gradient == "difference":
            op.scalar_gradient(xs, p_f, L, xs, p_f, self.vol, *ff, h, grad_p)
            op.scalar_gradient(xs, p_f, L, self.wall_x, p_w, self.wall_vol, *fw, h, grad_p)
        else:
            op.pressure_gradient(xs, p_f, xs, p_f, self.vol, *ff, h, grad_p)
            op.pressure_gradient(xs, p_f, self.wall_x, p_w, self.wall_vol, *fw, h, grad_p)
            if m.corrected_pressure_gradient:
                grad_p = np.einsum("nij,nj->ni", L, grad_p)
        v_new = u_star - dt * grad_p / rho
        x_new = self.x + 0.5 * dt * (self.v + v_new)                               # Eq. 19
        if m.shifting != "none":
            x_new, v_new, p_f = self._shift(x_new, v_new, p_f, p_w, radius)
        self.x = x_new
        self.v = v_new
        self.p, self.wall_p = p_f, p_w
        self.t += dt
        self.steps += 1
        self.last = {"ppe_iterations": info["iterations"], "ppe_residual": info["residual"], "dt": dt,
                     "surface_rows": int((alpha < 1).sum())}
        return self.last
