"""The fluid solver's state is saved and restored as a whole (what implicit coupling repeats each iteration)."""
import numpy as np
import pytest

from sphfsi.core.case import load_case
from sphfsi.fluid_service.scene import build_solver

from support.paths import CASES


@pytest.fixture()
def solver():
    case, _ = load_case(CASES / "dam_break.toml", ["numerics.dx=0.0146"])
    return build_solver(case, "dam_break.toml")


def _run(solver, steps=3):
    for _ in range(steps):
        solver.step(solver.time_step())
    return solver.x.copy(), solver.p.copy(), [b.p.copy() for b in solver.boundaries]


def test_steps_after_a_restore_repeat_the_first_ones_bit_for_bit(solver):
    state = solver.get_state()
    x1, p1, wall1 = _run(solver)
    solver.set_state(state)
    x2, p2, wall2 = _run(solver)
    assert np.array_equal(x1, x2) and np.array_equal(p1, p2)
    assert all(np.array_equal(a, b) for a, b in zip(wall1, wall2))


def test_a_state_can_be_restored_twice(solver):
    state = solver.get_state()
    _run(solver, 2)
    solver.set_state(state)
    _run(solver, 2)
    solver.set_state(state)
    assert solver.t == 0.0 and solver.steps == 0


def test_the_steps_logged_after_the_save_are_dropped_on_restore(solver):
    _run(solver, 1)
    state = solver.get_state()
    _run(solver, 2)
    solver.set_state(state)
    assert [r["step"] for r in solver.history] == [1]


def test_every_attribute_is_state_or_configuration_by_decision(solver):
    # an attribute added to the solver later must be listed as one or the other (STATE or CONFIGURATION)
    _run(solver, 1)
    assert set(vars(solver)) == set(solver.STATE) | set(solver.CONFIGURATION)
    assert not set(solver.STATE) & set(solver.CONFIGURATION)
    state = solver.get_state()
    assert set(state) == set(solver.STATE) | {"boundaries", "history_length"}


def test_an_unlisted_attribute_is_not_state(solver):
    solver.new_counter = 7
    state = solver.get_state()
    solver.new_counter = 8
    solver.set_state(state)
    assert "new_counter" not in state and solver.new_counter == 8


def test_step_records_read_out_inside_an_iteration_come_back_on_restore():
    # a service answers step_records with each advance; an implicit window that is then restored must keep the
    # records of the steps before its save and drop only its own
    from sphfsi.fluid_service.participant import FluidParticipant
    case, _ = load_case(CASES / "dam_break.toml", ["numerics.dx=0.0146"])
    p = FluidParticipant(case, "dam_break.toml")
    p.initialise()
    p.advance(0.001)                              # a step logged before the window, not yet read out
    p.save()
    p.advance(0.002)
    first = p.step_records()                      # read out with the iteration's advance
    p.restore()
    p.advance(0.002)
    again = p.step_records()
    assert [r["step"] for r in first] == [r["step"] for r in again] == [1, 2]
    assert first[0] == again[0]                   # the step before the save, as it was
