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


def test_a_robin_interface_with_the_implicit_scheme_is_refused():
    with pytest.raises(CaseError, match=r'coupling.*interface = "robin" is a condition of the explicit scheme'):
        load_case(GATE, ['coupling.scheme="implicit"', 'coupling.interface="robin"'])
