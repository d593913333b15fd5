"""The participant contract (sphfsi.core.protocol.contract): one table of operations read off its Protocols, the
implementations that offer them, and the one check of interface arrays."""
import inspect

import numpy as np
import pytest

from sphfsi.core.protocol.contract import (OPERATIONS, FluidSide, Participant, SolidSide, missing_operations,
                                           offered_operations, points)
from sphfsi.coupler.fmu_participant import FmuParticipant
from sphfsi.coupler.remote import RemoteParticipant
from sphfsi.fluid_service.participant import FluidParticipant
from sphfsi.solid_service.participant import SolidParticipant

IMPLEMENTATIONS = [(SolidParticipant, SolidSide), (FmuParticipant, SolidSide), (FluidParticipant, FluidSide),
                   (RemoteParticipant, SolidSide), (RemoteParticipant, FluidSide)]


def test_the_table_holds_every_protocol_method():
    declared = {name for side in (Participant, SolidSide, FluidSide) for name in vars(side)
                if inspect.isfunction(vars(side)[name]) and not name.startswith("_")}
    assert declared <= set(OPERATIONS)


def test_arguments_carry_their_kinds():
    assert OPERATIONS["advance"].args == (("t", "number"),)
    assert OPERATIONS["set_interface_kinematics"].args == (("positions", "points"), ("velocities", "points"))
    assert OPERATIONS["set_interface_loads"].args == (("forces", "points"),)


def test_calls_that_answer_nothing_are_the_setters_save_and_restore():
    nothing = {op.name for op in OPERATIONS.values() if op.answer == "nothing"}
    assert nothing == {"set_interface_loads", "set_interface_kinematics", "save", "restore"}


def test_state_changing_operations():
    changing = {op.name for op in OPERATIONS.values() if op.changes_state}
    assert changing == {"initialise", "advance", "restore", "set_interface_loads", "set_interface_kinematics",
                        "set_state"}


def test_a_participant_state_travels_as_its_own_argument_kind():
    assert OPERATIONS["set_state"].args == (("state", "state"),)
    assert OPERATIONS["set_state"].answer == "number" and OPERATIONS["get_state"].answer == "value"


@pytest.mark.parametrize("cls, side", IMPLEMENTATIONS, ids=lambda x: x.__name__)
def test_implementations_offer_their_side(cls, side):
    assert missing_operations(cls, side) == []


@pytest.mark.parametrize("cls, side", IMPLEMENTATIONS, ids=lambda x: x.__name__)
def test_implementations_take_the_contracts_arguments(cls, side):
    for name in offered_operations(cls):
        if name == "initialise":
            continue
        params = [p for p in inspect.signature(getattr(cls, name)).parameters if p != "self"]
        if params == ["args"]:          # a forwarder made from the table takes *args and checks them itself
            continue
        assert params == [n for n, _ in OPERATIONS[name].args], (cls.__name__, name)


def test_solid_lacks_the_fluid_side():
    assert "time_step" in missing_operations(SolidParticipant, FluidSide)


def test_points_accepts_n_by_2():
    a = points([[1, 2], [3, 4]], "loads")
    assert a.dtype == np.float64 and a.shape == (2, 2)


@pytest.mark.parametrize("value", [np.ones(3), np.ones((2, 3)), "abc", [[1, "x"]]], ids=str)
def test_points_refuses_other_shapes_naming_what(value):
    with pytest.raises(ValueError, match="^loads: expected an \\(n, 2\\) array"):
        points(value, "loads")


def test_points_refuses_a_count_other_than_the_interfaces():
    with pytest.raises(ValueError, match=r"loads have shape \(3, 2\), the interface has 4 particles"):
        points(np.ones((3, 2)), "loads", 4)


@pytest.mark.parametrize("case_file, overrides", [("oscillating_plate.toml", ["numerics.dx=0.005"]),
                                                  ("hydrostatic_tank.toml", ["numerics.dx=0.02"])],
                         ids=["solid", "fluid"])
def test_advance_goes_forward_only(case_file, overrides):
    """An advance to an earlier time is a call out of order (bad input over the wire), not silently nothing;
    one to the current time is a no-op."""
    from sphfsi.app.participants import in_process
    from sphfsi.core.case import load_case
    from sphfsi.core.protocol.contract import CallOutOfOrder
    from support.paths import CASES
    case, _ = load_case(CASES / case_file, overrides)
    participant, = in_process(case, case_file)
    participant.initialise()
    participant.advance(0.002)
    before = participant.probe_values()
    participant.advance(0.002)
    with pytest.raises(CallOutOfOrder, match="advance only goes forward"):
        participant.advance(0.001)
    assert np.array_equal(np.asarray(participant.probe_values(), dtype=float), np.asarray(before, dtype=float))
