"""A coupling that cannot go on is diagnosed as such (`sphfsi run` on the coarse gate): explicit coupling diverging
by the added-mass instability, constant relaxation diverging, windows stopped at max_iterations (warned and
counted, or the end of the run when the case says so)."""
import json

import pytest

from support.cli import sets, sphfsi
from support.paths import GATE
from support.schemes import EXPLICIT_DIRICHLET, IMPLICIT

COARSE = ["numerics.dx=0.0025"]


def _run(out, *overrides):
    result = sphfsi("run", GATE, "--out", out, "--quiet", "--transport", "inprocess", *sets(*COARSE, *overrides),
                    timeout=600)
    return result, json.loads((out / "run.json").read_text())


@pytest.fixture(scope="module")
def explicit(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("explicit") / "run", "case.end_time=0.006", *EXPLICIT_DIRICHLET)


@pytest.fixture(scope="module")
def constant(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("constant") / "run", "case.end_time=0.006", *IMPLICIT,
                'coupling.acceleration.kind="constant"')


@pytest.fixture(scope="module")
def capped(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("capped") / "run", "case.end_time=0.004", *IMPLICIT,
                "coupling.max_iterations=5")


def test_diverging_explicit_coupling_stops_with_exit_3(explicit):
    result, run = explicit
    assert result.returncode == 3 and run["status"] == "failed"


def test_diverging_explicit_coupling_is_named_with_its_remedy(explicit):
    line = explicit[0].stderr.strip().splitlines()[-1]
    # the fluid's speed check may stop the window before the coupler's own test: the diagnosis still leads
    assert ("explicit coupling diverges in window 3" in line or "explicit coupling was diverging before window 3" in line)
    assert line.index("added-mass instability") < line.index("fluid")
    assert 'coupling.interface = "robin"' in line and 'coupling.scheme = "implicit"' in line


def test_diverging_explicit_coupling_stops_before_the_fluid_step_collapses(explicit):
    # without the checks the fluid's step fell below dt_min at t = 0.00252 s, the solid went on to 2.5e5 N/m loads
    assert "dt_min" not in explicit[0].stderr and "unstable" not in explicit[0].stderr


def test_diverging_constant_relaxation_is_named_with_its_remedy(constant):
    result, _ = constant
    line = result.stderr.strip().splitlines()[-1]
    assert result.returncode == 3
    assert "implicit coupling diverges in window 1" in line or "implicit coupling was diverging in window 1" in line
    assert "lower coupling.acceleration.omega (now 0.5)" in line and "det F" not in line


def test_unconverged_windows_are_warned_as_they_come(capped):
    warnings = [ln for ln in capped[0].stderr.splitlines() if ln.startswith("warning: coupling window")]
    assert capped[0].returncode == 0 and warnings and "did not converge" in warnings[0]
    assert "after 5 iterations (tolerance 0.0001)" in warnings[0]


def test_unconverged_windows_are_counted_in_run_json(capped):
    summary = capped[1]["coupling_summary"]
    assert summary["not_converged"] > 0 and summary["not_converged"] <= summary["windows"]


def test_unconverged_windows_stop_the_run_when_the_case_says_so(tmp_path):
    result, run = _run(tmp_path / "run", "case.end_time=0.004", *IMPLICIT, "coupling.max_iterations=2",
                       'coupling.on_not_converged="stop"')
    assert result.returncode == 3 and run["status"] == "failed"
    assert "coupling window 1 (t = 0 s) did not converge" in result.stderr
    assert 'coupling.on_not_converged = "warn"' in result.stderr
