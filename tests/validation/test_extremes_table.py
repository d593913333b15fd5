"""The longer table of extremes (validation marker; docs/tradeoff.md, "Stability at the extremes"): the coarse gate
to 0.01 s with its solid at the extremes under constant relaxation and Aitken (IQN-ILS is in
tests/integration/test_extremes.py). Constant relaxation diverges at every one of them and is stopped in its
first window with the acceleration named; Aitken completes them all but the lightest structure, whose
unconverged windows are named as the cause."""
import json

import numpy as np
import pytest

from support.cli import sets, sphfsi
from support.paths import GATE
from support.schemes import IMPLICIT

SHORT = ["numerics.dx=0.0025", "case.end_time=0.01", *IMPLICIT]
EXTREMES = {                                            # iterations per window measured with Aitken
    "E / 100": "solid.material.youngs_modulus=1.2e5",       # 14.7
    "E x 100": "solid.material.youngs_modulus=1.2e9",       # 11.5
    "E x 1000": "solid.material.youngs_modulus=1.2e10",     # 6.1 (the solid's sub-steps x 31.6)
    "rho_s / rho_f = 0.5": "solid.material.density=500.0",  # 20.6
    "nu 0.49": "solid.material.poisson_ratio=0.49",          # 12.8
    "nu 0.499": "solid.material.poisson_ratio=0.499",        # 12.9
}


def _run(out, *overrides):
    result = sphfsi("run", GATE, "--out", out, "--quiet", "--transport", "inprocess", *sets(*SHORT, *overrides),
                    timeout=1200)
    return result, json.loads((out / "run.json").read_text())


@pytest.mark.validation
@pytest.mark.parametrize("name", sorted(EXTREMES))
def test_constant_relaxation_at_an_extreme_is_stopped_as_diverging_in_its_first_window(tmp_path, name):
    result, run = _run(tmp_path / "run", EXTREMES[name], 'coupling.acceleration.kind="constant"')
    line = result.stderr.strip().splitlines()[-1]
    assert result.returncode == 3 and run["status"] == "failed", (name, result.stderr[-600:])
    # E x 1000: the residual stalls or grows slowly: either 30 iterations and the blow-up they cause, or the fluid
    # failing on a guess while the residual grew (1 -> 1.2)
    stalled = name == "E x 1000" and ("did not converge" in result.stderr
                                      and "coupling window(s) that did not converge" in line)
    assert stalled or "implicit coupling was diverging in window 1" in line or \
        "implicit coupling diverges in window 1" in line, (name, line)
    assert "lower coupling.acceleration.omega" in line


@pytest.mark.validation
@pytest.mark.parametrize("name", sorted(EXTREMES))
def test_aitken_completes_the_gate_at_an_extreme(tmp_path, name):
    result, run = _run(tmp_path / "run", EXTREMES[name], 'coupling.acceleration.kind="aitken"')
    summary = run["coupling_summary"]
    print(name, summary)
    assert result.returncode == 0 and run["status"] == "completed", (name, result.stderr[-600:])
    assert summary["not_converged"] == 0 and 1.0 < summary["mean_iterations"] < 30.0
    probes = np.loadtxt(tmp_path / "run" / "probes.csv", delimiter=",", skiprows=1, ndmin=2)
    assert np.isfinite(probes).all()


@pytest.mark.validation
def test_aitken_on_a_structure_ten_times_lighter_than_the_water_stops_naming_the_coupling(tmp_path):
    result, run = _run(tmp_path / "run", "solid.material.density=100.0", 'coupling.acceleration.kind="aitken"')
    assert result.returncode == 3 and run["status"] == "failed"
    # the windows accepted short of the tolerance, or the first window in which the fluid failed on a guess of an
    # iteration far from converged: either way the coupling is named as the cause
    assert ("did not converge" in result.stderr or "implicit coupling had not converged in window 1" in result.stderr)
    assert "Traceback" not in result.stderr
