"""The hydrostatic tank stays at rest (the floor pressure, the water's speed, no splash, a flat surface, the floor
carrying the water's weight), on the coarse 5 s run made once per session (tests/conftest.py); the shipped levels
to 20 s and tanks of other shapes are marked `validation`."""
import csv
import json

import h5py
import numpy as np
import pytest

from support.cli import run_case
from support.paths import TANK


def _measured(run):
    return run.validation["measured"]


def test_tank_floor_pressure_stays_within_1_percent_of_hydrostatic(coarse_tank_run):
    m = _measured(coarse_tank_run)
    assert m["floor_pressure_max_rel_deviation"] < 0.01, m


def test_tank_water_speed_stays_below_1_percent_of_sqrt_gH(coarse_tank_run):
    m = _measured(coarse_tank_run)
    assert m["max_speed_over_sqrt_gH"] < 0.01, m


def test_tank_never_splashes(coarse_tank_run):
    m = _measured(coarse_tank_run)
    assert m["max_splash_particles"] == 0, m


def test_tank_validation_passes(coarse_tank_run):
    assert coarse_tank_run.validation["all_passed"]


def test_tank_surface_is_a_flat_row_of_free_surface_particles(coarse_tank_run):
    # classes are visible in the output: a flat surface row of free-surface particles, nothing splashed
    with h5py.File(coarse_tank_run.out / "result.h5", "r") as f:
        cls = f["frames"][sorted(f["frames"])[-1]]["fluid"]["particle_class"][:]
    assert (cls == 2).sum() >= 40 and (cls == 3).sum() == 0


def test_tank_floor_carries_the_waters_weight(coarse_tank_run):
    # the floor carries the water's weight (per metre of depth), to 2 %
    with h5py.File(coarse_tank_run.out / "result.h5", "r") as f:
        force = f["frames"][sorted(f["frames"])[-1]]["tank"]["force"][:]
    weight = 1000.0 * 9.81 * 1.0 * 0.5
    assert abs(-force[:, 1].sum() / weight - 1.0) < 0.02


def _surface_span(out, dx):
    """How far the free-surface particles' heights spread in the last frame, in spacings."""
    with h5py.File(out / "result.h5", "r") as f:
        last = f["frames"][sorted(f["frames"])[-1]]["fluid"]
        y, cls = last["position"][:, 1], last["particle_class"][:]
    return float(np.ptp(y[cls == 2])) / dx


def test_tank_surface_stays_flat_within_half_a_spacing(coarse_tank_run):
    assert _surface_span(coarse_tank_run.out, 0.025) < 0.5


def test_tank_gains_no_energy(coarse_tank_run):
    # the case's own tolerance is 1e-3 of the energy scale (the run would have stopped beyond it); measured 5 s:
    # a few 1e-5
    run = json.loads((coarse_tank_run.out / "run.json").read_text())
    assert run["energy"]["largest_rise_relative"] < 2e-4, run["energy"]


def _still(out, depth, dx):
    """(largest speed / sqrt(g H), floor pressure's largest deviation from rho g H over the last second, the
    surface's spread in spacings)."""
    rows = list(csv.DictReader(open(out / "probes.csv")))
    t = np.array([float(r["t"]) for r in rows])
    speed = max(float(r["fluid_max_speed"]) for r in rows) / (9.81 * depth) ** 0.5
    floor = np.array([float(r["floor_p"]) for r in rows])[t >= t[-1] - 1.0] / (1000.0 * 9.81 * depth) - 1.0
    return speed, float(np.abs(floor).max()), _surface_span(out, dx)


@pytest.mark.validation
@pytest.mark.parametrize("level, dx", [("draft", 0.05), ("standard", 0.02), ("fine", 0.0125)])
def test_the_shipped_tank_stays_still_for_20_s(tmp_path, level, dx):
    """cases/hydrostatic_tank.toml at each level, 20 s: the largest speed below 1 % of sqrt(g H) throughout, the
    floor pressure within 1 % of rho g H over the last second, the surface flat within half a spacing."""
    val, _ = run_case(TANK, tmp_path / "tank", f"case.fidelity={level}", timeout=3600)
    assert val["all_passed"], val["measured"]
    speed, floor, span = _still(tmp_path / "tank", 0.5, dx)
    print(f"tank {level}: speed {speed:.2e} sqrt(gH), floor {floor:.2e}, surface {span:.3f} dx")
    assert speed < 0.01 and floor < 0.01 and span < 0.5


@pytest.mark.validation
@pytest.mark.parametrize("width, depth, dx", [(0.3, 0.2, 0.01), (2.0, 0.3, 0.02), (0.4, 1.0, 0.02)])
def test_other_still_tanks_stay_still_for_20_s(tmp_path, width, depth, dx):
    """Tanks the case does not ship: narrow and shallow, wide and shallow, narrow and deep."""
    sets = [f"numerics.dx={dx}", f"fluid.blocks.0.max=[{width}, {depth}]",
            f"fluid.walls.tank.max=[{width}, {depth + 0.1}]", f"probes.floor.position=[{width / 2}, 0.0]",
            f"validation.depth={depth}"]
    val, _ = run_case(TANK, tmp_path / "tank", *sets, timeout=3600)
    assert val["all_passed"], val["measured"]
    speed, floor, span = _still(tmp_path / "tank", depth, dx)
    print(f"tank {width} x {depth} at {dx}: speed {speed:.2e} sqrt(gH), floor {floor:.2e}, surface {span:.3f} dx")
    assert speed < 0.01 and floor < 0.01 and span < 0.5
