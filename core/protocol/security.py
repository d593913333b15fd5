"""Who may speak to a service: only clients holding the run's credentials complete a connection.

pyzmq's ZAP authenticator (a thread of the service's context) admits a connection only with the right
credentials; a client without them completes no handshake: it gets no answer and changes nothing. Two kinds:
- a per-launch password (ZAP PLAIN) for the services `sphfsi run` launches on this host's loopback: the
  password authenticates the connection and the traffic then goes unencrypted. Only root can read loopback
  traffic, and root can read the processes' memory too, so encryption there protected nothing more, while it
  cost most of a large message's round trip (benchmarks/round_trip.py: 66 KB each way 0.35 ms with CurveZMQ
  against 0.14 ms with the password, 264 KB 1.02 against 0.22 ms). The password reaches the child in its
  environment (PASSWORD_ENV), as the keys did;
- CurveZMQ (every message authenticated and encrypted) for services started by hand, which may be on other
  hosts: a server key pair and a set of allowed client public keys. `sphfsi keys generate DIR` writes
  server.key / server.key_secret and client.key / client.key_secret (zmq.auth's certificate files); `serve
  --curve-secret DIR/server.key_secret --allow DIR/client.key` and `run --curve DIR` (the client's secret and
  the server's public key) use them. A launched service bound elsewhere than the loopback gets fresh CurveZMQ
  keys (ephemeral()), handed over in its environment (SERVER_SECRET_ENV, ALLOWED_ENV).
Credentials never travel on a command line, where `ps` shows them.

Binding a non-loopback address without CURVE is refused unless the operator says --insecure (check_bind).
"""
import ipaddress
import os
import secrets
from dataclasses import dataclass
from pathlib import Path

import zmq
import zmq.auth
from zmq.auth.thread import ThreadAuthenticator

SERVER_SECRET_ENV = "SPHFSI_CURVE_SERVER_SECRET"   # z85 server secret key of a launched service
ALLOWED_ENV = "SPHFSI_CURVE_ALLOWED"               # z85 client public keys it admits, comma-separated
PASSWORD_ENV = "SPHFSI_SERVICE_PASSWORD"           # the ZAP PLAIN password of a service launched on loopback
PLAIN_USER = b"sphfsi-coupler"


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


@dataclass(frozen=True)
class Password:
    """ZAP PLAIN credentials, the same object on both ends (the service's and the coupler's)."""
    password: bytes

    def __repr__(self) -> str:   # never printed in a log or a traceback
        return "Password(<hidden>)"


def ephemeral_password() -> Password:
    """A fresh password for one launched service (256 random bits)."""
    return Password(secrets.token_urlsafe(32).encode())


def ephemeral() -> tuple[ServerKeys, ClientKeys]:
    """A server and a client key pair for one launched service, the client allowed."""
    server_public, server_secret = zmq.curve_keypair()
    client_public, client_secret = zmq.curve_keypair()
    return (ServerKeys(server_public, server_secret, frozenset({client_public})),
            ClientKeys(client_public, client_secret, server_public))


def to_environment(keys: ServerKeys | Password) -> dict:
    if isinstance(keys, Password):
        return {PASSWORD_ENV: keys.password.decode()}
    return {SERVER_SECRET_ENV: keys.secret.decode(), ALLOWED_ENV: ",".join(k.decode() for k in keys.allowed)}


def from_environment(environ=os.environ) -> ServerKeys | Password | None:
    """The credentials a launcher handed over (removed from the environment once read), or None."""
    password = environ.pop(PASSWORD_ENV, None)
    secret = environ.pop(SERVER_SECRET_ENV, None)
    allowed = environ.pop(ALLOWED_ENV, None)
    if password is not None:
        if secret is not None:
            raise KeyError_(f"{PASSWORD_ENV} and {SERVER_SECRET_ENV} are both set: give one")
        if len(password) < 16:
            raise KeyError_(f"{PASSWORD_ENV}: {len(password)} characters, too short to guard a service "
                            f"(at least 16)")
        return Password(password.encode())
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
    """The ZAP authenticator of a service's context, admitting the run's password or the allowed client keys;
    apply(socket) makes a socket a PLAIN or CURVE server with them (before it binds)."""

    def __init__(self, context: zmq.Context, keys: ServerKeys | Password):
        self.keys = keys
        self.auth = ThreadAuthenticator(context)
        self.auth.start()
        if isinstance(keys, Password):
            self.auth.configure_plain("*", {PLAIN_USER.decode(): keys.password.decode()})
        else:
            self.auth.configure_curve_callback("*", credentials_provider=_Allowed(keys.allowed))

    def apply(self, sock: zmq.Socket) -> None:
        if isinstance(self.keys, Password):
            sock.plain_server = True
            return
        sock.curve_secretkey = self.keys.secret
        sock.curve_publickey = self.keys.public
        sock.curve_server = True

    def stop(self) -> None:
        self.auth.stop()


def client_options(keys: ClientKeys | Password):
    """A callable setting a client's PLAIN or CURVE options on a socket (before it connects)."""
    if isinstance(keys, Password):
        def apply_password(sock: zmq.Socket) -> None:
            sock.plain_username = PLAIN_USER
            sock.plain_password = keys.password
        return apply_password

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
