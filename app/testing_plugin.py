"""The pytest plugin of sphfsi.testing, registered through the `pytest11` entry point (pyproject.toml): installed
with sphfsi, every pytest run has its fixtures.

    def test_my_solid(sphfsi_service):
        solid = sphfsi_service("solid", "cases/elastic_gate.toml")   # a ServiceClient, initialised
        ...                                                          # shut down when the test ends, however

    def test_my_case(sphfsi_run):
        run = sphfsi_run("cases/dam_break.toml", {"case.end_time": 0.1})   # a finished Run in the test's tmp_path

The kit itself (services, scripted partners, probe comparison) is sphfsi.testing; it is imported when a fixture
is first used, so the plugin costs a test run nothing otherwise.
"""
from contextlib import ExitStack

import pytest


@pytest.fixture
def sphfsi_service():
    """start(kind, case, overrides=None, **options) -> ServiceClient: a "solid" or "fluid" service for the case
    (sphfsi.testing.service); every service started is shut down when the test ends, passed or failed."""
    from sphfsi.app.testing import service
    with ExitStack() as stack:
        def start(kind, case, overrides=None, **options):
            return stack.enter_context(service(kind, case, overrides, **options))
        yield start


@pytest.fixture
def sphfsi_run(tmp_path):
    """run(case, overrides=None, **options) -> Run: the case run to its end into a folder of the test's
    tmp_path (sphfsi.run's options; transport "inprocess" unless given)."""
    from sphfsi.app.api import load_case, run as run_case
    count = [0]

    def run(case, overrides=None, **options):
        count[0] += 1
        loaded = load_case(case, overrides) if overrides is not None or not hasattr(case, "raw") else case
        options.setdefault("transport", "inprocess")
        return run_case(loaded, out=tmp_path / f"sphfsi_run_{count[0]}", **options)
    return run
