"""Who may speak to a service: only clients holding the run's credentials complete a connection.

pyzmq's ZAP authenticator (a thread of the service's context) admits a connection only with the right
credentials; a client without them completes no handshake: it gets no answer and changes nothing. Two kinds:
- a per-launch password (ZAP PLAIN) for the services `sphfsi run` launches on this host's loopback: the
  password authenticates the connection and the traffic then goes unencrypted. Only root can read loopback
  traffic, and root can read the processes' memory too, so encryption there protected nothing more, while it
  cost most of a large message's round trip (benchmarks/round_trip.py: 66 KB each way 0.35 ms with CurveZMQ
  against 0.14 ms with the password, 264 KB 1.02 against 0.22 ms);
- CurveZMQ (every message authenticated and encrypted) for services started by hand, which may be on other
  hosts: a server key pair and a set of allowed client public keys. `sphfsi keys generate DIR` writes
  server.key / server.key_secret and client.key / client.key_secret (zmq.auth's certificate files); `serve
  --curve-secret DIR/server.key_secret --allow DIR/client.key` and `run --curve DIR` (the client's secret and
  the server's public key) use them. A launched service bound elsewhere than the loopback gets fresh CurveZMQ
  keys (ephemeral()).
A launched service's credentials reach it through an inherited pipe (`--credentials-fd N`, to_text/read_handed):
never on its command line, where `ps` shows them, nor in its environment, which /proc/PID/environ keeps readable
to every process of the user for the process's whole life even after the variable is removed.

One coupler session per service: every client socket carries the coupler's session id as ZMTP connection metadata
(SESSION_PROPERTY, set by client_options); the service's first authenticated handshake binds it to that id and
from then on it answers no message of any other connection (service.py). Each service socket carries a random
id of its own (SERVICE_PROPERTY), so that the coupler can tell that every reply comes from the service it
initialised (coupler/remote.py): a process that took the service's address after it died is told apart.

Binding a non-loopback address without CURVE is refused unless the operator says --insecure (check_bind).
"""
import ipaddress
import json
import os
import secrets
from dataclasses import dataclass
from pathlib import Path

import zmq
import zmq.auth
from zmq.auth.thread import ThreadAuthenticator

PLAIN_USER = b"sphfsi-coupler"
SESSION_PROPERTY = "X-Sphfsi-Session"   # connection metadata: the coupler session a client socket belongs to
SERVICE_PROPERTY = "X-Sphfsi-Service"   # connection metadata: which service process a reply comes from
MAX_HANDED_BYTES = 65536                # credentials handed through a pipe: a few hundred bytes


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


def random_id() -> str:
    """128 random bits as text: a coupler's session id (what binds a service to the coupler that first spoke to
    it), a service's own id on its replies."""
    return secrets.token_hex(16)


new_session = random_id   # a coupler's session id


def to_text(keys: ServerKeys | Password) -> str:
    """The credentials a launcher hands a service through its pipe (one JSON line)."""
    if isinstance(keys, Password):
        return json.dumps({"password": keys.password.decode()})
    return json.dumps({"secret": keys.secret.decode(), "allowed": sorted(k.decode() for k in keys.allowed)})


def from_text(text: str) -> ServerKeys | Password:
    """Credentials handed over by a launcher (to_text's form). Raises KeyError_ naming what is wrong (never the
    secret itself)."""
    try:
        data = json.loads(text)
    except ValueError:
        raise KeyError_("the handed-over credentials are not JSON") from None
    if not isinstance(data, dict) or not data:
        raise KeyError_("the handed-over credentials must be a map with 'password' or 'secret'")
    password, secret, allowed = data.get("password"), data.get("secret"), data.get("allowed", [])
    unknown = sorted(set(data) - {"password", "secret", "allowed"})
    if unknown:
        raise KeyError_(f"the handed-over credentials hold unknown field(s) {', '.join(unknown)}")
    if password is not None:
        if secret is not None:
            raise KeyError_("the handed-over credentials give both a password and a secret key: give one")
        if not isinstance(password, str) or len(password) < 16:
            raise KeyError_(f"the handed-over password: {len(password) if isinstance(password, str) else 0} "
                            f"characters, too short to guard a service (at least 16)")
        return Password(password.encode())
    if not isinstance(secret, str):
        raise KeyError_("the handed-over credentials give neither a password nor a secret key")
    try:
        public = zmq.curve_public(secret.encode())
    except (zmq.ZMQError, ValueError):
        raise KeyError_("the handed-over secret key is not a CurveZMQ secret key (40 z85 characters)") from None
    if not isinstance(allowed, list) or not all(isinstance(k, str) for k in allowed):
        raise KeyError_("the handed-over 'allowed' must be a list of z85 public keys")
    return ServerKeys(public, secret.encode(), frozenset(k.encode() for k in allowed))


def read_handed(fd: int) -> ServerKeys | Password:
    """Read the credentials a launcher wrote into the pipe `fd` (then closed here). Raises KeyError_."""
    try:
        with os.fdopen(fd, "rb", closefd=True) as pipe:
            data = pipe.read(MAX_HANDED_BYTES + 1)
    except OSError as e:
        raise KeyError_(f"--credentials-fd {fd}: cannot be read ({e.strerror or e})") from None
    if len(data) > MAX_HANDED_BYTES:
        raise KeyError_(f"--credentials-fd {fd}: more than {MAX_HANDED_BYTES} bytes, not credentials")
    try:
        return from_text(data.decode())
    except UnicodeDecodeError:
        raise KeyError_(f"--credentials-fd {fd}: not text") from None


def hand_over(keys: ServerKeys | Password) -> int:
    """A pipe holding `keys` for a child to read: returns its read end (to pass with pass_fds and close after the
    child started); the write end is already closed, so the child reads to the end of the credentials."""
    data = to_text(keys).encode()
    read_end, write_end = os.pipe()
    try:
        os.write(write_end, data)   # far below the pipe's buffer: does not block
    finally:
        os.close(write_end)
    return read_end


def frame_property(frame, name: str) -> str | None:
    """A connection-metadata property of a received zmq.Frame, None where the peer did not set it."""
    try:
        return frame.get(name)
    except zmq.ZMQError:
        return None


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


def client_options(keys: ClientKeys | Password | None, session: str | None = None):
    """A callable setting a client socket's options before it connects: the PLAIN or CURVE credentials (none for a
    service served unauthenticated) and the coupler session id every socket of one coupler carries."""
    def apply(sock: zmq.Socket) -> None:
        if session is not None:
            sock.setsockopt(zmq.METADATA, f"{SESSION_PROPERTY}:{session}".encode())
        if isinstance(keys, Password):
            sock.plain_username = PLAIN_USER
            sock.plain_password = keys.password
        elif keys is not None:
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
