"""Fixtures of the service tests: the coarse plate case and one launched solid service for the session."""
import pytest

from sphfsi.core.case import load_case
from sphfsi.coupler.launcher import ServiceGroup
from support.services import FAST, PLATE


@pytest.fixture(scope="session")
def plate():
    """(case, raw table) of the plate at dx = 0.005 m, 10 ms."""
    return load_case(PLATE, FAST)


@pytest.fixture(scope="module")
def solid_service():
    """A solid service launched by the coupler's ServiceGroup, shared by one module's tests that talk to one.
    Between those tests nobody sends it heartbeats: it is told to wait an hour for word, not the default 120 s.
    One per module, because a RemoteParticipant's heartbeats set that wait back to its own (120 s), which the
    modules run in between could outlast."""
    with ServiceGroup(liveness={"coupler_timeout": 3600.0}) as group:
        yield group.launch("solid")
