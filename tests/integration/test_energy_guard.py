"""The energy guard (core/energy.py) on a deliberately unstable setting: the still tank with the fluid's earlier
method (Eq. 12's rows, the dry wall in the shift, no relaxation, the shift per step), whose water gains energy
from rest: the guard stops it at 2.3 s, where its fastest particle moves at 0.036 m/s (the speed guard let it go
on to 0.9 m/s and out of the tank at 6.4 s)."""
import csv
import json

import pytest

from support.cli import sets, sphfsi
from support.paths import TANK

EARLIER_METHOD = ("fluid.laplacian=standard", "fluid.dry_wall=included", "fluid.divergence_relaxation=0",
                  "fluid.shifting_per=step")


@pytest.fixture(scope="module")
def stopped(tmp_path_factory):
    out = tmp_path_factory.mktemp("energy") / "tank"
    result = sphfsi("run", TANK, "--out", out, "--quiet", "--fidelity", "draft",
                    *sets("case.end_time=4", *EARLIER_METHOD))
    return out, result


def test_energy_gained_from_rest_stops_the_run_with_exit_3_naming_the_fluid(stopped):
    out, result = stopped
    assert result.returncode == 3, result.stderr
    assert "the mechanical energy rose" in result.stderr and "the fluid's own steps" in result.stderr, result.stderr
    assert "case.energy_tolerance" in result.stderr


def test_the_stopped_run_keeps_its_output_and_says_failed(stopped):
    out, _ = stopped
    run = json.loads((out / "run.json").read_text())
    assert run["status"] == "failed" and run["energy"]["largest_rise_relative"] > run["energy"]["tolerance"]
    rows = list(csv.DictReader(open(out / "steps_energy.csv")))
    probes = list(csv.DictReader(open(out / "probes.csv")))
    assert len(rows) == len(probes) > 100
    # before the speed guard would have seen anything: the fastest particle still below 2 % of sqrt(g H)
    assert float(probes[-1]["fluid_max_speed"]) < 0.02 * (9.81 * 0.5) ** 0.5
    assert float(rows[-1]["t"]) < 3.0


def test_the_same_tank_with_the_default_fluid_does_not_gain_energy(tmp_path):
    out = tmp_path / "tank"
    result = sphfsi("run", TANK, "--out", out, "--quiet", "--fidelity", "draft", *sets("case.end_time=4"))
    assert result.returncode == 0, result.stderr
    run = json.loads((out / "run.json").read_text())
    assert run["energy"]["largest_rise_relative"] < 0.2 * run["energy"]["tolerance"], run["energy"]
