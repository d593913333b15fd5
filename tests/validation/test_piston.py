"""A piston starting impulsively against still water (zero gravity, in-process fluid solver): the force on the
moving wall balances the fluid's momentum, and the momentum matches the potential-flow pressure impulse. Each
pressure-gradient form is run once (module fixture) and looked at by every test."""
import math

import numpy as np
import pytest

from sphfsi.core.geometry import lattice_block
from sphfsi.fluid_service.boundary import block_normals
from sphfsi.fluid_service.boundary_sets import MovingWall
from sphfsi.fluid_service.ppe import PressureSolver
from sphfsi.fluid_service.shifting import FreeSurfaceShifting
from sphfsi.fluid_service.solver import FluidModel, FluidSolver


def _piston_run(pressure_gradient, steps=10):
    """Zero gravity; a water block 0.2 m x 0.1 m, free on three sides, pushed from the left by a moving wall
    that starts impulsively at U = 0.1 m/s."""
    dx, U = 0.005, 0.1
    x = lattice_block((0.0, 0.0), (0.2, 0.1), dx)
    px = lattice_block((-3 * dx, 0.0), (0.0, 0.1), dx)
    piston = MovingWall("piston", px, np.tile([U, 0.0], (len(px), 1)), np.full(len(px), dx * dx),
                        block_normals(px, (-3 * dx, 0.0), (0.0, 0.1)))
    model = FluidModel(1000.0, 1e-6, (0.0, 0.0), 1.2 * dx, pressure_gradient=pressure_gradient,
                       surface_pressure="half_spacing")
    s = FluidSolver(x, np.zeros_like(x), np.full(len(x), dx * dx), [piston], model, PressureSolver("amg"),
                    shifting=FreeSurfaceShifting(0.2))
    impulse = np.zeros(2)
    for _ in range(steps):
        dt = s.time_step()
        piston.x = piston.x + dt * piston.v
        s.step(dt)
        impulse -= piston.force.sum(axis=0) * dt     # the force on the fluid is minus the force on the wall
    return 1000.0 * dx * dx * s.v.sum(axis=0), impulse


@pytest.fixture(scope="module", params=[("difference", 0.03), ("symmetric", 0.005)],
                ids=["difference", "symmetric"])
def piston(request):
    """(tolerance of the momentum balance, fluid momentum, impulse of the wall's force on the fluid)."""
    pressure_gradient, tol = request.param
    return (tol, *_piston_run(pressure_gradient))


def test_moving_wall_force_is_what_changed_the_fluids_momentum(piston):
    # the force returned on the wall particles is what changed the fluid's momentum
    tol, momentum, impulse = piston
    assert abs(momentum[0] / impulse[0] - 1.0) < tol, (momentum, impulse)


def test_piston_pushes_no_momentum_across_its_motion(piston):
    _, momentum, impulse = piston
    assert abs(momentum[1]) < 1e-6 and abs(impulse[1]) < 1e-6


def test_fluid_momentum_matches_the_potential_flow_pressure_impulse(piston):
    # potential flow: impulsive start of a plate against a block a x b free elsewhere gives the pressure
    # impulse I = rho U b^2 sum_{n odd} 8 tanh(n pi a / b) / (n pi)^3 per metre
    _, momentum, _ = piston
    a, b, U = 0.2, 0.1, 0.1
    analytic = 1000.0 * U * b * b * sum(8.0 * math.tanh(n * math.pi * a / b) / (n * math.pi) ** 3
                                        for n in range(1, 400, 2))
    assert abs(momentum[0] / analytic - 1.0) < 0.03, (momentum[0], analytic)
