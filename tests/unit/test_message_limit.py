"""A launched service's message size limit is sized from its case: the base plus a headroom per particle, well above
the largest message of a run (a checkpoint's state)."""
from sphfsi.app.participants import MESSAGE_BASE_BYTES, in_process, message_limit
from sphfsi.app.sanity import count_particles
from sphfsi.core.case import load_case
from sphfsi.core.protocol import wire
from sphfsi.coupler.launcher import ServiceHandle

from support.paths import PLATE


def test_limit_grows_with_the_particles():
    coarse, _ = load_case(PLATE, ["numerics.dx=0.005"])
    fine, _ = load_case(PLATE, ["numerics.dx=0.0025"])
    assert MESSAGE_BASE_BYTES < message_limit(coarse) < message_limit(fine)
    assert message_limit(fine) - MESSAGE_BASE_BYTES == 2048 * sum(count_particles(fine).values())


def test_limit_is_ten_times_the_largest_state():
    case, _ = load_case(PLATE, ["numerics.dx=0.005"])
    solid, = in_process(case, "plate.toml")
    solid.initialise()
    state = len(wire.encode(solid.get_state()))
    assert 10 * state < message_limit(case) - MESSAGE_BASE_BYTES


def test_launched_service_is_told_its_limit():
    handle = ServiceHandle.__new__(ServiceHandle)   # the command only, nothing started
    handle.python, handle.kind, handle.endpoint, handle.quiet = "python", "solid", "tcp://127.0.0.1:1", True
    handle.max_message_bytes, handle.coupler_timeout = 12345678, 30.0
    command = handle.command
    assert command[command.index("--max-message-bytes") + 1] == "12345678"
    assert command[command.index("--coupler-timeout") + 1] == "30.0"
