"""sphfsi.testing (app/testing.py, app/testing_plugin.py): the example test file in docs runs as a user would
run it, with the plugin from its entry point; services always shut down; scripted partners; probe comparison."""
import os
import subprocess
import sys

import numpy as np
import pytest

import sphfsi
from sphfsi.testing import (GivenLoads, PrescribedMotion, Trace, assert_probes_close, compare_probes, drive_solid,
                            solid_service)
from support.paths import DAM, PLATE, ROOT

EXAMPLE = ROOT / "docs" / "examples" / "test_participants.py"


def test_the_example_test_file_passes_as_a_user_runs_it(tmp_path):
    # its own pytest, outside this suite's conftest: the fixtures come from the installed plugin
    done = subprocess.run([sys.executable, "-m", "pytest", str(EXAMPLE), "-q", "-p", "no:cacheprovider",
                           "--rootdir", str(tmp_path), "-c", os.devnull], capture_output=True, text=True,
                          cwd=tmp_path, timeout=900)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert "3 passed" in done.stdout


def test_a_service_is_shut_down_when_the_test_block_fails():
    with pytest.raises(RuntimeError, match="the user's test failed"):
        with solid_service(PLATE, {"numerics.dx": 0.005}) as solid:
            pid = solid.pid
            assert solid.interface_size() == 0 and solid.info["kind"] == "solid"
            raise RuntimeError("the user's test failed")
    with pytest.raises(ProcessLookupError):   # the process is gone (reaped), not left running
        os.kill(pid, 0)


def test_a_client_offers_its_sides_operations_only():
    with solid_service(PLATE, {"numerics.dx": 0.005}) as solid:
        assert "set_interface_loads" in solid.operations and "interface_loads" not in solid.operations
        with pytest.raises(AttributeError, match="a solid service has no operation 'time_step'"):
            solid.time_step()


def test_a_client_started_uninitialised_gets_the_services_refusal_then_initialises():
    from sphfsi.testing import ServiceError
    with solid_service(PLATE, {"numerics.dx": 0.005}, initialise=False) as solid:
        assert solid.info is None
        with pytest.raises(ServiceError, match="the solid participant is not initialised") as refused:
            solid.advance(1e-4)
        assert refused.value.code == "not_initialised"
        assert solid.initialise()["kind"] == "solid" and solid.info["kind"] == "solid"
        solid.advance(1e-4)
        assert solid.probe_values()[1] != 0.0


def test_a_service_for_a_participant_the_case_lacks_is_refused_before_starting():
    with pytest.raises(sphfsi.CaseError, match="the case has no \\[solid\\] section"):
        with solid_service(DAM):
            pass
    with pytest.raises(sphfsi.CaseError, match="service kind 'gas'"):
        with sphfsi.testing.service("gas", DAM):
            pass


def test_given_loads_and_prescribed_motion_check_their_shapes():
    with pytest.raises(ValueError, match=r"expected 3 finite \(x, y\) pairs"):
        GivenLoads(np.zeros((2, 2))).at(0.0, 3)
    with pytest.raises(ValueError, match="finite"):
        GivenLoads(lambda t: [np.nan, 0.0]).at(0.0, 3)
    x0 = np.zeros((4, 2))
    x, v = PrescribedMotion(x0, lambda t: np.tile([t * t, 0.0], (4, 1))).at(0.5)   # velocity by difference
    np.testing.assert_allclose(x[:, 0], 0.25)
    np.testing.assert_allclose(v[:, 0], 1.0, rtol=1e-6)
    x, v = PrescribedMotion.rigid(x0, velocity=(0.0, -2.0)).at(0.25)
    np.testing.assert_allclose(x[:, 1], -0.5)
    np.testing.assert_allclose(v[:, 1], -2.0)


def test_drive_solid_of_a_participant_in_process_matches_the_service():
    """The same given load through the service and on the in-process participant: the same numbers."""
    from sphfsi.solid_service.participant import SolidParticipant
    case = sphfsi.load_case(ROOT / "cases" / "elastic_baffle.toml")
    local = SolidParticipant(case.case, case.source)
    local.initialise()
    n = local.interface_size()
    loads = GivenLoads(lambda t: np.tile([0.0, -20.0 * t / n], (n, 1)))   # growing with time
    here = drive_solid(local, loads, until=0.002, window=2e-4)
    with solid_service(case) as solid:
        there = drive_solid(solid, loads, until=0.002, window=2e-4)
    np.testing.assert_array_equal(here.positions, there.positions)
    np.testing.assert_array_equal(here.probes["tip_x"], there.probes["tip_x"])
    assert len(here.t) == 10 and here.t[-1] == pytest.approx(0.002)


def test_compare_probes_finds_the_largest_deviation_and_where():
    t = np.linspace(0.0, 1.0, 101)
    trace = Trace(t, {"y": np.sin(t)})
    t_ref = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    y_ref = np.sin(t_ref) + np.array([0.0, 0.01, -0.03, 0.0, 0.02])
    result = compare_probes(trace, "y", (t_ref, y_ref), tolerance=0.05)
    assert result.passed and result.max_deviation == pytest.approx(0.03, rel=1e-3) and result.at_time == 0.5
    assert result.compared == 5
    relative = compare_probes(trace, "y", (t_ref, y_ref), tolerance=0.01, relative=True, t_range=(0.6, 1.0))
    assert relative.compared == 2 and relative.at_time == 1.0
    assert relative.max_deviation == pytest.approx(0.02 / np.abs(y_ref).max(), rel=1e-6)
    with pytest.raises(AssertionError, match=r"probe 'y': largest deviation 0\.03 at t = 0\.5 s .* OUTSIDE"):
        assert_probes_close(trace, "y", (t_ref, y_ref), tolerance=0.02)


@pytest.mark.parametrize("reference, message", [
    ("missing.csv", "cannot be read"),
    ("words.csv", "two numeric columns"),
    ((np.array([0.0, 1.0]), np.array([1.0])), "two finite 1-D arrays"),
    ((np.array([5.0, 6.0]), np.array([1.0, 1.0])), "no reference point within the run's times"),
])
def test_a_bad_reference_is_named(tmp_path, reference, message):
    (tmp_path / "words.csv").write_text("t,y\n0,a\n")
    if isinstance(reference, str):
        reference = tmp_path / reference
    trace = Trace(np.array([0.0, 1.0]), {"y": np.array([0.0, 1.0])})
    with pytest.raises(sphfsi.CaseError, match=message):
        compare_probes(trace, "y", reference, tolerance=1.0)
    with pytest.raises(sphfsi.CaseError, match="probe 'z': not in this run \\(its columns: y\\)"):
        compare_probes(trace, "z", (np.array([0.0]), np.array([0.0])), tolerance=1.0)


def test_a_bad_tolerance_or_window_is_refused():
    trace = Trace(np.array([0.0, 1.0]), {"y": np.array([0.0, 1.0])})
    for bad in (-1.0, float("nan"), "0.1"):
        with pytest.raises(sphfsi.CaseError, match="a finite number >= 0"):
            compare_probes(trace, "y", (np.array([0.5]), np.array([0.5])), tolerance=bad)

    class Stuck:   # a fluid whose stable step has collapsed: driving it must stop, not spin
        def probe_columns(self):
            return []

        def time_step(self):
            return 0.0

    from sphfsi.testing import drive_fluid
    with pytest.raises(ValueError, match="the fluid's time step at t = 0 s is 0.0"):
        drive_fluid(Stuck(), PrescribedMotion.rigid(np.zeros((1, 2))), until=1.0)
    with pytest.raises(ValueError, match="window -1"):
        drive_fluid(Stuck(), PrescribedMotion.rigid(np.zeros((1, 2))), until=1.0, window=-1)
