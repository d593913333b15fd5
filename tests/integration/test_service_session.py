"""A launched service serves its own coupler only: no secret in its environment or on its command line, one
coupler session per service (a second connection holding the password gets nothing, initialise once), replies
checked to come from the service the run started, half-open connections dropped within seconds."""
import socket
import time

import numpy as np
import pytest
import zmq

from sphfsi.core.protocol import security, wire
from sphfsi.core.protocol.sockets import HANDSHAKE_INTERVAL_MS
from sphfsi.coupler.launcher import ServiceGroup
from sphfsi.coupler.remote import INTRUSION, Channel, RemoteError
from support.services import ask, raw_socket, req


def _proc_text(pid: int, name: str) -> bytes:
    with open(f"/proc/{pid}/{name}", "rb") as f:
        return f.read()


def test_no_launched_service_holds_a_secret_in_its_environment_or_command_line():
    with ServiceGroup() as group:
        handles = [group.launch("solid", wait=False), group.launch("fluid", wait=False)]
        for handle in handles:
            handle.wait_ready(60.0)
        for handle in handles:
            environ = _proc_text(handle.process.pid, "environ")
            cmdline = _proc_text(handle.process.pid, "cmdline")
            secret = handle.client_keys.password
            for text in (environ, cmdline):
                assert secret not in text and handle.session.encode() not in text
            assert b"SPHFSI_SERVICE_PASSWORD" not in environ and b"--credentials-fd" in cmdline


def _intruder(endpoint: str, password: bytes, session: str | None = None):
    """A REQ socket holding the run's password (as a process that read it would), with or without a session."""
    sock = zmq.Context.instance().socket(zmq.REQ)
    sock.setsockopt(zmq.LINGER, 0)
    if session is not None:
        sock.setsockopt(zmq.METADATA, f"{security.SESSION_PROPERTY}:{session}".encode())
    sock.plain_username, sock.plain_password = security.PLAIN_USER, password
    sock.connect(endpoint)
    return sock


def test_a_connection_outside_the_session_gets_nothing_and_changes_nothing(plate):
    _, raw = plate
    soft = {**raw, "solid": {**raw["solid"], "material": {**raw["solid"]["material"], "youngs_modulus": 1.0e3}}}
    with ServiceGroup() as group:
        handle = group.launch("solid")
        remote = group.connect(handle, raw, "plate.toml")
        remote.initialise()
        remote.advance(0.001)
        before = np.asarray(remote.probe_values(), dtype=float)
        for session in (None, security.new_session()):
            sock = _intruder(handle.endpoint, handle.client_keys.password, session)
            for seq, (op, args) in enumerate([("handshake", []), ("initialise", [soft, "soft.toml"]),
                                              ("advance", [0.002])]):
                sock.send(wire.encode_request(seq, op, args))
                assert not sock.poll(1500), f"{op} from outside the session was answered"
                sock.close(linger=0)
                sock = _intruder(handle.endpoint, handle.client_keys.password, session)
            sock.close(linger=0)
        # the run's own connection still drives the participant it initialised, unchanged
        assert np.array_equal(np.asarray(remote.probe_values(), dtype=float), before)
        remote.advance(0.002)
        assert remote.service_info["pid"] == handle.process.pid


def test_initialise_is_once_per_session(plate):
    _, raw = plate
    with ServiceGroup() as group:
        handle = group.launch("solid")
        sock = raw_socket(handle.endpoint, handle.secure)
        try:
            assert "ok" in ask(sock, req(1, "initialise", raw, "plate.toml"))
            error = ask(sock, req(2, "initialise", raw, "plate.toml"))["error"]
            assert error["code"] == wire.ALREADY_INITIALISED and "already initialised" in error["message"]
            assert "ok" in ask(sock, req(3, "advance", 0.001))
        finally:
            sock.close(linger=0)


def test_a_reply_from_another_process_than_the_service_is_an_intrusion():
    with ServiceGroup() as group:
        handle = group.launch("solid")
        channel = Channel(handle.endpoint, "solid service", secure=handle.secure,
                          service_identity="not-this-service")
        try:
            with pytest.raises(RemoteError) as raised:
                channel.request("handshake", (), 10.0, handle.process)
            assert raised.value.code == INTRUSION and "another process" in str(raised.value)
        finally:
            channel.close()


def test_a_connection_that_never_completes_its_handshake_is_dropped_within_seconds():
    with ServiceGroup() as group:
        handle = group.launch("solid")
        host, port = handle.endpoint.removeprefix("tcp://").rsplit(":", 1)
        start = time.monotonic()
        with socket.create_connection((host, int(port)), timeout=30.0) as s:
            while s.recv(4096):   # the service's greeting, then nothing: this side never answers it
                pass
        assert time.monotonic() - start < HANDSHAKE_INTERVAL_MS / 1000.0 + 5.0
        # and the service still serves its session
        assert group.connect(handle, {}, "x").service_info["pid"] == handle.process.pid
