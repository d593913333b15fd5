"""The dam break: the energy of the inviscid collapse and the surge front, on the coarse run made once per session
(tests/conftest.py); the front against the inviscid MPS result of Koshizuka & Oka, their experiment beside it; the
default resolution is marked `validation`."""
import csv
import math

import h5py
import numpy as np
import pytest

from support.cli import run_case
from support.paths import DAM


@pytest.fixture(scope="module")
def energy(coarse_dam_break_run):
    """The run's energy account (steps_energy.csv): rows of floats by column."""
    with open(coarse_dam_break_run.out / "steps_energy.csv") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


@pytest.fixture(scope="module")
def front(coarse_dam_break_run):
    """Time and surge-front position of the probe history."""
    return np.loadtxt(coarse_dam_break_run.out / "probes.csv", delimiter=",", skiprows=1, usecols=(0, 1)).T


def test_dam_break_never_gains_energy(energy):
    # an inviscid collapse turns potential into kinetic energy, the impact on the far wall and the breaking wave
    # dissipate: the total never stands above its start, and never rises from its lowest by more than 0.5 % of the
    # energy scale (measured at 20 across: 0.22 %, at the impact)
    e0 = energy[0]["total"]
    assert max(r["total"] for r in energy) <= e0 * (1 + 1e-9)
    assert max(r["rise_relative"] for r in energy) < 0.005


def test_dam_break_loses_a_little_energy_to_its_impacts(energy):
    # measured: 7.8 % lost by t* = 8 at 20 across (5.4 % at 40), 1/2 % by t* = 3
    t = np.array([r["t"] for r in energy]) * math.sqrt(2 * 9.81 / 0.146)
    total = np.array([r["total"] for r in energy])   # what particles leaving the domain took is counted in it
    assert total[-1] >= 0.85 * total[0], (total[0], total[-1])
    assert total[t <= 3.0][-1] >= 0.97 * total[0]


def test_dam_break_front_starts_at_the_column_width(front):
    _, x = front
    assert abs(x[0] - 0.146) < 1e-12


def test_dam_break_front_only_advances_before_the_far_wall(front):
    t, x = front
    before_wall = t * math.sqrt(2 * 9.81 / 0.146) <= 2.5      # afterwards the surge runs up the far wall
    assert np.all(np.diff(x[before_wall]) >= -1e-12)


def test_dam_break_front_within_5_percent_of_the_inviscid_mps_result(coarse_dam_break_run):
    # Koshizuka & Oka's inviscid MPS computation of the same instantaneous release, up to t* = 2.5
    val = coarse_dam_break_run.validation
    assert val["measured"]["max_relative_error"] <= 0.05, val["measured"]


def test_dam_break_front_runs_ahead_of_the_experiment_late_in_the_surge(coarse_dam_break_run):
    # the experiment's gate was lifted in finite time over a floor with friction: its front lags the
    # instantaneous, frictionless release from t* = 1.5 on (the offset the validation reports, not judges)
    exp = coarse_dam_break_run.validation["experiment"]
    late = [e for t, e in zip(exp["t_star"], exp["relative_error"]) if t >= 1.5]
    assert late and min(late) > 0.0, exp


@pytest.mark.validation
def test_default_resolution_dam_break_front(tmp_path):
    """cases/dam_break.toml as it is (40 particles across L): the front within 5 % of the inviscid MPS result up to
    t* = 2.5 (docs/validation.md has the experiment beside it)."""
    val, _ = run_case(DAM, tmp_path / "dam")
    m = val["measured"]
    print("dam break front, relative error per MPS sample:", [round(e, 3) for e in m["relative_error"]])
    assert m["max_relative_error"] <= 0.05, m
