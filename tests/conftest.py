"""The test suite: unit/ (one module at a time), integration/ (services, FMU, command line, coupled participants
in one process), validation/ (runs against analytic and experimental references; the long ones are marked
`validation`). Helpers shared by them are the package `support` (tests/support/); the coarse runs that more than
one test file looks at are made once per session here (once for all workers when the suite runs on several,
support.runs.shared)."""
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))   # for `support`; the project itself is imported as the installed sphfsi

from support import runs  # noqa: E402  (needs the path above)


@pytest.fixture(scope="session")
def coarse_plate_run(tmp_path_factory) -> runs.Run:
    """`sphfsi run` of the oscillating plate, 8 particles through the thickness, 0.3 s."""
    return runs.shared(tmp_path_factory, "plate", runs.plate_run)


@pytest.fixture(scope="session")
def coarse_tank_run(tmp_path_factory) -> runs.Run:
    """`sphfsi run` of the hydrostatic tank, dx = 0.025 m (20 particles over the 0.5 m depth), 5 s."""
    return runs.shared(tmp_path_factory, "tank", runs.tank_run)


@pytest.fixture(scope="session")
def coarse_dam_break_run(tmp_path_factory) -> runs.Run:
    """`sphfsi run` of the dam break, dx = 0.0073 m (20 particles across the water column)."""
    return runs.shared(tmp_path_factory, "dam", runs.dam_break_run)


@pytest.fixture(scope="session")
def coarse_gate_zmq_run(tmp_path_factory):
    """`sphfsi run --transport zmq` of the coupled gate's first 10 ms (its run.json names the services it
    launched)."""
    return runs.shared(tmp_path_factory, "gate_zmq", lambda out: runs.gate_run(out, "zmq"))
