"""The pieces that keep still water still and make the fluid's step converge in time (docs/method-notes.md,
"Still water and the time step"): the consistent PPE rows, the wetted wall, the relaxed source, the shift per
unit of time."""
import numpy as np
import pytest

from sphfsi.core.case import load_case
from sphfsi.core.neighbours import neighbour_lists
from sphfsi.fluid_service.boundary import wetted
from sphfsi.fluid_service.scene import build_solver
from sphfsi.fluid_service.shifting import REFERENCE_TRAVEL, PerTime, StandardShifting

from support.paths import CASES

G = 9.81


def _tank(*overrides):
    case, _ = load_case(CASES / "hydrostatic_tank.toml", ["fluid.pressure_solver.method=direct", *overrides])
    return build_solver(case, "hydrostatic_tank.toml")


def test_the_still_tank_is_an_equilibrium_of_the_step():
    # water at rest on its lattice: the first step's accelerations are the PPE's residual, not a flow
    s = _tank()
    s.step(1e-3)
    assert np.abs(s.v / 1e-3).max() < 1e-5 * G
    assert np.abs(s.p - 1000.0 * G * (0.5 - s.x[:, 1])).max() < 1e-6 * 1000.0 * G * 0.5


def test_with_eq12s_rows_the_still_tank_moves():
    # Eq. 12's rows take the hydrostatic field next to the surface for a curved one: the surface rows rise
    s = _tank("fluid.laplacian=standard")
    for _ in range(3):
        s.step(1e-3)
    assert np.hypot(*s.v.T).max() > 1e-3


def test_with_the_dry_wall_in_the_shift_the_water_at_the_side_walls_is_pushed_away_from_them():
    dx = 0.02
    for dry_wall, moved in (("excluded", 1e-12), ("included", 1e-2)):
        s = _tank(f"fluid.dry_wall={dry_wall}")
        x0 = s.x.copy()
        for _ in range(3):
            s.step(1e-3)
        corner = np.argmin(np.hypot(x0[:, 0] - 0.01, x0[:, 1] - 0.49))
        shift = (s.x[corner, 0] - x0[corner, 0]) / dx
        assert (shift > moved) if dry_wall == "included" else (abs(shift) < moved), (dry_wall, shift)


def test_the_wall_is_wetted_continuously_with_the_height_of_the_water():
    dx = 0.02
    wall = np.array([[0.0, 0.0], [0.0, 0.02], [0.0, 0.04], [0.0, 0.01]])
    for height, expected in ((0.0, [1.0, 0.0, 0.0, 0.5]), (0.005, [1.0, 0.25, 0.0, 0.75]), (0.04, [1.0, 1.0, 1.0, 1.0])):
        water = np.array([[dx, height], [2 * dx, height - dx]])
        off, nb = neighbour_lists(wall, 0.06, water)
        got = wetted(wall, np.full(len(wall), dx * dx), water, off, nb, np.array([0.0, 1.0]))
        assert got == pytest.approx(expected), height


def test_the_leftover_divergence_is_held_back_for_the_relaxation_time():
    s = _tank("fluid.divergence_relaxation=2")
    U, h = s.model.speed_scale, s.model.h
    tau = 2 * h / U
    assert s._kept_leftover(0.25 * tau) == pytest.approx(0.75)
    assert s._kept_leftover(2 * tau) == 0.0
    assert _tank("fluid.divergence_relaxation=0")._kept_leftover(1e-6) == 0.0


def test_relaxing_the_walls_only_removes_the_fluids_leftover_within_the_step():
    # a disturbed tank leaves a divergence after its projection: held back with "all", none with "walls", where
    # the fixed walls' leftover flow is still held back alike
    held = {}
    for kind in ("all", "walls"):
        s = _tank(f'fluid.relaxed_leftover="{kind}"')
        s.v[:] = 0.01 * np.sin(7.0 * s.x[:, ::-1])
        s.step(1e-4)
        held[kind] = (np.abs(s._leftover).max(), max(np.abs(b.leftover).max() for b in s.boundaries))
    assert held["all"][0] > 0.0 and held["walls"][0] == 0.0
    assert held["walls"][1] > 0.0


def test_the_shift_per_time_is_the_per_step_one_at_the_reference_step_and_half_at_half_of_it():
    rng = np.random.default_rng(3)
    rbar = 0.001 * rng.standard_normal((20, 2))   # below the cap
    n = np.full(20, 12)
    h, U = 0.012, 2.0
    per_step = StandardShifting(0.1).displacement(rbar, n, None, None, h)
    per_time = PerTime(StandardShifting(0.1), U)
    dt = REFERENCE_TRAVEL * h / U
    assert np.allclose(per_time.displacement(rbar, n, None, None, h, travel=0.0, dt=dt), per_step)
    assert np.allclose(per_time.displacement(rbar, n, None, None, h, travel=0.0, dt=dt / 2), per_step / 2)
    # a flow faster than the scale: its own travel, as PerTravel
    assert np.allclose(per_time.displacement(rbar, n, None, None, h, travel=REFERENCE_TRAVEL * h, dt=dt / 4),
                       per_step)
    # without a speed scale, the shift follows the travel alone
    assert not PerTime(StandardShifting(0.1), 0.0).displacement(rbar, n, None, None, h, travel=0.0, dt=dt).any()
    with pytest.raises(ValueError, match="speed scale >= 0"):
        PerTime(StandardShifting(0.1), -1.0)


def test_the_front_is_the_waters_leading_edge_not_a_droplet_skating_ahead():
    from types import SimpleNamespace

    from sphfsi.fluid_service.participant import FluidProbes
    case, _ = load_case(CASES / "dam_break.toml", ["numerics.dx=0.01"])
    probes = FluidProbes(case)
    probe = case.probes["front"]
    dx = 0.01
    film = np.array([[0.005 + k * dx, 0.005] for k in range(20)])   # a film one particle thick
    droplet = np.array([[0.4, 0.005]])                                 # alone, ten spacings ahead
    solver = SimpleNamespace(x=np.concatenate([film, droplet]), cls=np.zeros(21, dtype=np.int8))
    assert probes._front(solver, probe) == pytest.approx(film[-1, 0] + 0.5 * dx)
    solver = SimpleNamespace(x=film, cls=np.zeros(20, dtype=np.int8))
    assert probes._front(solver, probe) == pytest.approx(film[-1, 0] + 0.5 * dx)
