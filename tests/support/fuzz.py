"""Malformed and hostile messages for a participant service, generated from a seed (the fuzz tests)."""
import random

import msgpack
import numpy as np

from sphfsi.core.protocol import wire
from sphfsi.core.protocol.contract import OPERATIONS

OPS = [*OPERATIONS, *wire.CONTROL_OPERATIONS, "", "x" * 300, "__init__", "__class__", "exec", "advance\x00"]
# operations whose well-formed call would change the participant or end the service: the fuzzer only ever sends
# them malformed
GUARDED = {"advance", "save", "restore", "set_state", "set_interface_loads", "set_interface_kinematics",
           "initialise", "shutdown"}


def _value(rng: random.Random, depth: int = 0):
    kind = rng.randrange(12 if depth < 4 else 8)
    if kind == 0:
        return None
    if kind == 1:
        return rng.choice([True, False])
    if kind == 2:
        return rng.choice([0, -1, 1, 2 ** 63 - 1, -2 ** 63, rng.randrange(-1000, 1000)])
    if kind == 3:
        return rng.choice([0.0, -0.0, 1e308, -1e-308, float("nan"), float("inf"), float("-inf"), rng.random()])
    if kind == 4:
        return "".join(chr(rng.randrange(32, 0x2FFF)) for _ in range(rng.randrange(20)))
    if kind == 5:
        return rng.randbytes(rng.randrange(40))
    if kind == 6:
        shape = rng.choice([(0, 2), (3, 2), (2, 3), (5,), (), (1, 1, 2), (4, 2)])
        dtype = rng.choice(["<f8", "<f4", "<i8", "|b1", "<c16", "|u1", ">f8"])
        array = np.zeros(shape, dtype=dtype)
        if dtype in ("<f8", ">f8") and rng.random() < 0.3:
            array[...] = np.nan
        return array
    if kind == 7:
        return msgpack.ExtType(rng.choice([1, 2, 7, 127, 0]), rng.randbytes(rng.randrange(30)))
    if kind in (8, 9):
        return [_value(rng, depth + 1) for _ in range(rng.randrange(6))]
    return {rng.choice(["protocol", "type", "seq", "op", "args", "ok", "k", ""]): _value(rng, depth + 1)
            for _ in range(rng.randrange(6))}


def _array_ext(rng: random.Random) -> msgpack.ExtType:
    """An array extension that lies: a shape far larger than its bytes, a negative or absurd shape, an object or
    structured dtype, a header that is not [dtype, shape, raw]."""
    header = rng.choice([
        ["<f8", [10 ** 12, 2], b"\x00" * 16],
        ["<f8", [-1, 2], b""],
        ["|O", [1], b"\x00" * 8],
        ["V8", [1], b"\x00" * 8],
        [[("a", "<f8")], [1], b"\x00" * 8],
        ["<f8", [2 ** 62, 2 ** 62], b""],
        ["<f8", "shape", b""],
        ["<f8", [1.5, 2], b"\x00" * 24],
        "not a list",
        ["<U4", [1], b"abcd"],
        ["<M8[s]", [1], b"\x00" * 8],
    ])
    return msgpack.ExtType(wire.ARRAY_EXT, msgpack.packb(header, use_bin_type=True))


def _deep(rng: random.Random) -> bytes:
    depth = rng.choice([200, 5000, 100000])
    return b"\x91" * depth + b"\xc0"   # fixarray of 1, nested `depth` times


def _malformed_call(rng: random.Random, seq: int) -> bytes:
    """A real operation with wrong arguments: never well formed for those that change state or end the service."""
    op = rng.choice(sorted(GUARDED | set(OPERATIONS)))
    want = len(OPERATIONS[op].args) if op in OPERATIONS else 0
    args = [_value(rng) for _ in range(rng.choice([want + 1, max(want - 1, 0), want]))]
    if op in GUARDED:   # a wrong argument where one is taken, one too many where none is
        bad = rng.choice([_array_ext(rng), "t", None, float("nan"), 1e300, -5.0, [1, 2], np.zeros((3, 3)),
                          np.array([[1 + 2j, 0]]), {"positions": 1}])
        if op == "initialise":
            args = rng.choice([[bad], [bad, "x.toml"], ["x.toml", {}], []])
        elif want == 0:
            args = [bad, *args]
        elif len(args) == want:
            args[0] = bad
    return _packed(seq, op, args)


def message(rng: random.Random, seq: int) -> list[bytes]:
    """One hostile message (a list of frames; most are one frame)."""
    kind = rng.randrange(10)
    if kind == 0:
        return [rng.randbytes(rng.randrange(1, 400))]
    if kind == 1:
        return [_deep(rng)]
    if kind == 2:   # a well-formed header with fields of the wrong type
        msg = {"protocol": rng.choice([wire.PROTOCOL_VERSION, "1", 1.0, None, 99, -1]),
               "type": rng.choice(["request", "reply", "", None, 1]),
               "seq": rng.choice([seq, -seq, "1", None, 2 ** 64 - 1, 1.5]),
               "op": rng.choice([*(op for op in OPS if op not in GUARDED), None, 7, ["advance"]]),
               "args": rng.choice([[], None, {}, "x", [_value(rng)]])}
        for key in rng.sample(list(msg), rng.randrange(3)):
            del msg[key]
        return [msgpack.packb(msg, use_bin_type=True, default=_default)]
    if kind == 3:
        return [_malformed_call(rng, seq)]
    if kind == 4:   # an array extension that lies, as an argument
        return [_packed(seq, rng.choice(["set_interface_loads", "set_state", "advance"]), [_array_ext(rng)])]
    if kind == 5:   # batches: too long, nested, carrying control operations or malformed items
        items = rng.choice([
            [["probe_values", []]] * rng.choice([65, 1000]),
            [["batch", [[]]]],
            [["initialise", [{}, "x"]]],
            [["shutdown", []]],
            [["advance", ["x"]]],
            ["probe_values"],
            [[1, []]],
            [["probe_values", []], ["set_interface_loads", [np.zeros((1, 3))]]],
        ])
        return [_packed(seq, "batch", [items])]
    if kind == 6:   # initialise with a case that is not one
        case = rng.choice([{}, {"case": "x"}, {"case": {"name": 1}}, [1, 2], _value(rng),
                           {"case": {"name": "a", "end_time": float("inf")}}, {"solid": {"blocks": [[]] * 50}}])
        return [_packed(seq, "initialise", [case, rng.choice(["x.toml", 1, None])])]
    if kind == 7:   # several frames
        return [wire.encode_request(seq, "handshake") for _ in range(rng.randrange(2, 5))]
    if kind == 8:   # a heartbeat that lies
        return [_packed(seq, "heartbeat", rng.choice([[float("nan")], [0.0, 1.0], [1.0, 1e300], ["1"], [1, 2, 3],
                                                      [-1.0, 5.0], [_value(rng)]]))]
    return [msgpack.packb(_value(rng), use_bin_type=True, default=_default)]


def _default(obj):
    if isinstance(obj, (np.ndarray, np.generic)):
        return wire._default(obj)
    raise TypeError(type(obj))


def _packed(seq, op, args) -> bytes:
    msg = {"protocol": wire.PROTOCOL_VERSION, "type": "request", "seq": seq, "op": op, "args": args}
    return msgpack.packb(msg, use_bin_type=True, default=_default)
