"""The testing kit for users' integration tests: participant services for a case, scripted partners, probe
comparison (implemented in sphfsi.app.testing, documented there; the pytest fixtures are sphfsi.app.testing_plugin,
registered as a pytest plugin when sphfsi is installed)."""
from sphfsi.app.testing import (GivenLoads, ParticipantFailure, PrescribedMotion, ProbeComparison,  # noqa: F401
                                ServiceClient, ServiceError, Trace,
                                assert_probes_close, compare_probes, drive_fluid, drive_solid, fluid_service,
                                interface_positions, service, solid_service)
from sphfsi.app.testing import __all__  # noqa: F401
