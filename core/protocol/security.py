"""CurveZMQ on the service connections: every message authenticated and encrypted, and only allowed clients heard.

A service holds a server key pair and a set of allowed client public keys; pyzmq's ZAP authenticator (a thread
of the service's context) admits a connection only if its client key is one of them. A client without an
allowed key completes no handshake: it gets no answer and changes nothing.

Keys:
- services that `sphfsi run` launches: a fresh server and client key pair per run (ephemeral()), handed to the
  child in its environment (SERVER_SECRET_ENV, ALLOWED_ENV: never on the command line, where `ps` shows it);
- services started by hand: `sphfsi keys generate DIR` writes server.key / server.key_secret and client.key /
  client.key_secret (zmq.auth's certificate files); `serve --curve-secret DIR/server.key_secret --allow
  DIR/client.key` and `run --curve DIR` (the client's secret and the server's public key) use them.

Binding a non-loopback address without CURVE is refused unless the operator says --insecure (check_bind).
"""
import ipaddress
import os
from dataclasses import dataclass
from pathlib import Path

import zmq
import zmq.auth
from zmq.auth.thread import ThreadAuthenticator

SERVER_SECRET_ENV = "SPHFSI_CURVE_SERVER_SECRET"   # z85 server secret key of a launched service
ALLOWED_ENV = "SPHFSI_CURVE_ALLOWED"               # z85 client public keys it admits, comma-separated


class KeyError_(ValueError):
    """A key file or key that cannot be used (names it)."""


@dataclass(frozen=True)
class ServerKeys:
    public: bytes
    secret: bytes
    allowed: frozenset


@dataclass(frozen=True)
class ClientKeys:
    public: bytes
    secret: bytes
    server_public: bytes


def ephemeral() -> tuple[ServerKeys, ClientKeys]:
    """A server and a client key pair for one launched service, the client allowed."""
    server_public, server_secret = zmq.curve_keypair()
    client_public, client_secret = zmq.curve_keypair()
    return (ServerKeys(server_public, server_secret, frozenset({client_public})),
            ClientKeys(client_public, client_secret, server_public))


def to_environment(keys: ServerKeys) -> dict:
    return {SERVER_SECRET_ENV: keys.secret.decode(), ALLOWED_ENV: ",".join(k.decode() for k in keys.allowed)}


def from_environment(environ=os.environ) -> ServerKeys | None:
    """The server keys a launcher handed over (removed from the environment once read), or None."""
    secret = environ.pop(SERVER_SECRET_ENV, None)
    allowed = environ.pop(ALLOWED_ENV, None)
    if secret is None:
        return None
    try:
        public = zmq.curve_public(secret.encode())
    except (zmq.ZMQError, ValueError):
        raise KeyError_(f"{SERVER_SECRET_ENV}: not a CurveZMQ secret key (40 z85 characters)") from None
    return ServerKeys(public, secret.encode(), frozenset(k.encode() for k in (allowed or "").split(",") if k))


def _load(path, secret: bool) -> tuple[bytes, bytes | None]:
    path = Path(path)
    try:
        public, secret_key = zmq.auth.load_certificate(path)
    except (OSError, ValueError) as e:
        raise KeyError_(f"{path}: not a readable CurveZMQ key file ({e})") from None
    if secret and secret_key is None:
        raise KeyError_(f"{path}: holds no secret key (give the .key_secret file)")
    return public, secret_key


def load_server(secret_file, allow_files) -> ServerKeys:
    public, secret = _load(secret_file, True)
    allowed = frozenset(_load(f, False)[0] for f in allow_files)
    if not allowed:
        raise KeyError_("--curve-secret needs at least one --allow CLIENT_PUBLIC_KEY_FILE")
    return ServerKeys(public, secret, allowed)


def load_client(directory) -> ClientKeys:
    """The client's keys from a directory `sphfsi keys generate` wrote (client.key_secret, server.key)."""
    directory = Path(directory)
    public, secret = _load(directory / "client.key_secret", True)
    server_public, _ = _load(directory / "server.key", False)
    return ClientKeys(public, secret, server_public)


def generate(directory) -> list[Path]:
    """Write a server and a client certificate pair into `directory` (created; secret files mode 0600)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name in ("server", "client"):
        public, secret = zmq.auth.create_certificates(directory, name)
        os.chmod(secret, 0o600)
        written += [Path(public), Path(secret)]
    return written


class _Allowed:
    def __init__(self, keys: frozenset):
        self.keys = keys

    def callback(self, domain, z85_key: bytes) -> bool:
        return z85_key in self.keys


class ServerGuard:
    """The ZAP authenticator of a service's context, admitting the allowed client keys; apply(socket) makes a
    socket a CURVE server with the service's keys (before it binds)."""

    def __init__(self, context: zmq.Context, keys: ServerKeys):
        self.keys = keys
        self.auth = ThreadAuthenticator(context)
        self.auth.start()
        self.auth.configure_curve_callback("*", credentials_provider=_Allowed(keys.allowed))

    def apply(self, sock: zmq.Socket) -> None:
        sock.curve_secretkey = self.keys.secret
        sock.curve_publickey = self.keys.public
        sock.curve_server = True

    def stop(self) -> None:
        self.auth.stop()


def client_options(keys: ClientKeys):
    """A callable setting CURVE client options on a socket (before it connects)."""
    def apply(sock: zmq.Socket) -> None:
        sock.curve_secretkey = keys.secret
        sock.curve_publickey = keys.public
        sock.curve_serverkey = keys.server_public
    return apply


def is_loopback(endpoint: str) -> bool:
    """True for endpoints only this host can reach: tcp on a loopback address or localhost, ipc, inproc."""
    scheme, _, rest = endpoint.partition("://")
    if scheme in ("ipc", "inproc"):
        return True
    host = rest.rsplit(":", 1)[0].strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False   # an interface name, '*', a host name: reachable from elsewhere


def check_bind(endpoint: str, secured: bool, insecure: bool) -> str | None:
    """None if binding `endpoint` is acceptable; else why not (a non-loopback address without CURVE)."""
    if secured or is_loopback(endpoint):
        return None
    if insecure:
        return None
    return (f"{endpoint} is reachable from other hosts and no CURVE keys are given: anyone who can reach it could "
            f"drive the participant. Give --curve-secret and --allow (sphfsi keys generate DIR), or --insecure "
            f"to serve it unauthenticated anyway")
