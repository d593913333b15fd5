"""No one in where they don't belong: launched services admit only the run's password (on the loopback), those
started by hand speak CurveZMQ with keys from `sphfsi keys generate`; a client without the password or an allowed
key gets no answer and changes nothing; an address other hosts can reach is not served without CURVE unless
--insecure, and never with a password."""
import os
import subprocess
import sys
import time

import pytest
import zmq

from sphfsi.core.case import load_case
from sphfsi.core.protocol import security, wire
from sphfsi.coupler.launcher import free_loopback_port, launch

from support.cli import sphfsi
from support.paths import PLATE

QUICK = ["--quiet", "--set", "numerics.dx=0.005"]
FOREIGN_OPS = ("shutdown", "initialise", "save", "advance")


def _children_command_lines(parent_pid: int) -> list[list[str]]:
    """The command lines of a process's children, whole, as any local process can read them (from /proc: `ps`
    cuts them to the terminal's width)."""
    children = subprocess.run(["ps", "-o", "pid=", "--ppid", str(parent_pid)], capture_output=True,
                              text=True).stdout.split()
    lines = []
    for pid in children:
        try:
            lines.append(open(f"/proc/{pid}/cmdline", "rb").read().decode().split("\0"))
        except OSError:
            continue   # exited meanwhile
    return lines


def _service_endpoint(coupler_pid: int) -> str:
    for args in _children_command_lines(coupler_pid):
        if "sphfsi.solid_service" in args:
            return args[args.index("--endpoint") + 1]
    raise AssertionError("no solid service")


def _foreign_requests(endpoint: str, mechanisms=("null", "curve", "plain"), wait: float = 1.0) -> list:
    """Every foreign request without credentials ("null"), with a CURVE key nobody allowed ("curve") or with a
    guessed password ("plain"), all sent at once; returns the answers that came within `wait` seconds."""
    ctx = zmq.Context.instance()
    _, raw = load_case(PLATE, ["numerics.dx=0.005"])
    socks = []
    for mechanism in mechanisms:
        for op in FOREIGN_OPS:
            sock = ctx.socket(zmq.REQ)
            sock.setsockopt(zmq.LINGER, 0)
            if mechanism == "plain":
                sock.plain_username, sock.plain_password = security.PLAIN_USER, b"guessed-password-0123456789"
            if mechanism == "curve":
                public, secret = zmq.curve_keypair()
                server_public, _ = zmq.curve_keypair()   # it does not know the service's key either
                sock.curve_publickey, sock.curve_secretkey, sock.curve_serverkey = public, secret, server_public
            sock.connect(endpoint)
            args = {"initialise": [raw, "foreign.toml"], "advance": [0.02]}.get(op, [])
            sock.send(wire.encode_request(1, op, args))
            socks.append((op, sock))
    poller = zmq.Poller()
    for _, sock in socks:
        poller.register(sock, zmq.POLLIN)
    answers = []
    deadline = time.monotonic() + wait
    while time.monotonic() < deadline:
        for sock, _ in poller.poll(max(1, int(1000 * (deadline - time.monotonic())))):
            answers.append((next(op for op, s in socks if s is sock), sock.recv()))
            poller.unregister(sock)
    for _, sock in socks:
        sock.close()
    return answers


@pytest.fixture(scope="module")
def attacked(tmp_path_factory):
    base = tmp_path_factory.mktemp("attacked")
    clean = sphfsi("run", PLATE, "--out", base / "clean", *QUICK, "--set", "case.end_time=0.1")
    assert clean.returncode == 0, clean.stderr
    out = base / "attacked"
    coupler = subprocess.Popen([sys.executable, "-m", "sphfsi", "run", str(PLATE), "--out", str(out), *QUICK,
                                "--set", "case.end_time=0.1"], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (out / "probes.csv").exists():
        assert time.monotonic() < deadline and coupler.poll() is None
        time.sleep(0.05)
    endpoint = _service_endpoint(coupler.pid)
    answers = _foreign_requests(endpoint)
    _, err = coupler.communicate(timeout=300)
    return coupler.returncode, err, answers, base


def test_foreign_clients_get_no_answer(attacked):
    assert attacked[2] == []


def test_foreign_clients_change_nothing(attacked):
    returncode, err, _, base = attacked
    assert returncode == 0, err
    assert (base / "attacked" / "probes.csv").read_bytes() == (base / "clean" / "probes.csv").read_bytes()


def test_launched_service_keys_are_not_on_its_command_line(tmp_path):
    coupler = subprocess.Popen([sys.executable, "-m", "sphfsi", "run", str(PLATE), "--out", str(tmp_path / "r"),
                                *QUICK, "--set", "case.end_time=0.1"], stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while True:
            args = " ".join(" ".join(line) for line in _children_command_lines(coupler.pid))
            if "solid_service" in args and "--endpoint" in args:
                break
            assert time.monotonic() < deadline
            time.sleep(0.05)
        assert "CURVE" not in args and "secret" not in args.lower() and "password" not in args.lower()
    finally:
        coupler.communicate(timeout=300)


@pytest.fixture(scope="module")
def keys(tmp_path_factory):
    directory = tmp_path_factory.mktemp("keys") / "k"
    result = sphfsi("keys", "generate", directory)
    assert result.returncode == 0, result.stderr
    return directory


@pytest.fixture
def keyed_service(keys):
    endpoint = f"tcp://127.0.0.1:{free_loopback_port()}"
    service = subprocess.Popen([sys.executable, "-m", "sphfsi", "serve", "solid", "--endpoint", endpoint,
                                "--curve-secret", str(keys / "server.key_secret"), "--allow",
                                str(keys / "client.key"), "--quiet"])
    yield endpoint
    service.kill()
    service.wait()


def test_service_started_by_hand_with_keys_serves_a_run_with_them(tmp_path, keys, keyed_service):
    result = sphfsi("run", PLATE, "--out", tmp_path / "r", *QUICK, "--set", "case.end_time=0.05",
                    "--connect", f"solid={keyed_service}", "--curve", keys)
    assert result.returncode == 0, result.stderr


def test_run_without_the_keys_is_refused_in_one_line(tmp_path, keyed_service):
    result = sphfsi("run", PLATE, "--out", tmp_path / "r", *QUICK, "--set", "case.end_time=0.05",
                    "--connect", f"solid={keyed_service}")
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1 and "--curve" in lines[0], result.stderr


def test_reachable_address_without_curve_is_refused():
    endpoint = f"tcp://0.0.0.0:{free_loopback_port()}"
    result = subprocess.run([sys.executable, "-m", "sphfsi", "serve", "solid", "--endpoint", endpoint],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "reachable from other hosts" in result.stderr and "--insecure" in result.stderr


def test_insecure_serves_a_reachable_address_with_a_warning():
    endpoint = f"tcp://0.0.0.0:{free_loopback_port()}"
    service = subprocess.Popen([sys.executable, "-m", "sphfsi", "serve", "solid", "--endpoint", endpoint,
                                "--insecure"], stderr=subprocess.PIPE, text=True)
    try:
        sock = zmq.Context.instance().socket(zmq.REQ)
        sock.setsockopt(zmq.LINGER, 0)
        sock.connect(endpoint.replace("0.0.0.0", "127.0.0.1"))
        sock.send(wire.encode_request(1, "handshake"))
        assert sock.poll(30000) and wire.decode_reply(sock.recv()).result["kind"] == "solid"
        sock.close()
    finally:
        service.terminate()
        _, err = service.communicate(timeout=30)
    assert "warning: serving" in err and "without authentication" in err


def test_wrong_key_files_are_one_line_exit_2(tmp_path):
    (tmp_path / "bad.key_secret").write_text("not a key")
    result = subprocess.run([sys.executable, "-m", "sphfsi", "serve", "solid", "--endpoint",
                             f"tcp://127.0.0.1:{free_loopback_port()}", "--curve-secret",
                             str(tmp_path / "bad.key_secret"), "--allow", str(tmp_path / "bad.key_secret")],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "bad.key_secret" in result.stderr and "Traceback" not in result.stderr


def _serve_with_handed(endpoint: str, text: str, *extra) -> subprocess.CompletedProcess:
    """`sphfsi serve solid` given `text` through an inherited pipe, as a launcher hands credentials over."""
    read_end, write_end = os.pipe()
    os.write(write_end, text.encode())
    os.close(write_end)
    try:
        return subprocess.run([sys.executable, "-m", "sphfsi", "serve", "solid", "--endpoint", endpoint,
                               "--credentials-fd", str(read_end), *extra], capture_output=True, text=True,
                              timeout=60, pass_fds=(read_end,))
    finally:
        os.close(read_end)


def test_a_password_is_never_served_where_other_hosts_reach(tmp_path):
    endpoint = f"tcp://0.0.0.0:{free_loopback_port()}"
    result = _serve_with_handed(endpoint, '{"password": "a-password-long-enough-to-be-taken"}', "--insecure")
    assert result.returncode == 2 and "plain text" in result.stderr and "--curve-secret" in result.stderr
    assert "Traceback" not in result.stderr


@pytest.mark.parametrize("text, named", [
    ('{"password": "qx7Zr9"}', "too short"),
    ('{"password": "a-password-long-enough-to-be-taken", "secret": "' + "x" * 40 + '"}', "both"),
    ('{"secret": "' + "x" * 39 + '"}', "not a CurveZMQ secret key"),
    ("not json at all", "not JSON"),
    ('{"password": "a-password-long-enough-to-be-taken", "extra": 1}', "unknown field"),
])
def test_unusable_handed_over_credentials_are_one_line_exit_2(text, named):
    result = _serve_with_handed(f"tcp://127.0.0.1:{free_loopback_port()}", text)
    assert result.returncode == 2 and named in result.stderr
    assert "Traceback" not in result.stderr and "qx7Zr9" not in result.stderr
    assert "a-password-long-enough" not in result.stderr


def test_an_unreadable_credentials_descriptor_is_one_line_exit_2():
    result = subprocess.run([sys.executable, "-m", "sphfsi", "serve", "solid", "--endpoint",
                             f"tcp://127.0.0.1:{free_loopback_port()}", "--credentials-fd", "97"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "--credentials-fd 97" in result.stderr and "Traceback" not in result.stderr


def _handshakes(endpoint: str, attempts: list[tuple[bytes | None, str | None]], wait: float = 5.0) -> list[bool]:
    """For each (password, session id): whether a handshake sent with it is answered. All are sent at once and
    waited for together, `wait` seconds in all (a refused one is never answered)."""
    ctx = zmq.Context.instance()
    socks = []
    for password, session in attempts:
        sock = ctx.socket(zmq.REQ)
        sock.setsockopt(zmq.LINGER, 0)
        if session is not None:
            sock.setsockopt(zmq.METADATA, f"{security.SESSION_PROPERTY}:{session}".encode())
        if password is not None:
            sock.plain_username, sock.plain_password = security.PLAIN_USER, password
        sock.connect(endpoint)
        sock.send(wire.encode_request(1, "handshake"))
        socks.append(sock)
    answered = [False] * len(socks)
    poller = zmq.Poller()
    for sock in socks:
        poller.register(sock, zmq.POLLIN)
    deadline = time.monotonic() + wait
    while not all(answered) and time.monotonic() < deadline:
        for sock, _ in poller.poll(max(1, int(1000 * (deadline - time.monotonic())))):
            k = socks.index(sock)
            answered[k] = wire.decode_reply(sock.recv()).result["kind"] == "solid"
            poller.unregister(sock)
    for sock in socks:
        sock.close()
    return answered


def test_launched_loopback_service_answers_the_run_password_only():
    handle = launch("solid")
    try:
        assert isinstance(handle.client_keys, security.Password)   # on loopback: no encryption to pay for
        password = handle.client_keys.password
        # the password alone no longer reaches it: the launch handshake bound it to this coupler's session
        assert _handshakes(handle.endpoint, [(password, handle.session), (password, None),
                                             (password, security.new_session()), (None, None),
                                             (b"wrong" + password, None)]) == [True, False, False, False, False]
        assert "<hidden>" in repr(handle.client_keys)
    finally:
        handle.stop()
