"""Wire format (sphfsi.core.protocol.wire): arrays and nested values round-trip exactly; request, reply and error
headers; anything malformed is a WireError."""
import msgpack
import numpy as np
import pytest

from sphfsi.core.protocol import wire


def _same(a, b):
    assert type(a) is type(b), (a, b)
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape
        assert np.array_equal(a, b, equal_nan=a.dtype.kind in "fc")
        assert b.flags.writeable and b.flags.c_contiguous
    elif isinstance(a, dict):
        assert list(a) == list(b)
        for k in a:
            _same(a[k], b[k])
    elif isinstance(a, list):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            _same(x, y)
    elif isinstance(a, float) and np.isnan(a):
        assert np.isnan(b)
    else:
        assert a == b


@pytest.mark.parametrize("array", [
    np.arange(12, dtype=np.float64).reshape(6, 2) * 0.1,
    np.array([[1.5, -2.0], [np.inf, np.nan]], dtype=np.float32),
    np.arange(-5, 5, dtype=np.int64),
    np.arange(7, dtype=np.int32).reshape(7, 1, 1),
    np.array([0, 255, 7], dtype=np.uint8),
    np.array([True, False, True]),
    np.array([1 + 2j, -3.5j], dtype=np.complex128),
    np.zeros((0, 2)),
    np.zeros((3, 0, 2), dtype=np.int8),
    np.array(3.25),                                      # 0-d
    np.arange(24, dtype=np.float64).reshape(4, 6)[:, ::2],  # non-contiguous view
    np.asfortranarray(np.arange(6.0).reshape(2, 3)),     # Fortran order
    np.arange(4, dtype=">f8"),                           # big-endian
    np.random.default_rng(1).normal(size=(50, 2, 2)),
])
def test_array_round_trip(array):
    back = wire.decode(wire.encode(array))
    assert back.dtype == array.dtype and back.shape == array.shape
    assert np.array_equal(back, array, equal_nan=array.dtype.kind in "fc")
    assert back.flags.writeable
    back[...] = 0  # a writable copy, not a view of the message


def test_nested_structures_and_scalars():
    value = {
        "solid": {"position": np.ones((3, 2)), "clamped": np.array([1, 0, 1], dtype=np.int8)},
        "list": [1, 2.5, "x", None, True, [np.arange(3)], {"k": -1}],
        "tuple": (np.zeros(2), 4),
        "numpy scalars": [np.float64(0.25), np.float32(1.5), np.int64(-7), np.uint16(9), np.bool_(True)],
        "bytes": b"\x00\xff",
        "nan": float("nan"),
        "big": 2 ** 63 - 1,
    }
    back = wire.decode(wire.encode(value))
    expected = dict(value)
    expected["tuple"] = [np.zeros(2), 4]  # tuples travel as lists
    expected["numpy scalars"] = [0.25, 1.5, -7, 9, True]
    _same(expected, back)
    assert all(type(v) in (float, int, bool) for v in back["numpy scalars"])
    assert type(back["numpy scalars"][4]) is bool


def test_request_header():
    msg = wire.decode(wire.encode_request(7, "advance", (0.5,)))
    assert msg == {"protocol": wire.PROTOCOL_VERSION, "type": "request", "seq": 7, "op": "advance", "args": [0.5]}
    assert isinstance(wire.PROTOCOL_VERSION, int)


def test_request_round_trip():
    req = wire.decode_request(wire.encode_request(3, "set_interface_loads", [np.ones((2, 2))]))
    assert (req.seq, req.op) == (3, "set_interface_loads") and np.array_equal(req.args[0], np.ones((2, 2)))


def test_reply_round_trip():
    ok = wire.decode_reply(wire.encode_reply(3, {"a": np.arange(2)}))
    assert ok.ok and ok.seq == 3 and np.array_equal(ok.result["a"], np.arange(2))


def test_reply_header():
    raw = wire.decode(wire.encode_reply(3, None))
    assert raw["protocol"] == wire.PROTOCOL_VERSION and raw["type"] == "reply" and raw["seq"] == 3 and "ok" in raw


def test_reply_carries_the_services_busy_time_when_given():
    timed = wire.decode_reply(wire.encode_reply(5, 1.5, busy=0.25))
    untimed = wire.decode_reply(wire.encode_reply(3, {"a": np.arange(2)}))
    assert timed.ok and timed.result == 1.5 and timed.busy == 0.25 and untimed.busy is None


def test_busy_time_that_is_no_number_is_a_wire_error():
    with pytest.raises(wire.WireError):
        wire.decode_reply(msgpack.packb({"protocol": 1, "type": "reply", "seq": 1, "ok": 1, "busy": "slow"}))


def test_error_reply_carries_code_message_and_time():
    err = wire.decode_reply(wire.encode_error(4, wire.PARTICIPANT_FAILURE, "unstable", time=0.125))
    assert not err.ok and err.error == {"code": "participant_failure", "message": "unstable", "time": 0.125}


def test_error_reply_without_a_sequence_number_or_time():
    err = wire.decode_reply(wire.encode_error(None, wire.BAD_MESSAGE, "garbage"))
    assert err.seq is None and err.error["code"] == "bad_message" and "time" not in err.error


@pytest.mark.parametrize("data", [
    b"", b"\xc1", b"\x92\x01", b"\x81\xa1", b"\xff" * 5 + b"\x00garbage", b"\x01\x02",
    msgpack.packb(msgpack.ExtType(1, b"\x93\xa3<f8\x91\x05\xc4\x03abc")),       # 3 bytes for 5 float64
    msgpack.packb(msgpack.ExtType(1, msgpack.packb(["|O", [1], b"\0" * 8]))),  # object dtype: never
    msgpack.packb(msgpack.ExtType(1, msgpack.packb(["<f8", [-1], b""]))),
    msgpack.packb(msgpack.ExtType(1, msgpack.packb(["nonsense", [1], b"\0"]))),
    msgpack.packb(msgpack.ExtType(9, b"")),                                      # unknown extension
    msgpack.packb({"protocol": 1}) + b"trailing",
    b"\xa2\xff\xfe",                                                              # invalid utf-8 string
    b"\x91" * 100000,                                                             # deep nesting
])
def test_bad_bytes_give_wire_error(data):
    with pytest.raises(wire.WireError) as e:
        wire.decode(data)
    assert e.value.code == wire.BAD_MESSAGE
    with pytest.raises(wire.WireError):
        wire.decode_request(data)
    with pytest.raises(wire.WireError):
        wire.decode_reply(data)


@pytest.mark.parametrize("message, code, seq", [
    ({"type": "request", "seq": 1, "op": "save"}, wire.BAD_MESSAGE, 1),                    # no version
    ({"protocol": 2, "type": "request", "seq": 5, "op": "save"}, wire.VERSION_MISMATCH, 5),
    ({"protocol": 2}, wire.VERSION_MISMATCH, None),  # another version: its other fields are not judged
    ({"protocol": "1", "type": "request", "seq": 1, "op": "save"}, wire.BAD_MESSAGE, 1),
    ({"protocol": 1, "type": "reply", "seq": 1, "op": "save"}, wire.BAD_MESSAGE, 1),
    ({"protocol": 1, "type": "request", "op": "save"}, wire.BAD_MESSAGE, None),
    ({"protocol": 1, "type": "request", "seq": True, "op": "save"}, wire.BAD_MESSAGE, None),
    ({"protocol": 1, "type": "request", "seq": 2}, wire.BAD_MESSAGE, 2),
    ({"protocol": 1, "type": "request", "seq": 2, "op": 3}, wire.BAD_MESSAGE, 2),
    ({"protocol": 1, "type": "request", "seq": 2, "op": "advance", "args": 0.1}, wire.BAD_MESSAGE, 2),
    ([1, 2, 3], wire.BAD_MESSAGE, None),
])
def test_bad_requests(message, code, seq):
    with pytest.raises(wire.WireError) as e:
        wire.decode_request(msgpack.packb(message))
    assert (e.value.code, e.value.seq) == (code, seq)
    if code == wire.VERSION_MISMATCH:
        assert e.value.version == 2


@pytest.mark.parametrize("message", [
    {"protocol": 1, "type": "reply", "seq": 1},
    {"protocol": 1, "type": "reply", "seq": 1, "ok": 1, "error": {"code": "x", "message": "y"}},
    {"protocol": 1, "type": "reply", "seq": 1, "error": "boom"},
    {"protocol": 1, "type": "reply", "seq": 1, "error": {"code": "internal"}},
    {"protocol": 1, "type": "reply", "seq": 1, "error": {"code": "internal", "message": "m", "time": "x"}},
    {"protocol": 1, "type": "reply", "ok": 1},
])
def test_bad_replies(message):
    with pytest.raises(wire.WireError):
        wire.decode_reply(msgpack.packb(message))


@pytest.mark.parametrize("value", [object(), np.array(["a", "b"]), np.array([None]), {1, 2}, 2 ** 70,
                                   np.datetime64("2020-01-01"), np.complex128(1j)])
def test_unencodable_values_give_wire_error(value):
    with pytest.raises(wire.WireError):
        wire.encode({"x": value})


def test_decode_rejects_non_bytes():
    with pytest.raises(wire.WireError):
        wire.decode("a string")


def _reference_bytes(value) -> bytes:
    """The message as msgpack.packb makes it afresh, arrays as the module docstring lays them out."""
    def array(obj):
        return msgpack.ExtType(wire.ARRAY_EXT, msgpack.packb([obj.dtype.str, list(obj.shape), obj.tobytes()],
                                                             use_bin_type=True))
    return msgpack.packb(value, default=array, use_bin_type=True)


def test_a_failed_encoding_leaves_nothing_behind_for_the_next_message():
    # the packers are kept from message to message: a message that fails half-way must not leak into the next
    value = {"x": np.arange(6.0).reshape(3, 2), "n": 3}
    for _ in range(3):
        with pytest.raises(wire.WireError):
            wire.encode({"x": np.arange(4.0), "bad": object()})
        assert wire.encode(value) == _reference_bytes(value)


def test_threads_encoding_at_once_each_get_their_own_message():
    # (the coupler's heartbeat threads encode beside its main thread); threads switched as often as Python can,
    # so that one thread's message is interrupted by another's inside the packer
    import sys
    import threading
    messages = [{"k": k, "a": np.full((50, 2), float(k))} for k in range(8)]
    wrong = []

    def encode_many(msg):
        for _ in range(200):
            if wire.encode(msg) != _reference_bytes(msg):
                wrong.append(msg["k"])
                return

    threads = [threading.Thread(target=encode_many, args=(m,)) for m in messages]
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(interval)
    assert wrong == []
