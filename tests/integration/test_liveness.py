"""Liveness: the coupler tells a stopped or hung service within two heartbeat intervals and a busy-hung advance by
its timeout, naming the participant, its endpoint and the operation (exit 4, output kept); a service tells a
silent coupler; a coupler paused for a while keeps its run, with the undisturbed result."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest
import zmq

from sphfsi.core.protocol import wire
from sphfsi.core.protocol.sockets import heartbeat_address
from sphfsi.coupler.launcher import free_loopback_port

from support.paths import PLATE, ROOT

INTERVAL = 0.5
RUN = [sys.executable, "-m", "sphfsi", "run", str(PLATE), "--quiet", "--set", "numerics.dx=0.005",
       "--set", f"services.heartbeat_interval={INTERVAL}"]
FAULTY = ROOT / "tests" / "support" / "faulty_service.py"


def _rows(out) -> int:
    probes = out / "probes.csv"
    return len(probes.read_text().splitlines()) if probes.exists() else 0


def _wait_for_rows(out, rows=20, timeout=120):
    deadline = time.monotonic() + timeout
    while _rows(out) <= rows:
        assert time.monotonic() < deadline, "the run wrote no probe rows"
        time.sleep(0.05)


def _service_of(coupler_pid: int, kind: str) -> int:
    """The pid of the `kind` service the coupler launched."""
    for line in subprocess.run(["ps", "-o", "pid=,args=", "--ppid", str(coupler_pid)], capture_output=True,
                               text=True).stdout.splitlines():
        pid, args = line.split(None, 1)
        if f"sphfsi.{kind}_service" in args:
            return int(pid)
    raise AssertionError(f"no {kind} service under {coupler_pid}")


def _serve_faulty(endpoint, hang_after, *options):
    env = {**os.environ, "SPHFSI_TEST_HANG_AFTER": str(hang_after)}
    return subprocess.Popen([sys.executable, str(FAULTY), "--endpoint", endpoint, *options], env=env,
                            stderr=subprocess.PIPE, text=True)


@pytest.fixture(scope="module")
def stopped_service(tmp_path_factory):
    """A run whose solid service is SIGSTOPped mid-run."""
    out = tmp_path_factory.mktemp("sigstop") / "run"
    coupler = subprocess.Popen(RUN + ["--out", str(out), "--set", "case.end_time=20.0"], stderr=subprocess.PIPE,
                               text=True)
    _wait_for_rows(out)
    solid = _service_of(coupler.pid, "solid")
    os.kill(solid, signal.SIGSTOP)
    stopped = time.monotonic()
    try:
        _, err = coupler.communicate(timeout=60)
    finally:
        try:
            os.kill(solid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return coupler.returncode, err, time.monotonic() - stopped, json.loads((out / "run.json").read_text()), out


def test_stopped_service_ends_the_run_with_exit_4(stopped_service):
    assert stopped_service[0] == 4, stopped_service[1]


def test_stopped_service_is_named_with_endpoint_and_operation(stopped_service):
    err = stopped_service[1]
    assert "solid service at tcp://127.0.0.1:" in err and "has not answered heartbeats" in err
    assert "waiting for the reply to '" in err and "'batch'" not in err and "Traceback" not in err


def test_stopped_service_is_seen_within_two_intervals(stopped_service):
    """The silence the coupler reports when it gives up: two intervals, and less than one more of slack."""
    err = stopped_service[1]
    silence = float(err.split("has not answered heartbeats for ")[1].split(" s")[0])
    assert 2 * INTERVAL <= silence <= 3 * INTERVAL, err


def test_stopped_service_run_keeps_its_output(stopped_service):
    _, _, _, run, out = stopped_service
    assert run["status"] == "failed" and "has not answered heartbeats" in run["message"]
    assert _rows(out) > 20 and (out / "result.h5").exists()


def test_busy_hung_advance_is_declared_stuck_by_its_timeout(tmp_path):
    """A service computing without end keeps answering heartbeats: the advance timeout ends the run."""
    endpoint = f"tcp://127.0.0.1:{free_loopback_port()}"
    service = _serve_faulty(endpoint, 0.05)
    try:
        out = tmp_path / "run"
        started = time.monotonic()
        result = subprocess.run(RUN + ["--out", str(out), "--connect", f"solid={endpoint}",
                                       "--set", "case.end_time=0.2", "--set", "services.advance_timeout=3"],
                                capture_output=True, text=True, timeout=120)
        took = time.monotonic() - started
    finally:
        service.kill()
        service.wait()
    assert result.returncode == 4, result.stderr
    assert f"solid service at {endpoint} did not answer 'advance' within 3 s" in result.stderr
    assert "advance_timeout" in result.stderr and took < 60
    assert json.loads((out / "run.json").read_text())["status"] == "failed"


def test_paused_coupler_keeps_its_run_and_its_result(tmp_path):
    """SIGSTOP the coupler for 8 heartbeat intervals, then SIGCONT: the run finishes as if undisturbed."""
    args = ["--set", "case.end_time=0.12"]
    clean = subprocess.run(RUN + ["--out", str(tmp_path / "clean"), *args], capture_output=True, text=True,
                           timeout=300)
    assert clean.returncode == 0, clean.stderr
    out = tmp_path / "paused"
    coupler = subprocess.Popen(RUN + ["--out", str(out), *args], stderr=subprocess.PIPE, text=True)
    _wait_for_rows(out, rows=5)
    coupler.send_signal(signal.SIGSTOP)
    time.sleep(8 * INTERVAL)
    coupler.send_signal(signal.SIGCONT)
    _, err = coupler.communicate(timeout=300)
    assert coupler.returncode == 0, err
    assert (out / "probes.csv").read_bytes() == (tmp_path / "clean" / "probes.csv").read_bytes()


def _raw_client(endpoint):
    sock = zmq.Context.instance().socket(zmq.DEALER)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.RCVTIMEO, 30000)
    sock.connect(endpoint)
    return sock


def test_service_exits_after_the_coupler_falls_silent():
    """A coupler whose heartbeats said 'give up after 1.5 s' and then stopped (connection still open)."""
    endpoint = f"tcp://127.0.0.1:{free_loopback_port()}"
    service = subprocess.Popen([sys.executable, "-m", "sphfsi.solid_service", "--endpoint", endpoint],
                               stderr=subprocess.PIPE, text=True)
    sock = _raw_client(endpoint)
    try:
        sock.send(wire.encode_request(1, "heartbeat", [0.5, 1.5]))
        assert wire.decode_reply(sock.recv()).result["state"] == "idle"
        silent = time.monotonic()
        service.wait(timeout=30)
        took = time.monotonic() - silent
    finally:
        sock.close()
        if service.poll() is None:
            service.kill()
    assert service.returncode == 0 and 1.5 <= took < 4.0, took
    assert "no word from the coupler for" in service.stderr.read()


def test_heartbeats_are_answered_while_the_participant_computes(tmp_path):
    """During an advance that never ends the heartbeats say what the service is doing; when its coupler's
    connection closes, the service ends itself although its participant never returns."""
    endpoint = f"tcp://127.0.0.1:{free_loopback_port()}"
    service = _serve_faulty(endpoint, 0.0)
    from sphfsi.core.case import load_case
    _, raw = load_case(PLATE, ["numerics.dx=0.005"])
    source = PLATE.name
    sock = _raw_client(endpoint)
    beats = None
    try:
        sock.send(wire.encode_request(0, "handshake", []))
        bound = wire.decode_reply(sock.recv()).result["heartbeat_endpoint"]
        beats = _raw_client(heartbeat_address(endpoint, bound))   # the watch thread's socket
        sock.send(wire.encode_request(1, "initialise", [raw, source]))
        assert wire.decode_reply(sock.recv()).ok
        sock.send(wire.encode_request(2, "advance", [0.01]))   # hangs
        time.sleep(1.0)
        beats.send(wire.encode_request(3, "heartbeat", []))
        beat = wire.decode_reply(beats.recv()).result
        assert beat["state"] == "working" and beat["op"] == "advance" and beat["for"] >= 0.9
        assert beat["pid"] == service.pid
        # the heartbeat endpoint takes nothing else
        beats.send(wire.encode_request(4, "handshake", []))
        refused = wire.decode_reply(beats.recv())
        assert refused.error["code"] == wire.BAD_MESSAGE and "answers 'heartbeat' only" in refused.error["message"]
    finally:
        sock.close()
        if beats is not None:
            beats.close()
    service.wait(timeout=20)
    assert "still inside 'advance'; ending the process" in service.stderr.read()
