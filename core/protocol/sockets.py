"""ZeroMQ socket options both ends of a service connection use, and where a service's heartbeats go.

No ZMTP heartbeats: liveness is the protocol's own `heartbeat` (a thread on each side, docs/protocol.md), which
tells a stopped or hung service from a busy one and lets a paused coupler keep its run. ZMTP's would close a
connection after its timeout whichever side was paused, and report it only as a lost connection.
"""
import zmq

from .security import SERVICE_PROPERTY

# [bytes] the largest message a service takes unless told otherwise (its launcher sizes it from the case): a
# case file is at most 1 MB, an interface array of 100 000 points 1.6 MB
DEFAULT_MAX_MESSAGE_BYTES = 64 * 1024 * 1024


def set_socket_options(sock: zmq.Socket, max_message_bytes: int | None = None) -> None:
    """LINGER 0 (a closed socket drops what it could not send) and, for a receiving service, ZMQ_MAXMSGSIZE: a
    peer sending a larger message is disconnected by libzmq before the message is held in memory."""
    sock.setsockopt(zmq.LINGER, 0)
    if max_message_bytes is not None:
        sock.setsockopt(zmq.MAXMSGSIZE, int(max_message_bytes))


# [ms] how long a connection may take to complete its ZMTP (and PLAIN or CURVE) handshake: a peer that opens a
# connection and says nothing is dropped after this, not after libzmq's default 30 s
HANDSHAKE_INTERVAL_MS = 3000


def set_service_socket_options(sock: zmq.Socket, identity: str, max_message_bytes: int | None = None) -> None:
    """A service socket's options: set_socket_options's, a short handshake interval, and the service's own id as
    connection metadata (security.SERVICE_PROPERTY) on every reply it sends."""
    set_socket_options(sock, max_message_bytes)
    sock.setsockopt(zmq.HANDSHAKE_IVL, HANDSHAKE_INTERVAL_MS)
    sock.setsockopt(zmq.METADATA, f"{SERVICE_PROPERTY}:{identity}".encode())


def endpoint_problem(endpoint: str, bind: bool = False) -> str | None:
    """Why `endpoint` is not an address a service can be reached at (bind: be served at), or None: tcp://HOST:PORT
    with PORT 1 to 65535 (bind: HOST may be * for every interface), or ipc://PATH."""
    scheme, sep, rest = endpoint.partition("://")
    if not sep or scheme not in ("tcp", "ipc"):
        return f"{endpoint!r} is not an endpoint: expected tcp://HOST:PORT or ipc://PATH"
    if scheme == "ipc":
        return None if rest.strip() else f"{endpoint!r}: ipc:// needs a path"
    host, colon, port = rest.rpartition(":")
    if not colon or not host or any(c.isspace() for c in rest):
        return f"{endpoint!r}: expected tcp://HOST:PORT"
    if host == "*" and not bind:
        return f"{endpoint!r}: * is an address to serve at, not one to connect to: give the host"
    if not port.isdigit() or not 0 < int(port) < 65536:
        return f"{endpoint!r}: port {port!r} is not 1 to 65535"
    return None


# [bytes] a heartbeat request is a few dozen bytes: a peer sending more to the heartbeat endpoint is disconnected
HEARTBEAT_MAX_MESSAGE_BYTES = 4096


def heartbeat_bind_address(endpoint: str, port: int | None = None) -> str:
    """Where a service serving `endpoint` binds its heartbeat socket: the same host on `port`, or on a port the
    system picks (tcp), or the same path with `.heartbeat` added (ipc; `port` must be None)."""
    scheme, _, rest = endpoint.partition("://")
    if port is not None and (scheme != "tcp" or not 0 < port < 65536):
        raise ValueError(f"a heartbeat port ({port}) needs a tcp endpoint and 1 to 65535, got {endpoint!r}")
    if scheme == "tcp":
        return f"tcp://{rest.rsplit(':', 1)[0]}:{'*' if port is None else port}"
    if scheme == "ipc":
        return f"ipc://{rest}.heartbeat"
    raise ValueError(f"no heartbeat address for endpoint {endpoint!r} (tcp:// or ipc:// only)")


def heartbeat_address(endpoint: str, bound: str) -> str:
    """The address a client that reached a service at `endpoint` sends heartbeats to, from the heartbeat
    endpoint the service reports it bound (`bound`): for tcp the client's own host for the service (the service
    may have bound a wildcard address) with the bound port."""
    scheme, _, rest = endpoint.partition("://")
    b_scheme, _, b_rest = bound.partition("://")
    if scheme != b_scheme:
        raise ValueError(f"heartbeat endpoint {bound!r} does not match the service's {endpoint!r}")
    if scheme == "tcp":
        port = b_rest.rsplit(":", 1)[-1]
        if not port.isdigit() or not 0 < int(port) < 65536:
            raise ValueError(f"heartbeat endpoint {bound!r}: no port")
        return f"tcp://{rest.rsplit(':', 1)[0]}:{port}"
    return heartbeat_bind_address(endpoint)   # ipc: the path is the client's own to derive
