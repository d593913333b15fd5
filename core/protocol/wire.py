"""Wire format of the coupler <-> participant-service messages (ZeroMQ frames holding msgpack).

One message is one ZeroMQ frame: a msgpack map. Requests and replies share three header fields:

    protocol  int   PROTOCOL_VERSION of the sender
    type      str   "request" or "reply"
    seq       int   request sequence number, chosen by the client; a reply echoes it (nil if the request it
                    answers could not be decoded far enough to read it)

A request adds `op` (str, the operation name) and `args` (list of positional arguments). A reply adds exactly
one of `ok` (the operation's result) or `error` (a map: `code` str, `message` str, and for participant failures
`time` float, the simulated time of the failed state; optionally `exception`, the class name behind the error,
and for a failed item of a batch `op` and `index`, naming it), and optionally `busy` (float: the seconds the
service spent on the request between reading and answering it, so the client can tell the transport's share of
a round trip from the work).

Values: nil, bool, int (64-bit), float, str, bytes, lists and maps as msgpack has them. Tuples travel as lists.
numpy scalars are sent as the Python number they hold. numpy arrays (bool, signed and unsigned integers,
floats, complex; any shape including 0-d and empty; any memory layout) travel as msgpack extension type
ARRAY_EXT = 1 whose data is itself a msgpack array [dtype, shape, raw]: dtype the numpy type string with its
byte order ("<f8", "|b1", "<i8"), shape a list of ints, raw the C-ordered bytes. Nothing is ever pickled.
Decoded arrays are writable copies. The participant operations and their arguments are the contract's
(contract.OPERATIONS); docs/protocol.md describes them.

Encoding an unsupported value and decoding anything malformed both raise WireError (and nothing else);
WireError.code is one of the error codes below, WireError.seq the request's sequence number when it was read.
"""
import threading
from dataclasses import dataclass, field
from typing import Any

import msgpack
import numpy as np

PROTOCOL_VERSION = 1
ARRAY_EXT = 1

REQUEST = "request"
REPLY = "reply"

# error codes carried in error replies
BAD_MESSAGE = "bad_message"                # undecodable, wrong header, missing or mistyped fields or arguments
VERSION_MISMATCH = "version_mismatch"      # the request's protocol version is not the service's
UNKNOWN_OPERATION = "unknown_operation"    # not an operation of the protocol, or one this participant lacks
NOT_SUPPORTED = "not_supported"            # the participant has the operation but refuses it (NotImplementedError)
NOT_INITIALISED = "not_initialised"        # a participant operation before a successful initialise
BAD_INPUT = "bad_input"                    # CaseError / ValueError: the case or an argument cannot be used
PARTICIPANT_FAILURE = "participant_failure"  # ParticipantFailure: the participant became unstable (has `time`)
INTERNAL = "internal"                      # anything else raised inside the service (exception text)
BUSY = "busy"                              # too many requests already waiting for the service (flood guard)
ALREADY_INITIALISED = "already_initialised"  # a second initialise: a service serves one run
ERROR_CODES = (BAD_MESSAGE, VERSION_MISMATCH, UNKNOWN_OPERATION, NOT_SUPPORTED, NOT_INITIALISED, BAD_INPUT,
               PARTICIPANT_FAILURE, INTERNAL, BUSY, ALREADY_INITIALISED)

_ARRAY_KINDS = "biufc"

# Service operations: handshake (no arguments), initialise (args: raw case dict, source name; it builds the
# participant, then calls its initialise()), shutdown (no arguments; the service exits after replying), batch
# (one argument: a list of [op, args] participant requests, run in order in one round trip; the result is the
# list of [result, busy] of each; the first failing item ends the batch with its error, which names it by
# `op` and `index`), heartbeat (optional arguments: the coupler's heartbeat interval and how long the service may
# go without word from it, in seconds; answered at once, also while the participant computes, with what the
# service is doing: `state` "idle" or "working", `op` the participant operation in progress, `for` its seconds
# so far, `served` the requests answered, `pid`).
CONTROL_OPERATIONS = ("handshake", "initialise", "shutdown", "batch", "heartbeat")
MAX_BATCH_ITEMS = 64   # the coupler's batches hold at most a handful; more is a flood, refused


class WireError(Exception):
    """A message that cannot be encoded or decoded. `code` is an error code (bad_message, version_mismatch),
    `seq` the sequence number of the request when it could be read, else None."""

    def __init__(self, message: str, code: str = BAD_MESSAGE, seq: int | None = None, version: int | None = None):
        super().__init__(message)
        self.code = code
        self.seq = seq
        self.version = version  # for version_mismatch: the protocol version the message carried


# ---------------------------------------------------------------------------------------------------- values
def _default(obj):
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind not in _ARRAY_KINDS or obj.dtype.fields is not None:
            raise TypeError(f"numpy arrays of dtype {obj.dtype} cannot be sent (numeric and bool only)")
        # tobytes() gives the C-ordered bytes whatever the layout (views, Fortran order, 0-d)
        return msgpack.ExtType(ARRAY_EXT, _packers()[1].pack([obj.dtype.str, list(obj.shape),
                                                               obj.tobytes(order="C")]))
    if isinstance(obj, np.generic):
        value = obj.item()
        if isinstance(value, (bool, int, float, str, bytes)):
            return value
        raise TypeError(f"numpy scalar of type {type(obj).__name__} cannot be sent")
    raise TypeError(f"values of type {type(obj).__name__} cannot be sent")


def _ext_hook(code: int, data: bytes):
    if code != ARRAY_EXT:
        raise ValueError(f"unknown msgpack extension type {code}")
    header = msgpack.unpackb(data, raw=False)
    if not (isinstance(header, list) and len(header) == 3):
        raise ValueError("array extension: expected [dtype, shape, bytes]")
    dtype_str, shape, raw = header
    if not isinstance(dtype_str, str) or not isinstance(raw, bytes) or not isinstance(shape, list):
        raise ValueError("array extension: expected [dtype str, shape list, bytes]")
    dtype = np.dtype(dtype_str)
    if dtype.kind not in _ARRAY_KINDS or dtype.fields is not None:
        raise ValueError(f"array extension: dtype {dtype_str!r} not allowed")
    if not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in shape):
        raise ValueError(f"array extension: bad shape {shape!r}")
    count = 1
    for s in shape:
        count *= s
    if count * dtype.itemsize != len(raw):
        raise ValueError(f"array extension: {len(raw)} bytes for shape {shape} of {dtype_str}")
    return np.frombuffer(raw, dtype=dtype).reshape(shape).copy()


_local = threading.local()


def _packers() -> tuple:
    """This thread's (message packer, array-header packer). msgpack.packb makes a Packer, and with it a 256 KiB
    buffer, per call: outside a process that keeps freed memory (core/allocation.py) each is an mmap and its
    page faults, 102 us for a message of two (410, 2) arrays against 30 us from a kept Packer. A Packer is not
    thread-safe (the coupler's heartbeat threads encode too), hence one pair per thread; the array's header
    has a packer of its own, as it is packed from inside the message packer's call. A Packer resets its buffer
    after each message and after a failed one."""
    packers = getattr(_local, "packers", None)
    if packers is None:
        packers = _local.packers = (msgpack.Packer(default=_default, use_bin_type=True),
                                    msgpack.Packer(use_bin_type=True))
    return packers


def encode(obj: Any) -> bytes:
    """Any value made of the types listed in the module docstring -> bytes. Raises WireError."""
    try:
        return _packers()[0].pack(obj)
    except WireError:
        raise
    except Exception as e:  # TypeError, OverflowError, ValueError from msgpack or _default
        raise WireError(f"cannot encode: {e}") from None


def decode(data: bytes) -> Any:
    """bytes -> value (arrays as numpy arrays, tuples as lists). Raises WireError only."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise WireError(f"cannot decode a {type(data).__name__}")
    try:
        return msgpack.unpackb(data, raw=False, ext_hook=_ext_hook, strict_map_key=False)
    except Exception as e:  # ExtraData, FormatError, StackError, UnicodeDecodeError, ValueError, TypeError...
        raise WireError(f"undecodable message ({type(e).__name__}{f': {e}' if str(e) else ''})") from None


# -------------------------------------------------------------------------------------------------- messages
@dataclass
class Request:
    seq: int
    op: str
    args: list = field(default_factory=list)


@dataclass
class Reply:
    seq: int | None
    ok: bool
    result: Any = None         # the result when ok
    error: dict | None = None  # {code, message, [time], [exception]} when not ok
    busy: float | None = None  # [s] the service's time on the request, when it says


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def encode_request(seq: int, op: str, args=(), protocol: int | None = None) -> bytes:
    protocol = PROTOCOL_VERSION if protocol is None else protocol
    return encode({"protocol": protocol, "type": REQUEST, "seq": seq, "op": op, "args": list(args)})


def encode_reply(seq: int | None, result: Any = None, busy: float | None = None) -> bytes:
    msg = {"protocol": PROTOCOL_VERSION, "type": REPLY, "seq": seq, "ok": result}
    if busy is not None:
        msg["busy"] = float(busy)
    return encode(msg)


def encode_error(seq: int | None, code: str, message: str, time: float | None = None,
                 exception: str | None = None, op: str | None = None, index: int | None = None,
                 done: list | None = None) -> bytes:
    error = {"code": code, "message": str(message)}
    if time is not None:
        error["time"] = float(time)
    if exception is not None:
        error["exception"] = exception
    if op is not None:   # a batch's failing item: its operation and position
        error["op"] = op
        error["index"] = int(index)
        error["done"] = list(done or [])   # [result, busy] of the items before it, which took effect
    return encode({"protocol": PROTOCOL_VERSION, "type": REPLY, "seq": seq, "error": error})


def _header(data: bytes, kind: str) -> tuple[dict, int | None]:
    msg = decode(data)
    if not isinstance(msg, dict):
        raise WireError(f"a message must be a map, got {type(msg).__name__}")
    seq = msg.get("seq")
    seq = seq if _is_int(seq) else None
    version = msg.get("protocol")
    if not _is_int(version):
        raise WireError("missing or non-integer field 'protocol'", seq=seq)
    if version != PROTOCOL_VERSION:
        raise WireError(f"protocol version {version} not supported (this side speaks {PROTOCOL_VERSION})",
                        VERSION_MISMATCH, seq, version)
    if msg.get("type") != kind:
        raise WireError(f"field 'type' must be {kind!r}, got {msg.get('type')!r}", seq=seq)
    if seq is None and not (kind == REPLY and "seq" in msg and msg["seq"] is None):
        raise WireError("missing or non-integer field 'seq'")
    return msg, seq


def decode_request(data: bytes) -> Request:
    """Checks the header (version first, so that any other version gets version_mismatch), op and args."""
    msg, seq = _header(data, REQUEST)
    op = msg.get("op")
    if not isinstance(op, str) or not op:
        raise WireError("missing or non-string field 'op'", seq=seq)
    args = msg.get("args", [])
    if not isinstance(args, list):
        raise WireError("field 'args' must be a list", seq=seq)
    return Request(seq, op, args)


def decode_reply(data: bytes) -> Reply:
    msg, seq = _header(data, REPLY)
    if ("ok" in msg) == ("error" in msg):
        raise WireError("a reply holds exactly one of 'ok' and 'error'", seq=seq)
    busy = msg.get("busy")
    if busy is not None and (isinstance(busy, bool) or not isinstance(busy, (int, float))):
        raise WireError("field 'busy' must be a number", seq=seq)
    if "ok" in msg:
        return Reply(seq, True, result=msg["ok"], busy=busy)
    error = msg["error"]
    if not (isinstance(error, dict) and isinstance(error.get("code"), str)
            and isinstance(error.get("message"), str)):
        raise WireError("field 'error' must be a map with string 'code' and 'message'", seq=seq)
    if "time" in error and not isinstance(error["time"], (int, float)):
        raise WireError("field 'error.time' must be a number", seq=seq)
    return Reply(seq, False, error=error)
