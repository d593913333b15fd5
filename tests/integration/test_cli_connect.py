"""`sphfsi run --connect solid=ENDPOINT`: an endpoint nobody listens on is one clear line and exit 2; a service
started by hand is used and shut down at the end of the run."""
import json
import subprocess
import sys

import pytest

from sphfsi.coupler.launcher import free_loopback_port
from support.paths import PLATE, ROOT

QUICK = ["--set", "numerics.dx=0.005", "--set", "case.end_time=0.002"]


@pytest.fixture(scope="module")
def nobody_listens(tmp_path_factory):
    out = tmp_path_factory.mktemp("connect") / "a"
    result = subprocess.run([sys.executable, "-m", "sphfsi", "run", str(PLATE), "--out", str(out),
                             "--quiet", "--connect", "solid=tcp://127.0.0.1:9", "--set",
                             "services.connect_timeout=1"] + QUICK,
                            capture_output=True, text=True, cwd=ROOT, timeout=120)
    return out, result


def test_endpoint_nobody_listens_on_exits_2(nobody_listens):
    _, result = nobody_listens
    assert result.returncode == 2, result.stderr


def test_endpoint_nobody_listens_on_is_named_in_one_line(nobody_listens):
    _, result = nobody_listens
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "solid service at tcp://127.0.0.1:9" in lines[0], result.stderr


def test_endpoint_nobody_listens_on_leaves_no_output(nobody_listens):
    out, _ = nobody_listens
    assert not out.exists()


@pytest.fixture(scope="module")
def hand_started(tmp_path_factory):
    """A solid service started by hand, a run connected to it: (out, run result, the service's exit status)."""
    out = tmp_path_factory.mktemp("connect") / "b"
    endpoint = f"tcp://127.0.0.1:{free_loopback_port()}"
    service = subprocess.Popen([sys.executable, "-m", "sphfsi.solid_service", "--endpoint", endpoint, "--quiet"],
                               cwd=ROOT)
    try:
        result = subprocess.run([sys.executable, "-m", "sphfsi", "run", str(PLATE), "--out", str(out), "--quiet",
                                 "--connect", f"solid={endpoint}"] + QUICK,
                                capture_output=True, text=True, cwd=ROOT, timeout=300)
        try:
            status = service.wait(timeout=20)
        except subprocess.TimeoutExpired:
            status = None
    finally:
        if service.poll() is None:
            service.kill()
            service.wait()
    return out, result, status


def test_run_uses_a_service_started_by_hand(hand_started):
    out, result, _ = hand_started
    assert result.returncode == 0, result.stderr
    assert json.loads((out / "run.json").read_text())["status"] == "completed"


def test_service_started_by_hand_is_shut_down_after_the_run(hand_started):
    _, _, status = hand_started
    assert status == 0          # told to shut down after the run
