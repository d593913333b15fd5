"""The Robin-Neumann interface (coupling.interface = "robin"): the structure's wall rows take in its inertia."""
import numpy as np
import pytest

from sphfsi.core.case import CaseError, load_case
from sphfsi.core.neighbours import neighbour_lists
from sphfsi.fluid_service.boundary import fluid_side_normals, pressure_forces, robin_entries, shepard_weights
from support.paths import GATE


def _wall_under_water(seed=5):
    rng = np.random.default_rng(seed)
    dx, h = 0.01, 0.012
    gx, gy = np.meshgrid(np.arange(10) * dx, np.arange(1, 6) * dx)
    fluid = np.column_stack([gx.ravel(), gy.ravel()]) + 0.1 * dx * rng.standard_normal((50, 2))
    wall = np.column_stack([np.arange(10) * dx, np.zeros(10)])
    offsets, nbrs = neighbour_lists(wall, 2.0 * h, fluid)
    omega = shepard_weights(wall, fluid, offsets, nbrs, h)
    return rng, dx, h, fluid, wall, offsets, nbrs, omega


def test_the_rows_robin_terms_are_the_pressure_force_over_the_structures_mass():
    """sum of the terms times the pressures = rho c_w (F_w . n_w) / m_w, F_w from pressure_forces itself."""
    rng, dx, h, fluid, wall, offsets, nbrs, omega = _wall_under_water()
    normal = fluid_side_normals(wall, fluid, omega, offsets, nbrs)
    vol_w, vol_f = np.full(10, dx * dx), np.full(50, dx * dx)
    mass = rng.uniform(0.05, 0.2, 10)
    rho = 1000.0
    diag, pairs = robin_entries(wall, vol_w, normal, mass, fluid, vol_f, omega, offsets, nbrs, h, rho)
    p_w, p_f = rng.uniform(0, 500, 10), rng.uniform(0, 500, 50)
    rows = np.repeat(np.arange(10), np.diff(offsets))
    terms = diag * p_w + np.bincount(rows, weights=pairs * p_f[nbrs], minlength=10)
    force_n = (pressure_forces(wall, p_w, vol_w, fluid, p_f, vol_f, offsets, nbrs, h) * normal).sum(axis=1)
    c = np.bincount(rows, weights=omega * ((wall[rows] - fluid[nbrs]) * normal[rows]).sum(axis=1), minlength=10)
    assert np.allclose(terms, rho * c * force_n / mass, rtol=1e-12, atol=0.0)
    # the structure gives way to its pressure: the terms add to the diagonal (the wall row's P_w coefficient 1)
    assert (diag > 0).all() and (pairs >= 0).all()


def test_a_heavier_structure_weighs_less_in_the_rows():
    _, dx, h, fluid, wall, offsets, nbrs, omega = _wall_under_water()
    normal = fluid_side_normals(wall, fluid, omega, offsets, nbrs)
    vols = np.full(10, dx * dx), np.full(50, dx * dx)
    light = robin_entries(wall, vols[0], normal, np.full(10, 0.1), fluid, vols[1], omega, offsets, nbrs, h, 1000.0)
    heavy = robin_entries(wall, vols[0], normal, np.full(10, 1.0), fluid, vols[1], omega, offsets, nbrs, h, 1000.0)
    assert np.allclose(heavy[0], light[0] / 10.0, rtol=1e-12) and np.allclose(heavy[1], light[1] / 10.0, rtol=1e-12)


def test_the_robin_interface_gives_the_fluid_the_structures_mass():
    case, _ = load_case(GATE, ['coupling.scheme="explicit"', 'coupling.interface="robin"'])
    from sphfsi.fluid_service.scene import build_structure
    b = build_structure(case, "case")
    assert np.array_equal(b.inertia, case.solid.material.density * b.vol)
    plain, _ = load_case(GATE, ['coupling.scheme="explicit"', 'coupling.interface="dirichlet"'])
    assert build_structure(plain, "case").inertia is None


def test_the_implicit_scheme_with_a_robin_interface_iterates_plainly():
    case, _ = load_case(GATE, ['coupling.scheme="implicit"', 'coupling.interface="robin"'])
    a = case.coupling_settings.acceleration
    assert (a.kind, a.omega) == ("constant", 1.0)
    for given in (['coupling.acceleration.kind="iqn_ils"'], ['coupling.acceleration.omega=0.5'],
                  ['coupling.acceleration.kind="constant"', 'coupling.acceleration.omega=0.7']):
        with pytest.raises(CaseError, match=r'coupling.*interface = "robin" iterates plainly.*kind = "constant" and '
                                            r'omega = 1.0'):
            load_case(GATE, ['coupling.scheme="implicit"', 'coupling.interface="robin"', *given])


def _gate_fluid(interface):
    """The coarse gate's fluid in the implicit scheme, its structure given end-of-step kinematics (displaced,
    moving and accelerating, so that every term of the wall rows counts)."""
    from sphfsi.fluid_service.scene import STRUCTURE, build_solver
    case, _ = load_case(GATE, ["numerics.dx=0.0025", 'coupling.scheme="implicit"', f'coupling.interface="{interface}"'])
    solver = build_solver(case, "case")
    b = next(b for b in solver.boundaries if b.name == STRUCTURE)
    height = (b.x[:, 1] - b.x[:, 1].min()) / np.ptp(b.x[:, 1])
    b.x = b.x + np.column_stack([0.002 * height ** 2, np.zeros(len(b))])
    b.v = np.column_stack([0.08 * height ** 2, -0.01 * height])
    b.a = np.column_stack([3.0 * height, np.zeros(len(b))])
    return solver, b


def _step(solver):
    solver.step(solver.time_step())
    return solver.p.copy()


def test_robin_rows_given_the_force_of_the_given_kinematics_answer_the_dirichlet_pressure():
    """The implicit Robin rows take in the change of the structure's force from the one its given kinematics
    answer: given the force the Dirichlet rows make of those kinematics, the change is none and the pressure is the
    Dirichlet one (the two interfaces share their fixed point; only the PPE's tolerance, 1e-7, lies between)."""
    dirichlet, b_d = _gate_fluid("dirichlet")
    assert b_d.inertia is None and b_d.velocity_at_step_end
    p_d = _step(dirichlet)
    robin, b_r = _gate_fluid("robin")
    assert b_r.inertia is not None and b_r.velocity_at_step_end
    b_r.force = b_d.force.copy()
    p_r = _step(robin)
    scale = np.abs(b_d.force).max()
    assert np.abs(b_r.force - b_d.force).max() < 1e-5 * scale   # measured 2.8e-8
    assert np.abs(p_r - p_d).max() < 1e-5 * np.abs(p_d).max()   # measured 3.5e-7
    # given another force (none), the rows answer another pressure: the structure gives way to the whole load
    robin, b_r = _gate_fluid("robin")
    b_r.force = np.zeros_like(b_d.force)
    _step(robin)
    assert np.abs(b_r.force - b_d.force).max() > 0.2 * scale   # measured 0.84
