"""The coupled cases at their default resolution against the published curves (validation marker: `make validate`,
about 20 minutes): the baffle against the PFEM curve, the gate against the method's published ISPH-SPH result
with the experiment beside it (docs/validation.md). Each case is run once (module fixture)."""
import pytest

from support.cli import run_case
from support.paths import BAFFLE, GATE


@pytest.fixture(scope="module")
def gate(tmp_path_factory):
    return run_case(GATE, tmp_path_factory.mktemp("gate"))[0]


@pytest.fixture(scope="module")
def baffle(tmp_path_factory):
    """The case as it is, to 0.7 s (the end of the reference curves)."""
    return run_case(BAFFLE, tmp_path_factory.mktemp("baffle"), timeout=3600)[0]


# docs/validation.md: with the gate's weight, peak 8.35 % below the published ISPH-SPH result, 0.001 s after its time
# (0.115 s), 15.6 % below the experiment
@pytest.mark.validation
def test_default_resolution_elastic_gate_within_the_bounds_of_the_published_result(gate):
    """Within 10 % of the published ISPH-SPH peak and 0.02 s of its time."""
    print("elastic gate:", gate["measured"], gate["experiment"])
    assert gate["all_passed"], gate["passed"]


@pytest.mark.validation
def test_default_resolution_elastic_gate_peak_within_20_percent_of_the_experiment(gate):
    assert abs(gate["experiment"]["peak_x_rel_error"]) < 0.20


@pytest.mark.validation
def test_default_resolution_elastic_baffle_within_10_percent_of_the_pfem_peak(baffle):
    # first peak within 10 % of the PFEM curve's 0.0483 m; measured +7.2 % at the case's fluid CFL 0.125 (+10.5 %
    # at 0.25; docs/validation.md)
    print("elastic baffle:", baffle["measured"])
    assert abs(baffle["measured"]["first_peak_rel_error"]) < 0.10
    assert baffle["passed"] and baffle["tolerance"] == 0.10


@pytest.mark.validation
def test_default_resolution_elastic_baffle_follows_the_pfem_history_to_its_end(baffle):
    # the case runs to 0.7 s; measured: the whole history within 6.4 mm RMS of PFEM's to 0.69 s (13 % of its first
    # peak), the first peak +7.2 %, the second 20.3 mm at 0.624 s against 17.9 mm at 0.584 s
    m = baffle["measured"]
    assert m["history_until_s"] > 0.68 and m["history_rms_over_first_peak"] < 0.15, m
    assert abs(m["first_peak_rel_error"]) < 0.15 and abs(m["second_peak_rel_error"]) < 0.30, m
