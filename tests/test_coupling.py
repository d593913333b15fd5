"""Coupled fluid-structure scenes in-process: interface bookkeeping, the exchanged loads, and the schemes."""
import numpy as np
import pytest

from coupler.coupling import ExplicitStaggered, Implicit, make_scheme
from coupler.runner import build_participants
from sphcore.case import load_case
from sphcore.interface import interface_indices, solid_lattice, surface_particles

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GATE = ROOT / "cases" / "elastic_gate.toml"
COARSE = ["numerics.dx=0.0025"]


def test_interface_is_the_solid_within_kernel_reach_of_its_surface():
    case, _ = load_case(GATE, COARSE + ["solid.dx=0.0005", "solid.blocks.1.max=[0.105, 0.0845]"])
    X = solid_lattice(case)
    idx = interface_indices(case)
    reach = 2 * 1.2 * 0.0025
    surface = X[surface_particles(X, 0.0005)]
    d = np.sqrt(((X[:, None, :] - surface[None, :, :]) ** 2).sum(axis=2)).min(axis=1)
    assert np.array_equal(idx, np.nonzero(d <= reach + 1e-12)[0])
    # the gate is 10 particles thick and the reach 12 spacings: all of it; the same list on both sides
    assert len(idx) == len(X)


def _coupled(scheme, windows=5):
    case, _ = load_case(GATE, COARSE + [f'coupling.scheme="{scheme}"'])
    solid, fluid = build_participants(case, str(GATE))
    solid.initialise()
    fluid.initialise()
    s = make_scheme(case, [solid, fluid])
    totals = []
    t = 0.0
    for _ in range(windows):
        t += 0.001
        s.advance(t)
        loads = fluid.interface_loads()
        on_solid = solid.solver.f_ext[solid.interface]
        totals.append((loads.sum(axis=0), on_solid.sum(axis=0), solid.solver.f_ext.sum(axis=0)))
    return s, solid, fluid, totals


@pytest.mark.parametrize("scheme", ["explicit", "implicit"])
def test_solid_receives_exactly_the_interface_force_of_the_fluid(scheme):
    s, solid, fluid, totals = _coupled(scheme, windows=2 if scheme == "explicit" else 4)
    assert isinstance(s, ExplicitStaggered if scheme == "explicit" else Implicit)
    for loads, on_interface, on_solid in totals:
        # the total force on the solid is minus the total interface force on the fluid (the fluid's pressure
        # force on the structure particles), every window, to round-off
        assert np.allclose(on_interface, loads, rtol=1e-12, atol=1e-12)
        assert np.allclose(on_solid, loads, rtol=1e-12, atol=1e-12)
    # the first window sees the still water's hydrostatic push on the gate: rho g (H y - y^2/2) over the gate
    rho, g, H, y0, y1 = 1000.0, 9.81, 0.14, 0.001, 0.083
    hydro = rho * g * ((H * y1 - y1 ** 2 / 2) - (H * y0 - y0 ** 2 / 2))
    if scheme == "explicit":
        assert abs(totals[0][0][0] / hydro - 1.0) < 0.1, (totals[0][0], hydro)


def test_implicit_gate_moves_downstream_and_converges():
    s, solid, fluid, totals = _coupled("implicit", windows=6)
    tip = solid.probe_values()
    assert tip[0] > 0.0           # the free end swings to the right, away from the water
    assert s.last_residual <= 1e-4 and 1 < s.last_iterations < 30
    records = s.records()
    assert len(records) == 6 and all(r["converged"] == 1 for r in records)


def test_implicit_fluid_moves_the_structure_with_the_window_mean_velocity():
    """The fluid's structure particles end the window where the solid's interface is (to the coupling tolerance)
    and carry the window's mean velocity, not the solid's instantaneous end-of-window velocity."""
    case, _ = load_case(GATE, COARSE)
    solid, fluid = build_participants(case, str(GATE))
    solid.initialise()
    fluid.initialise()
    s = make_scheme(case, [solid, fluid])
    s.advance(0.002)
    x_n, _ = solid.interface_kinematics()
    t_n = s.t
    s.advance(0.003)
    structure = fluid._structure()
    x_1, v_1 = solid.interface_kinematics()
    dt = s.t - t_n
    assert np.allclose(structure.v, (structure.x - x_n) / dt, rtol=1e-12, atol=1e-12)
    assert np.linalg.norm(x_1 - x_n) > 0
    # the positions the fluid used are the last guess, the solid's answer to it within the tolerance
    mismatch = np.linalg.norm(structure.x - x_1) / np.linalg.norm(x_1 - s._x0)
    assert mismatch == pytest.approx(s.last_residual, rel=1e-9) and mismatch <= 1e-4
    # the end-of-window velocity of the solid is not what the fluid was given (the gate vibrates within a window)
    assert not np.allclose(structure.v, v_1, rtol=1e-6, atol=1e-9)


def test_structure_without_interface_is_bad_input():
    from sphcore.case import CaseError
    case, _ = load_case(GATE, COARSE + ["solid.blocks.0.min=[1.0, 0.001]", "solid.blocks.0.max=[1.005, 0.08]",
                                        "solid.blocks.1.min=[1.0, 0.08]", "solid.blocks.1.max=[1.005, 0.083]",
                                        "probes.tip.position=[1.0025, 0.001]"])
    solid, fluid = build_participants(case, "gate.toml")
    with pytest.raises(CaseError, match="gate.toml: solid.blocks: the structure lies outside the fluid domain"):
        fluid.initialise()
