"""RemoteParticipant's surface is written out: every operation of the participant contract is a method of its own
class body, with the contract's arguments, so that readers, IDEs and type checkers see what the coupler calls."""
import inspect

import pytest

from sphfsi.core.protocol.contract import OPERATIONS, offers
from sphfsi.coupler.remote import RemoteParticipant


@pytest.mark.parametrize("name", sorted(OPERATIONS))
def test_every_contract_operation_is_a_method_of_remote_participant(name):
    method = vars(RemoteParticipant).get(name)
    assert inspect.isfunction(method), f"RemoteParticipant has no method {name}()"
    params = [p for p in inspect.signature(method).parameters if p != "self"]
    if name != "initialise":   # initialise sends the case the client was made with
        assert params == [arg for arg, _ in OPERATIONS[name].args]


def test_remote_participant_keeps_its_class():
    # the surface does not depend on the handshake: no class is made or swapped per served participant
    source = inspect.getsource(inspect.getmodule(RemoteParticipant))
    assert "__class__ =" not in source and "setattr(RemoteParticipant" not in source


def test_offers_asks_a_client_and_looks_at_an_in_process_participant():
    class Client:
        def offers(self, op):
            return op == "advance"

        def status(self):   # defined but not offered by what the client serves
            return ""

    class InProcess:
        def status(self):
            return ""

    assert offers(Client(), "advance") and not offers(Client(), "status")
    assert offers(InProcess(), "status") and not offers(InProcess(), "advance")
