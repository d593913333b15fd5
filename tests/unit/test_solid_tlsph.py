"""TL-SPH solid: patch test, rigid motion, momentum and energy balance, damping rate."""
import math

import numpy as np
import pytest

from sphfsi.core.geometry import lattice_block
from sphfsi.solid_service.solver import SolidModel, SolidParticles, SolidSolver

E, NU, RHO = 2.0e6, 0.3, 1000.0
LAM = E * NU / ((1 + NU) * (1 - 2 * NU))
MU = E / (2 * (1 + NU))


def block_solver(correction="second_order", nx=12, ny=6, dx=0.01, alpha=0.0, damping=0.0):
    X = lattice_block((0.0, 0.0), (nx * dx, ny * dx), dx)
    n = len(X)
    p = SolidParticles(X=X, x=X.copy(), v=np.zeros_like(X), vol=np.full(n, dx * dx), free=np.ones(n, bool),
                       block=np.zeros(n, int))
    model = SolidModel(density=RHO, lam=LAM, mu=MU, h=1.2 * dx, cfl=0.3, damping=damping, av_alpha=alpha,
                       av_beta=0.0, kernel_correction=correction)
    return SolidSolver(p, model)


def exact_cauchy(F):
    """Plane-strain Hooke on the Euler-Almansi strain of a homogeneous deformation F."""
    Finv = np.linalg.inv(F)
    Egl = 0.5 * (F.T @ F - np.eye(2))
    ea = Finv.T @ Egl @ Finv
    return LAM * np.trace(ea) * np.eye(2) + 2 * MU * ea


@pytest.mark.parametrize("correction", ["first_order", "second_order"])
def test_patch_uniform_stretch_gives_exact_uniform_stress(correction):
    s = block_solver(correction, nx=16, ny=12)
    F0 = np.array([[1.02, 0.01], [-0.005, 0.99]])
    s.p.x[:] = s.p.X @ F0.T + [0.3, -0.1]
    s._refresh_acceleration()
    expected = exact_cauchy(F0)
    scale = np.abs(expected).max()
    # every particle, boundary and corner ones included, sees the exact homogeneous stress
    assert np.abs(s.F - F0).max() < 1e-12
    assert np.abs(s.sigma - expected).max() < 1e-9 * scale
    # a homogeneous stress is divergence-free: particles whose neighbours all have full, symmetric kernel
    # supports (two kernel radii from the free edges) feel no force
    interior = ((s.p.X > 0.048) & (s.p.X < [0.112, 0.072])).all(axis=1)
    assert interior.sum() > 10
    assert np.abs(s.acc[interior]).max() < 1e-8 * scale / (RHO * 0.01)


def test_rigid_rotation_gives_zero_stress():
    s = block_solver()
    th = 0.7
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    s.p.x[:] = s.p.X @ R.T + [1.0, 2.0]
    s._refresh_acceleration()
    assert np.abs(s.sigma).max() < 1e-9 * MU
    assert np.allclose(np.linalg.det(s.F), 1.0, atol=1e-12)


def test_linear_momentum_conserved_by_stress_and_viscosity():
    s = block_solver(alpha=1.0)
    rng = np.random.default_rng(1)
    s.p.v[:] = 0.05 * rng.standard_normal(s.p.v.shape)
    s._refresh_acceleration()
    p0 = (s.mass[:, None] * s.p.v).sum(axis=0)
    s.advance_to(200 * s.model.stable_dt)
    p1 = (s.mass[:, None] * s.p.v).sum(axis=0)
    scale = (s.mass[:, None] * np.abs(s.p.v)).sum()
    assert np.abs(p1 - p0).max() < 1e-12 * scale


def test_external_force_changes_momentum_by_its_impulse():
    s = block_solver()
    idx = np.arange(0, s.p.n, 7)
    f = np.tile([2.0, -1.0], (len(idx), 1))
    s.set_external_force(idx, f)
    t = 100 * s.model.stable_dt
    s.advance_to(t)
    momentum = (s.mass[:, None] * s.p.v).sum(axis=0)
    assert np.allclose(momentum, f.sum(axis=0) * t, rtol=1e-10)


def test_save_restore_reproduces_the_same_trajectory():
    s = block_solver(alpha=1.0)
    s.p.v[:, 1] = 0.1 * np.sin(s.p.X[:, 0] * 30)
    s._refresh_acceleration()
    s.advance_to(30 * s.model.stable_dt)
    state = s.get_state()
    s.advance_to(s.t + 50 * s.model.stable_dt)
    x1 = s.p.x.copy()
    s.set_state(state)
    s.advance_to(s.t + 50 * s.model.stable_dt)
    assert np.array_equal(s.p.x, x1)


def test_kernel_threads_follow_the_solid_size():
    import numba
    from sphfsi.core.threads import threads_for
    assert threads_for(410, 300) == 1 and threads_for(0, 300) == 1
    assert threads_for(10 ** 6, 300) == numba.get_num_threads()


def test_kernel_threads_set_the_count_and_restore_the_callers():
    import numba
    from sphfsi.core.threads import kernel_threads
    before = numba.get_num_threads()
    with kernel_threads(1):
        assert numba.get_num_threads() == 1
    assert numba.get_num_threads() == before


def test_kernel_threads_restore_the_callers_count_after_an_exception():
    import numba
    from sphfsi.core.threads import kernel_threads
    before = numba.get_num_threads()
    with pytest.raises(RuntimeError):
        with kernel_threads(1):
            raise RuntimeError("a failing kernel")
    assert numba.get_num_threads() == before


def test_an_instability_above_the_safe_courant_number_names_it_and_the_remedy():
    import dataclasses

    from sphfsi.solid_service.solver import SolidSolver
    solver = block_solver()
    solver.model = dataclasses.replace(solver.model, cfl=0.5)   # beyond what the schema allows
    with pytest.raises(Exception, match=r"solid.cfl = 0.5 times the stable one, above 0.35.*lower solid.cfl"):
        solver._raise(1, 0)
    assert SolidSolver.SAFE_CFL == 0.35


def test_stress_work_is_the_same_to_the_bit_on_one_and_two_threads():
    # the work is a sum over the particles; a reduction across threads would round with the loop's split among
    # them (which TBB's work stealing varies), and the checkpoints of one run would differ between transports
    import numba
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs two numba threads")
    before = numba.get_num_threads()   # an earlier run in this process may have left it at one
    numba.set_num_threads(2)
    try:
        works = _stress_work_on(1, 2, 2, 2)
    finally:
        numba.set_num_threads(before)
    assert works[0] != 0.0
    assert works[1:] == [works[0]] * 3, works


def _stress_work_on(*thread_counts):
    from sphfsi.core.threads import kernel_threads
    from sphfsi.solid_service.tlsph import deformation_and_stress
    s = block_solver(nx=80, ny=40, dx=0.0025)
    rng = np.random.default_rng(7)
    m = s.model
    x_new = s.p.X + 1e-4 * rng.standard_normal(s.p.X.shape) + 0.01 * np.sin(40 * s.p.X[:, :1]) * [0.0, 1.0]
    works = []
    for threads in thread_counts:
        F, sigma, P, C = s.F.copy(), s.sigma.copy(), s.P.copy(), s.C.copy()
        with kernel_threads(threads):
            bad, work = deformation_and_stress(x_new, s.p.vol, s.offsets, s.nbrs, s.G, m.lam, m.mu, F, sigma, P, C)
        assert bad == -1
        works.append(work)
    return works
