"""--threads reaches every participant: in this process and in the services it launches (run.json says what
each one's kernels ran on); a bad count is one line and exit 2 from run and from serve."""
import json

import pytest

from support.cli import sets, sphfsi
from support.paths import PLATE

SHORT = ("numerics.dx=0.005", "case.end_time=0.002")


@pytest.mark.parametrize("transport", ["inprocess", "zmq"])
def test_one_thread_asked_is_what_the_solid_ran_on(tmp_path, transport):
    result = sphfsi("run", PLATE, "--out", tmp_path / "r", "--quiet", "--transport", transport, "--threads", "1",
                    *sets(*SHORT))
    assert result.returncode == 0, result.stderr
    assert json.loads((tmp_path / "r" / "run.json").read_text())["threads"] == {"solid": 1}


def test_the_environment_setting_reaches_a_launched_service(tmp_path):
    result = sphfsi("run", PLATE, "--out", tmp_path / "r", "--quiet", *sets(*SHORT),
                    env={"SPHFSI_THREADS": "1"})
    assert result.returncode == 0, result.stderr
    assert json.loads((tmp_path / "r" / "run.json").read_text())["threads"] == {"solid": 1}


@pytest.mark.parametrize("command", ["run", "serve"])
def test_a_thread_count_beyond_the_cores_is_one_line_and_exit_2(tmp_path, command):
    args = {"run": ("run", PLATE, "--out", tmp_path / "r"),
            "serve": ("serve", "solid", "--endpoint", "tcp://127.0.0.1:1")}[command]
    result = sphfsi(*args, "--threads", "100000")
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1 and "--threads 100000: threads must be 1 to" in result.stderr
    assert not (tmp_path / "r").exists()
