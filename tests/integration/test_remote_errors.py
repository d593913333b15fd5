"""Error replies on the client (sphfsi.coupler.remote): a service serving a fake participant that raises what real
ones raise; each error comes back to the coupler as the matching exception. A fresh service thread per test."""
import threading

import numpy as np
import pytest

from sphfsi.core.case import CaseError
from sphfsi.core.protocol import wire
from sphfsi.core.protocol.contract import ParticipantFailure, offers
from sphfsi.core.protocol.service import serve
from sphfsi.coupler.launcher import free_loopback_port
from sphfsi.coupler.remote import RemoteError, RemoteParticipant, RemoteUnsupported


class _Fake:
    """A participant without physics, raising what real ones raise."""
    kind = "solid"

    def __init__(self, case, source):
        self.source = source

    def initialise(self):
        return {"kind": "solid", "particles": np.int64(3)}

    def advance(self, t):
        raise ParticipantFailure("solid unstable at step 3, t = 0.25 s: det F <= 0 at particle 1", 0.25)

    def save(self):
        raise ValueError("cannot save here")

    def restore(self):
        raise KeyError("no state")

    def interface_kinematics(self):
        raise NotImplementedError("no interface")

    def probe_values(self):
        return object()  # cannot travel

    def diagnostics(self):
        return {"e": np.float32(0.5), "n": np.int32(2), "ok": np.bool_(True)}


class Served:
    """The fake behind a service thread, and the remote participant connected to it."""

    def __init__(self, raw):
        self.endpoint = f"tcp://127.0.0.1:{free_loopback_port()}"
        self.thread = threading.Thread(target=serve, args=("solid", self.endpoint),
                                       kwargs={"factory": _Fake, "quiet": True}, daemon=True)
        self.thread.start()
        self.remote = RemoteParticipant(self.endpoint, "solid", raw, "fake.toml", timeout=10)


@pytest.fixture
def fake(plate):
    served = Served(plate[1])
    yield served
    if served.thread.is_alive():
        served.remote.shutdown()
        served.thread.join(5.0)


@pytest.fixture
def initialised(fake):
    fake.remote.initialise()
    return fake


def test_capabilities_are_the_participants_in_the_contracts_order(fake):
    assert fake.remote.capabilities == ("initialise", "advance", "save", "restore", "probe_values", "diagnostics",
                                        "interface_kinematics")   # the contract's order


def test_operations_the_participant_lacks_are_refused_on_the_remote(fake):
    assert not offers(fake.remote, "output_fields") and offers(fake.remote, "advance")
    with pytest.raises(RemoteUnsupported, match="has no operation 'output_fields'"):
        fake.remote.output_fields()


def test_call_before_initialise_is_not_initialised(fake):
    with pytest.raises(RemoteError, match="not_initialised"):
        fake.remote.advance(0.1)


def test_numpy_answers_arrive_as_plain_values(fake):
    assert fake.remote.initialise() == {"kind": "solid", "particles": 3}


def test_participant_failure_keeps_its_message_and_time(initialised):
    with pytest.raises(ParticipantFailure) as e:
        initialised.remote.advance(0.005)   # inside the case's run (an advance past its end is refused)
    assert e.value.time == 0.25 and str(e.value).startswith("solid unstable at step 3")


def test_value_error_of_a_call_that_answers_nothing_is_bad_input_on_the_next_request(initialised):
    # save and restore answer nothing: they travel with the next request, which reports their errors
    initialised.remote.save()
    with pytest.raises(CaseError, match="^fake.toml: cannot save here$"):
        initialised.remote.diagnostics()


def test_unexpected_exception_is_an_internal_error_naming_the_call_and_the_endpoint(initialised):
    initialised.remote.restore()
    with pytest.raises(RemoteError) as e:
        initialised.remote.diagnostics()
    assert e.value.code == wire.INTERNAL and "KeyError" in str(e.value) and initialised.endpoint in str(e.value)
    assert "restore" in str(e.value)


def test_not_implemented_is_remote_unsupported(initialised):
    with pytest.raises(RemoteUnsupported) as e:
        initialised.remote.interface_kinematics()
    assert isinstance(e.value, NotImplementedError) and e.value.code == wire.NOT_SUPPORTED


def test_answer_that_cannot_travel_is_an_error(initialised):
    with pytest.raises(RemoteError, match="cannot be sent"):
        initialised.remote.probe_values()


def test_numpy_scalars_arrive_as_python_scalars(initialised):
    diag = initialised.remote.diagnostics()
    assert diag == {"e": 0.5, "n": 2, "ok": True} and type(diag["ok"]) is bool


def test_shutdown_ends_the_service(initialised):
    assert initialised.remote.shutdown()
    initialised.thread.join(5.0)
    assert not initialised.thread.is_alive()


def test_service_still_answers_after_an_answer_that_could_not_travel(initialised):
    with pytest.raises(RemoteError):
        initialised.remote.probe_values()
    assert initialised.remote.diagnostics()["n"] == 2
