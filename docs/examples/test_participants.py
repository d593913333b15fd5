"""An example of integration tests written with sphfsi.testing: copy it next to your own case files and run
`python -m pytest test_participants.py`. The fixtures (sphfsi_service, sphfsi_run) come with sphfsi (a pytest
plugin); the plain functions work under any test runner. The project's own suite runs this file as it is
(tests/integration/test_testing_kit.py), so it stays true.

Each test gives one participant known input and checks what comes back against physics:
- the fluid alone, the gate held still (a scripted structure): the water's force on it is hydrostatic;
- the solid alone, under a given load (a scripted fluid): it bends with the load, and a restored state repeats
  the same numbers to the last bit;
- a whole run against a reference curve: the tank's floor pressure is rho g H.
"""
from pathlib import Path

import numpy as np

from sphfsi.testing import (GivenLoads, PrescribedMotion, assert_probes_close, drive_fluid, drive_solid,
                            interface_positions)

CASES = Path(__file__).resolve().parents[2] / "cases"   # your own case files in your copy
GATE = CASES / "elastic_gate.toml"
COARSE = {"numerics.dx": 0.0025}                         # the gate's fluid at 2.5 mm: seconds, not minutes
RHO, G = 1000.0, 9.81


def test_the_gate_held_still_feels_the_hydrostatic_force(sphfsi_service):
    # a prescribed structure needs the fluid's Dirichlet interface: the gate's own Robin interface lets the
    # structure give way within each fluid step, as a free structure would
    fluid = sphfsi_service("fluid", GATE, {**COARSE, "coupling.interface": "dirichlet"})
    held = PrescribedMotion.rigid(interface_positions(GATE, COARSE))   # the structure at rest, where it starts
    trace = drive_fluid(fluid, held, until=0.02)                         # windows of the fluid's own step
    force_x = trace.loads[-1, :, 0].sum()                                # N per metre of depth
    # water 0.14 m deep against the gate's face from y = 0.001 to 0.08 m: rho g int (H - y) dy
    hydrostatic = RHO * G * (0.14 * (0.08 - 0.001) - (0.08 ** 2 - 0.001 ** 2) / 2)
    assert abs(force_x - hydrostatic) <= 0.05 * hydrostatic, (force_x, hydrostatic)


def test_the_gate_under_a_given_load_bends_with_it_and_repeats_itself(sphfsi_service):
    solid = sphfsi_service("solid", GATE)
    n = solid.interface_size()
    push = GivenLoads(np.tile([50.0 / n, 0.0], (n, 1)))   # 50 N per metre of depth in +x, spread evenly
    solid.save()
    first = drive_solid(solid, push, until=0.005, window=2.5e-4)
    assert first.probes["tip_x"][-1] > 1e-4                        # the free end moves with the load
    assert np.all(np.diff(first.probes["tip_x"]) > 0)
    solid.restore()                                                # back to t = 0
    again = drive_solid(solid, push, until=0.005, window=2.5e-4)
    np.testing.assert_array_equal(again.positions, first.positions)


def test_the_tank_floor_pressure_is_rho_g_h(sphfsi_run, tmp_path):
    run = sphfsi_run(CASES / "hydrostatic_tank.toml", {"case.end_time": 0.5, "case.fidelity": "draft"},
                     plots=False)
    reference = tmp_path / "rho_g_h.csv"   # a reference curve as two columns: t [s], value
    reference.write_text("t,p\n0.1,%r\n0.5,%r\n" % (RHO * G * 0.5, RHO * G * 0.5))
    assert_probes_close(run, "floor_p", reference, tolerance=0.01, relative=True, t_range=(0.1, 0.5))
