"""The service's heartbeat endpoint (docs/protocol.md, Transport): named by the handshake, on the service's host at
its own port (ipc: the path with `.heartbeat`), answering heartbeats and nothing else; a message larger than a
heartbeat drops that connection, and the service goes on answering the others."""
import subprocess
import sys

import pytest
import zmq

from sphfsi.core.protocol import wire
from sphfsi.core.protocol.sockets import heartbeat_address, heartbeat_bind_address
from support.services import ask, gone_within, raw_socket, req


@pytest.fixture
def beats(solid_service):
    sock = raw_socket(solid_service.endpoint, solid_service.secure)
    try:
        bound = ask(sock, req(1, "handshake"))["ok"]["heartbeat_endpoint"]
    finally:
        sock.close(linger=0)
    address = heartbeat_address(solid_service.endpoint, bound)
    s = raw_socket(address, solid_service.secure)
    s.setsockopt(zmq.RCVTIMEO, 5000)
    yield s, address
    s.close(linger=0)


def test_the_heartbeat_endpoint_is_the_services_host_at_another_port(solid_service, beats):
    _, address = beats
    host, port = solid_service.endpoint.rsplit(":", 1)
    assert address.startswith(host + ":") and address.rsplit(":", 1)[1] != port


def test_the_heartbeat_endpoint_answers_heartbeats(beats):
    sock, _ = beats
    answer = ask(sock, req(2, "heartbeat", 1.0, 3600.0))["ok"]
    assert answer["state"] == "idle" and isinstance(answer["pid"], int)


@pytest.mark.parametrize("op, args", [("handshake", ()), ("initialise", ({}, "x.toml")), ("advance", (0.1,)),
                                      ("batch", ([],)), ("shutdown", ())])
def test_the_heartbeat_endpoint_refuses_every_other_operation(beats, op, args):
    sock, _ = beats
    error = ask(sock, req(3, op, *args))["error"]
    assert error["code"] == wire.BAD_MESSAGE and "answers 'heartbeat' only" in error["message"]


@pytest.mark.parametrize("body", [b"\xc1 not msgpack", b"", wire.encode_request(4, "heartbeat", ["soon"])])
def test_a_bad_heartbeat_gets_a_bad_message_reply(beats, body):
    sock, _ = beats
    assert ask(sock, body)["error"]["code"] == wire.BAD_MESSAGE


def test_a_message_larger_than_a_heartbeat_drops_only_its_connection(solid_service, beats):
    sock, address = beats
    sock.send(b"\x00" * 100_000)   # above the heartbeat socket's 4 KiB limit: libzmq drops the connection
    with pytest.raises(zmq.Again):
        sock.recv()
    other = raw_socket(address, solid_service.secure)
    try:
        assert ask(other, req(5, "heartbeat"))["ok"]["state"] == "idle"
    finally:
        other.close(linger=0)
    main = raw_socket(solid_service.endpoint, solid_service.secure)
    try:
        assert ask(main, req(6, "handshake"))["ok"]["kind"] == "solid"
    finally:
        main.close(linger=0)


def _heartbeats_of_a_service_started_with(endpoint, *options) -> str:
    """Start a solid service by hand at `endpoint` with `options`, check that its heartbeat endpoint (the
    handshake's) answers with its pid, shut it down; returns that heartbeat endpoint."""
    service = subprocess.Popen([sys.executable, "-m", "sphfsi", "serve", "solid", "--endpoint", endpoint, *options,
                                "--quiet"])
    try:
        main = raw_socket(endpoint)
        bound = ask(main, req(1, "handshake"))["ok"]["heartbeat_endpoint"]
        beat = raw_socket(heartbeat_address(endpoint, bound))
        assert ask(beat, req(2, "heartbeat"))["ok"]["pid"] == service.pid
        assert ask(main, req(3, "shutdown"))["ok"] is None
        main.close(linger=0)
        beat.close(linger=0)
        assert gone_within(service.pid, 20)
        return bound
    finally:
        if service.poll() is None:
            service.kill()
        service.wait(10)


def test_an_ipc_service_answers_heartbeats_beside_its_path(tmp_path):
    endpoint = f"ipc://{tmp_path}/solid"
    bound = _heartbeats_of_a_service_started_with(endpoint)
    assert heartbeat_address(endpoint, bound) == heartbeat_bind_address(endpoint) == f"{endpoint}.heartbeat"


@pytest.mark.parametrize("endpoint, bound, message", [
    ("tcp://127.0.0.1:5601", "ipc:///tmp/x", "does not match"),
    ("tcp://127.0.0.1:5601", "tcp://127.0.0.1:port", "no port"),
    ("tcp://127.0.0.1:5601", "tcp://127.0.0.1:70000", "no port"),
])
def test_a_heartbeat_endpoint_a_client_cannot_use_is_refused(endpoint, bound, message):
    with pytest.raises(ValueError, match=message):
        heartbeat_address(endpoint, bound)


def test_a_wildcard_bind_is_reached_at_the_clients_host():
    assert heartbeat_address("tcp://10.0.0.5:5601", "tcp://0.0.0.0:40123") == "tcp://10.0.0.5:40123"


def test_a_heartbeat_port_given_on_the_command_line_is_the_one_bound():
    from sphfsi.coupler.launcher import free_loopback_port
    port, beat_port = free_loopback_port(), free_loopback_port()
    bound = _heartbeats_of_a_service_started_with(f"tcp://127.0.0.1:{port}", "--heartbeat-port", str(beat_port))
    assert bound == f"tcp://127.0.0.1:{beat_port}"

@pytest.mark.parametrize("endpoint, port", [("tcp://127.0.0.1:{free}", "0"), ("tcp://127.0.0.1:{free}", "70000"),
                                            ("ipc:///tmp/sphfsi-test-heartbeat", "5999")])
def test_a_heartbeat_port_that_cannot_be_used_is_refused_in_one_line(endpoint, port):
    from sphfsi.coupler.launcher import free_loopback_port
    endpoint = endpoint.format(free=free_loopback_port())
    done = subprocess.run([sys.executable, "-m", "sphfsi", "serve", "solid", "--endpoint", endpoint,
                           "--heartbeat-port", port], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines()[-1].startswith("solid service: error: --heartbeat-port: a heartbeat "
                                                           f"port ({port}) needs a tcp endpoint and 1 to 65535")
