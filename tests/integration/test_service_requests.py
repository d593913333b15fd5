"""Raw requests to a launched solid service (sphfsi.core.protocol.service): every bad request gets a structured
error with the right code and the service keeps serving; a batch runs its items in order and names the one that
fails. Each case is self-contained: it first sends what puts the service in the state it needs."""
import numpy as np
import pytest

from sphfsi.core.protocol import wire
from sphfsi.core.protocol.contract import OPERATIONS
from sphfsi.coupler.launcher import ServiceGroup
from support.services import ask, raw_socket, req


@pytest.fixture
def sock(solid_service):
    s = raw_socket(solid_service.endpoint, solid_service.secure)
    yield s
    s.close(linger=0)


@pytest.fixture(scope="module")
def raw(plate):
    return plate[1]


@pytest.fixture(scope="module")
def bad_case(raw):
    return {**raw, "numerics": {**raw["numerics"], "dx": -1.0}}


def _initialised(sock, raw):
    """The service's participant initialised from `raw`: now, or by an earlier test (a service serves one run:
    its second initialise is refused, the participant it has keeps serving)."""
    reply = ask(sock, req(100, "initialise", raw, "plate.toml"))
    assert reply.get("ok") or reply["error"]["code"] == wire.ALREADY_INITIALISED


def _failed_initialise(sock, bad_case):
    assert ask(sock, req(101, "initialise", bad_case, "bad.toml"))["error"]["code"] == wire.BAD_INPUT


def requests(raw, bad_case) -> dict:
    """Each bad (or good) request: (frames, expected error code or None for an answer, expected seq, the state
    the service must be in first: None, "failed" (initialised, then a failed initialise) or "initialised")."""
    return {
        "not msgpack": ((b"\xc1\xc1 not msgpack",), wire.BAD_MESSAGE, None, None),
        "empty": ((b"",), wire.BAD_MESSAGE, None, None),
        "a list, not a map": ((b"\x93\x01\x02\x03",), wire.BAD_MESSAGE, None, None),
        "extra frame": ((req(2, "handshake"), b"extra frame"), wire.BAD_MESSAGE, None, None),
        "other protocol version": ((req(3, "handshake", protocol=wire.PROTOCOL_VERSION + 1),), wire.VERSION_MISMATCH,
                                   3, None),
        "unknown operation": ((req(4, "frobnicate"),), wire.UNKNOWN_OPERATION, 4, None),
        "dunder operation": ((req(5, "__class__"),), wire.UNKNOWN_OPERATION, 5, None),
        "initialise without a case": ((req(6, "initialise"),), wire.BAD_MESSAGE, 6, None),
        "initialise a bad case": ((req(7, "initialise", bad_case, "bad.toml"),), wire.BAD_INPUT, 7, None),
        # a failed initialise changes nothing: the participant initialised before it still serves
        "advance after a failed initialise": ((req(8, "advance", 0.001),), None, 8, "failed"),
        "probe_values after a failed initialise": ((req(9, "probe_values"),), None, 9, "failed"),
        "initialise after a failed one": ((req(10, "initialise", raw, "plate.toml"),), wire.ALREADY_INITIALISED, 10,
                                          "failed"),
        "advance without a time": ((req(11, "advance"),), wire.BAD_MESSAGE, 11, "initialised"),
        "advance to a string": ((req(12, "advance", "soon"),), wire.BAD_MESSAGE, 12, "initialised"),
        "advance with two arguments": ((req(13, "advance", 0.001, 2),), wire.BAD_MESSAGE, 13, "initialised"),
        "loads not n x 2": ((req(14, "set_interface_loads", np.ones(3)),), wire.BAD_MESSAGE, 14, "initialised"),
        "loads of the wrong count": ((req(15, "set_interface_loads", np.ones((4, 2))),), wire.BAD_INPUT, 15,
                                     "initialised"),
        # a call in the wrong state is bad input, not an internal error
        "restore without save": ((req(16, "restore"),), wire.BAD_INPUT, 16, "initialised"),  # no save since initialise
        "advance to infinity": ((req(18, "advance", float("inf")),), wire.BAD_MESSAGE, 18, "initialised"),
        "advance to nan": ((req(19, "advance", float("nan")),), wire.BAD_MESSAGE, 19, "initialised"),
        "advance before the run": ((req(20, "advance", -1.0),), wire.BAD_INPUT, 20, "initialised"),
        "advance past the case's end": ((req(21, "advance", 1e4),), wire.BAD_INPUT, 21, "initialised"),
        "complex loads": ((req(22, "set_interface_loads", np.ones((4, 2)) * (1 + 1j)),), wire.BAD_INPUT, 22,
                          "initialised"),
        "non-finite loads": ((req(23, "set_interface_loads", np.full((4, 2), np.nan)),), wire.BAD_INPUT, 23,
                             "initialised"),
        "advance": ((req(17, "advance", 0.001),), None, 17, "initialised"),
    }


NAMES = list(requests({}, {}))


@pytest.mark.parametrize("name", NAMES)
def test_request_gets_its_error_code_or_its_answer(sock, raw, bad_case, name):
    frames, code, seq, before = requests(raw, bad_case)[name]
    if before == "failed":
        _initialised(sock, raw)
        _failed_initialise(sock, bad_case)
    elif before == "initialised":
        _initialised(sock, raw)
    reply = ask(sock, *frames)
    assert reply["seq"] == seq
    if code is None:
        assert "ok" in reply, reply
    else:
        assert reply["error"]["code"] == code, (frames, reply)
        assert reply["error"]["message"]


def test_operations_the_service_does_not_offer_are_unknown(sock):
    caps = ask(sock, req(1, "handshake"))["ok"]["capabilities"]
    missing = [op for op in OPERATIONS if op not in caps]
    for i, op in enumerate(missing):
        reply = ask(sock, req(20 + i, op))
        assert reply["seq"] == 20 + i
        assert reply["error"]["code"] == wire.UNKNOWN_OPERATION, (op, reply)
        assert reply["error"]["message"]


def test_bad_case_in_initialise_is_the_line_load_case_would_give(sock, bad_case):
    bad = ask(sock, req(30, "initialise", bad_case, "bad.toml"))["error"]["message"]
    assert bad.startswith("bad.toml: numerics.dx = -1.0")  # the one line load_case would give


def test_service_keeps_serving_after_every_bad_request_in_a_row(sock, solid_service, raw, bad_case):
    """All the requests above in one sequence, as a confused coupler might send them: the last advance is answered
    and the service still gives its handshake."""
    replies = [ask(sock, *frames) for frames, _, _, _ in requests(raw, bad_case).values()]
    assert "ok" in replies[-1], replies[-1]
    info = ask(sock, req(31, "handshake"))["ok"]
    assert info["pid"] == solid_service.process.pid and solid_service.alive()


# ---------------------------------------------------------------------------------------------------- batches
def test_batch_is_a_service_operation(sock):
    assert "batch" in ask(sock, req(1, "handshake"))["ok"]["service_operations"]


@pytest.fixture
def fresh_sock(raw):
    """A socket to a service of its own, just initialised from `raw` (at t = 0: a service serves one run)."""
    with ServiceGroup(liveness={"coupler_timeout": 3600.0}) as group:
        handle = group.launch("solid")
        s = raw_socket(handle.endpoint, handle.secure)
        assert ask(s, req(100, "initialise", raw, "plate.toml"))["ok"]
        yield s
        s.close(linger=0)


@pytest.fixture
def batch(fresh_sock):
    """An initialised participant, a batch of four items sent to it: (n interface particles, reply)."""
    sock = fresh_sock
    n = ask(sock, req(3, "interface_size"))["ok"]
    loads = np.full((n, 2), 0.5)
    reply = ask(sock, req(4, "batch", [["set_interface_loads", [loads]], ["advance", [0.001]],
                                       ["probe_values", []], ["interface_kinematics", []]]))
    return n, reply


def test_batch_answers_each_item_with_its_result_and_busy_time(batch):
    _, reply = batch
    results = reply["ok"]
    assert [len(r) for r in results] == [2, 2, 2, 2] and all(r[1] >= 0 for r in results)
    assert results[0][0] is None and results[1][0]["solid_steps"] > 0
    assert sum(r[1] for r in results) <= reply["busy"]


def test_batch_answers_are_the_participants_own(fresh_sock, batch):
    _, reply = batch
    alone = ask(fresh_sock, req(5, "probe_values"))["ok"]
    np.testing.assert_array_equal(np.asarray(reply["ok"][2][0]), np.asarray(alone))


@pytest.fixture
def failed_batch(fresh_sock):
    """An initialised participant sent a batch whose second item fails: the reply."""
    sock = fresh_sock
    n = ask(sock, req(3, "interface_size"))["ok"]
    return ask(sock, req(6, "batch", [["advance", [0.002]], ["set_interface_loads", [np.ones((n + 1, 2))]],
                                      ["advance", [0.003]]]))


def test_failing_batch_item_is_named_by_operation_and_index(failed_batch):
    error = failed_batch["error"]
    assert error["code"] == wire.BAD_INPUT and error["op"] == "set_interface_loads"
    assert error["index"] == 1 and "interface" in error["message"]


def test_batch_items_before_the_failing_one_took_effect(fresh_sock, failed_batch):
    steps = ask(fresh_sock, req(7, "advance", 0.002))["ok"]
    assert sum(steps.values()) == 0                     # already at 0.002: the first item had advanced


MALFORMED_BATCHES = [[["handshake", []]], [["initialise", []]], [["advance"]], "advance", [[1, []]]]


@pytest.mark.parametrize("items", MALFORMED_BATCHES, ids=repr)
def test_malformed_batch_is_a_bad_message(sock, raw, items):
    _initialised(sock, raw)
    reply = ask(sock, req(8, "batch", items))
    assert reply["error"]["code"] == wire.BAD_MESSAGE and "batch" in reply["error"]["message"], items


def test_service_keeps_serving_after_bad_batches(sock, raw):
    _initialised(sock, raw)
    for seq, items in enumerate(MALFORMED_BATCHES, start=8):
        ask(sock, req(seq, "batch", items))
    assert "ok" in ask(sock, req(20, "advance", 0.004))   # still serving


@pytest.mark.parametrize("values, expected", [(1 + 1j, "complex values"), (np.nan, "non-finite value in row 0"),
                                              (np.inf, "non-finite value in row 0")])
def test_loads_nobody_can_take_are_refused_by_their_values(sock, raw, values, expected):
    # checked before the count (the plate alone has no interface particles): the values alone are refused
    _initialised(sock, raw)
    reply = ask(sock, req(41, "set_interface_loads", np.ones((4, 2)) * values))
    assert reply["error"]["code"] == wire.BAD_INPUT and expected in reply["error"]["message"], reply


def test_an_advance_outside_the_run_names_the_cases_end_time(sock, raw):
    _initialised(sock, raw)
    message = ask(sock, req(42, "advance", 1e4))["error"]["message"]
    assert "t = 10000 s lies outside the case's run, 0 to" in message and "case.end_time" in message
