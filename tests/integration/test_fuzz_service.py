"""A live solid service under 10 000 generated malformed and hostile messages (100 000 behind the validation
marker): it neither crashes nor hangs, never answers bad input with `internal`, answers every valid request
interleaved with them as before, keeps its participant's state, and its resident memory grows by less than 10 %."""
import random
import subprocess
import sys

import numpy as np
import pytest
import zmq

from sphfsi.core.case import load_case
from sphfsi.core.protocol import wire
from sphfsi.coupler.launcher import free_loopback_port

from support.fuzz import message
from support.paths import PLATE

VALID_EVERY = 25
REPLY_WAIT_MS = 10000


def _rss(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:")) * 1024


class Client:
    def __init__(self, endpoint):
        self.endpoint = endpoint
        self.seq = 0
        self._open()

    def _open(self):
        self.sock = zmq.Context.instance().socket(zmq.DEALER)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.connect(self.endpoint)

    def ask(self, frames):
        """Send the frames (as a REQ would: an empty delimiter first); the decoded reply, or raise on a hang."""
        self.sock.send_multipart([b"", *frames])
        assert self.sock.poll(REPLY_WAIT_MS), f"no answer within {REPLY_WAIT_MS} ms to {frames[0][:80]!r}"
        reply = self.sock.recv_multipart()
        assert reply[0] == b"" and len(reply) == 2
        return wire.decode_reply(reply[1])

    def request(self, op, *args):
        self.seq += 1
        return self.ask([wire.encode_request(self.seq, op, list(args))])


def _fuzz(count: int, seed: int):
    endpoint = f"tcp://127.0.0.1:{free_loopback_port()}"
    service = subprocess.Popen([sys.executable, "-m", "sphfsi.solid_service", "--endpoint", endpoint, "--quiet"])
    try:
        client = Client(endpoint)
        _, raw = load_case(PLATE, ["numerics.dx=0.005"])
        assert client.request("initialise", raw, "plate.toml").ok
        assert client.request("advance", 0.002).ok
        expected = {op: client.request(op).result for op in ("probe_values", "interface_size", "interface_kinematics")}
        rng = random.Random(seed)
        codes, internal = {}, []
        rss_start = None
        for i in range(count):
            if i == min(500, count // 10):
                rss_start = _rss(service.pid)
            frames = message(rng, i + 1)
            reply = client.ask(frames)
            assert not reply.ok or frames[0][:1] != b"", "an answer to nothing"
            if not reply.ok:
                codes[reply.error["code"]] = codes.get(reply.error["code"], 0) + 1
                if reply.error["code"] == wire.INTERNAL:
                    internal.append((frames[0][:120], reply.error["message"]))
            if i % VALID_EVERY == 0:
                op = ("probe_values", "interface_size", "interface_kinematics")[(i // VALID_EVERY) % 3]
                got = client.request(op)
                assert got.ok, got.error
                assert _same(got.result, expected[op]), op
        assert service.poll() is None, "the service died"
        growth = _rss(service.pid) / rss_start - 1.0
        return codes, internal, growth
    finally:
        service.kill()
        service.wait()


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(a, b)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b


@pytest.fixture(scope="module")
def fuzzed():
    return _fuzz(10_000, seed=20261218)


def test_no_internal_error_for_bad_input(fuzzed):
    assert fuzzed[1] == []


def test_refusals_are_bad_message_or_bad_input_mostly(fuzzed):
    codes = fuzzed[0]
    assert sum(codes.values()) >= 9_000 and set(codes) <= set(wire.ERROR_CODES)


def test_memory_grows_less_than_10_percent(fuzzed):
    assert fuzzed[2] < 0.10, f"RSS grew {100 * fuzzed[2]:.1f} %"


@pytest.mark.validation
def test_hundred_thousand_messages():
    codes, internal, growth = _fuzz(100_000, seed=7)
    assert internal == [] and growth < 0.10 and sum(codes.values()) >= 90_000


def test_message_over_the_size_limit_is_dropped_before_it_is_held():
    """200 MB at a service that takes at most 1 MiB: libzmq drops the connection (ZMQ_MAXMSGSIZE), the service's
    memory does not follow, and the next client is served."""
    endpoint = f"tcp://127.0.0.1:{free_loopback_port()}"
    service = subprocess.Popen([sys.executable, "-m", "sphfsi.solid_service", "--endpoint", endpoint, "--quiet",
                                "--max-message-bytes", str(1024 * 1024)])
    try:
        client = Client(endpoint)
        assert client.request("handshake").ok
        before = _rss(service.pid)
        client.sock.send_multipart([b"", b"\x00" * (200 * 1024 * 1024)])
        assert not client.sock.poll(3000)   # no answer: the connection was dropped
        assert _rss(service.pid) - before < 20 * 1024 * 1024
        client.sock.close()
        assert Client(endpoint).request("handshake").ok
    finally:
        service.kill()
        service.wait()
