"""Talking to a participant service as the service tests do: raw ZeroMQ requests, and waiting for a process to
end."""
import time

import zmq

from sphfsi.core.protocol import wire
from sphfsi.core.protocol.service import process_alive
from support import paths

PLATE = str(paths.PLATE)
FAST = ["numerics.dx=0.005", "case.end_time=0.01"]


def raw_socket(endpoint, secure=None):
    """A REQ socket to the endpoint that waits 20 s at most for a reply; `secure`: the CURVE client options of a
    launched service (ServiceHandle.secure), which answers no one else."""
    sock = zmq.Context.instance().socket(zmq.REQ)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.RCVTIMEO, 20000)
    if secure is not None:
        secure(sock)
    sock.connect(endpoint)
    return sock


def ask(sock, *frames) -> dict:
    """Send the frames, return the decoded reply (which must be a reply of this protocol)."""
    sock.send_multipart(list(frames))
    reply = wire.decode(sock.recv())
    assert reply["protocol"] == wire.PROTOCOL_VERSION and reply["type"] == "reply"
    return reply


def req(seq, op, *args, protocol=None) -> bytes:
    return wire.encode_request(seq, op, args, protocol=protocol)


def gone_within(pid: int, seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if not process_alive(pid):
            return True
        time.sleep(0.05)
    return not process_alive(pid)
