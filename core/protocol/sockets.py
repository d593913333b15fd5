"""ZeroMQ socket options both ends of a service connection use.

No ZMTP heartbeats: liveness is the protocol's own `heartbeat` (a thread on each side, docs/protocol.md), which
tells a stopped or hung service from a busy one and lets a paused coupler keep its run. ZMTP's would close a
connection after its timeout whichever side was paused, and report it only as a lost connection.
"""
import zmq

# [bytes] the largest message a service takes unless told otherwise (its launcher sizes it from the case): a
# case file is at most 1 MB, an interface array of 100 000 points 1.6 MB
DEFAULT_MAX_MESSAGE_BYTES = 64 * 1024 * 1024


def set_socket_options(sock: zmq.Socket, max_message_bytes: int | None = None) -> None:
    """LINGER 0 (a closed socket drops what it could not send) and, for a receiving service, ZMQ_MAXMSGSIZE: a
    peer sending a larger message is disconnected by libzmq before the message is held in memory."""
    sock.setsockopt(zmq.LINGER, 0)
    if max_message_bytes is not None:
        sock.setsockopt(zmq.MAXMSGSIZE, int(max_message_bytes))
