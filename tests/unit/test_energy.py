"""The run's energy account and guard (core/energy.py)."""
import math

import pytest

from sphfsi.core.energy import EnergyAccount, EnergyGrowth, split

FLUID = ["energy_fluid_kinetic", "energy_fluid_potential", "energy_fluid_removed", "energy_fluid_wall_work",
         "energy_fluid_interface_work"]
SOLID = ["energy_solid_kinetic", "energy_solid_strain", "energy_solid_potential", "energy_solid_interface_work"]


def test_the_probe_row_is_split_into_its_ordinary_and_its_energy_columns():
    plain, energy = split(["tip_x", "energy_solid_kinetic", "fluid_dt", "energy_fluid_kinetic"])
    assert plain == [0, 2] and energy == [1, 3]


def test_a_closed_fluid_that_only_loses_energy_passes_and_its_rows_add_up():
    account = EnergyAccount(FLUID, scale=100.0, tolerance=0.01)
    for t, (k, p) in enumerate([(0.0, 100.0), (30.0, 70.0), (40.0, 55.0), (20.0, 70.0)]):   # falls, then sloshes back
        row = account.record(float(t), [k, p, 0.0, 0.0, 0.0])
        account.check(float(t), row)
    header = account.header
    assert dict(zip(header, row))["total"] == 90.0 and dict(zip(header, row))["drift"] == -10.0
    assert dict(zip(header, row))["rise"] == pytest.approx(-5.0 + 5.0)   # the lowest was 95: 90 is no rise


def test_energy_that_rises_beyond_the_tolerance_stops_the_run_and_names_the_fluid():
    account = EnergyAccount(FLUID, scale=100.0, tolerance=0.01)
    account.check(0.0, account.record(0.0, [0.0, 100.0, 0.0, 0.0, 0.0]))
    account.check(0.5, account.record(0.5, [5.0, 90.0, 0.0, 0.0, 0.0]))   # 95: dissipated 5
    with pytest.raises(EnergyGrowth, match=r"from t = 0.5 s to t = 1 s.*the fluid's own steps") as e:
        account.check(1.0, account.record(1.0, [8.0, 89.0, 0.0, 0.0, 0.0]))   # 97: +2 from the lowest
    assert e.value.time == 1.0
    # a rise that stays below the start is caught all the same: it is measured from the lowest instant
    assert account.summary()["largest_rise_relative"] == pytest.approx(0.02)


def test_the_work_put_in_by_moving_walls_is_no_rise():
    account = EnergyAccount(FLUID, scale=100.0, tolerance=0.01)
    for t, (k, w) in enumerate([(0.0, 0.0), (10.0, 10.0), (30.0, 31.0)]):
        account.check(float(t), account.record(float(t), [k, 100.0, 0.0, w, 0.0]))


def test_energy_created_at_the_interface_is_named():
    account = EnergyAccount(SOLID + FLUID, scale=10.0, tolerance=0.05)
    account.check(0.0, account.record(0.0, [0.0, 0.0, 0.0, 0.0] + [0.0, 10.0, 0.0, 0.0, 0.0]))
    # the fluid gave 1 J to the structure, the structure received 2 J: the coupling made 1 J
    with pytest.raises(EnergyGrowth, match="the fluid-structure interface"):
        account.check(1.0, account.record(1.0, [1.0, 1.0, 0.0, 2.0] + [0.0, 9.0, 0.0, 0.0, -1.0]))


def test_energy_the_interface_creates_stops_the_run_though_the_total_falls():
    # the coupling makes 0.2 J while the fluid dissipates 1 J: the total falls, the interface's balance does not hold
    account = EnergyAccount(SOLID + FLUID, scale=10.0, tolerance=0.05, interface_tolerance=0.01)
    account.check(0.0, account.record(0.0, [0.0, 0.0, 0.0, 0.0] + [0.0, 10.0, 0.0, 0.0, 0.0]))
    row = account.record(1.0, [0.6, 0.0, 0.0, 0.7] + [0.0, 8.5, 0.0, 0.0, -0.5])
    assert row[-1] <= 0.05                      # no rise: the total guard alone would let it go on
    account.check(1.0, row)                     # one instant over: left to the divergence test
    with pytest.raises(EnergyGrowth, match="interface created 0.2 J/m") as stop:
        account.check(2.0, account.record(2.0, [0.6, 0.0, 0.0, 0.7] + [0.0, 8.4, 0.0, 0.0, -0.5]))
    assert stop.value.source == "interface" and "interface_energy_tolerance = 0.01" in str(stop.value)


def test_an_interface_that_balances_within_its_tolerance_goes_on():
    account = EnergyAccount(SOLID + FLUID, scale=10.0, tolerance=0.05, interface_tolerance=0.01)
    account.check(0.0, account.record(0.0, [0.0, 0.0, 0.0, 0.0] + [0.0, 10.0, 0.0, 0.0, 0.0]))
    for t in (1.0, 2.0, 3.0):
        account.check(t, account.record(t, [0.5, 0.0, 0.0, 0.55] + [0.0, 9.4, 0.0, 0.0, -0.5]))   # 0.05 J: 0.005


def test_non_finite_energy_stops_the_run():
    account = EnergyAccount(FLUID, scale=100.0, tolerance=0.01)
    account.check(0.0, account.record(0.0, [0.0, 100.0, 0.0, 0.0, 0.0]))
    with pytest.raises(EnergyGrowth):
        account.check(1.0, account.record(1.0, [math.nan, 100.0, 0.0, 0.0, 0.0]))


def test_an_account_resumed_from_its_state_measures_from_the_same_start():
    account = EnergyAccount(FLUID, scale=100.0, tolerance=0.01)
    account.record(0.0, [0.0, 100.0, 0.0, 0.0, 0.0])
    account.record(1.0, [1.0, 95.0, 0.0, 0.0, 0.0])
    resumed = EnergyAccount(FLUID, scale=0.0, tolerance=0.01)
    resumed.set_state(account.get_state())
    assert resumed.record(2.0, [2.0, 95.0, 0.0, 0.0, 0.0]) == account.record(2.0, [2.0, 95.0, 0.0, 0.0, 0.0])


def test_without_a_scale_the_first_rows_energy_is_the_scale():
    account = EnergyAccount(SOLID, scale=0.0, tolerance=0.01)
    account.record(0.0, [0.16, 0.0, 0.0, 0.0])
    assert account.scale == pytest.approx(0.16)
