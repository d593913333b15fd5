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


@pytest.mark.parametrize("transport", ["inprocess", "zmq"])
def test_run_json_says_what_the_kernels_computed_on(tmp_path, transport):
    result = sphfsi("run", PLATE, "--out", tmp_path / "r", "--quiet", "--transport", transport, *sets(*SHORT),
                    env={"SPHFSI_THREADS": "", "NUMBA_NUM_THREADS": ""})
    assert result.returncode == 0, result.stderr
    use = json.loads((tmp_path / "r" / "run.json").read_text())["thread_use"]["solid"]
    assert use["policy"] == ("adaptive" if use["ceiling"] > 1 else "fixed")
    assert sum(use["seconds"].values()) > 0.0
    fixed = sphfsi("run", PLATE, "--out", tmp_path / "f", "--quiet", "--transport", transport, "--threads", "1",
                   *sets(*SHORT))
    assert fixed.returncode == 0, fixed.stderr
    use = json.loads((tmp_path / "f" / "run.json").read_text())["thread_use"]["solid"]
    assert use["policy"] == "fixed" and set(use["seconds"]) == {"1"}


def test_beside_a_busy_process_the_run_computes_on_fewer_threads_with_the_same_numbers(tmp_path):
    import subprocess
    import sys
    longer = ("numerics.dx=0.0025", "case.end_time=0.03")   # some seconds of computing: several verdicts
    alone = sphfsi("run", PLATE, "--out", tmp_path / "a", "--quiet", "--transport", "inprocess", "--threads", "1",
                   *sets(*longer))
    assert alone.returncode == 0, alone.stderr
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        beside = sphfsi("run", PLATE, "--out", tmp_path / "b", "--quiet", "--transport", "inprocess",
                        *sets(*longer), env={"SPHFSI_THREADS": "", "NUMBA_NUM_THREADS": ""})
    finally:
        for p in busy:
            p.kill()
            p.wait()
    assert beside.returncode == 0, beside.stderr
    use = json.loads((tmp_path / "b" / "run.json").read_text())["thread_use"]["solid"]
    if use["ceiling"] < 2:
        pytest.skip("a pool of one thread has nothing to give up")
    assert use["changes"] >= 1 and any(int(k) < use["ceiling"] and v > 0 for k, v in use["seconds"].items()), use
    assert (tmp_path / "a" / "probes.csv").read_bytes() == (tmp_path / "b" / "probes.csv").read_bytes()


@pytest.mark.parametrize("case", ["dam_break", "elastic_gate"])
def test_the_numbers_do_not_depend_on_the_thread_count(tmp_path, case):
    """What lets the governor change the count during a run: every parallel loop writes per particle."""
    from support.paths import ROOT
    if numba_pool() < 2:
        pytest.skip("needs a pool of two threads")
    short = {"dam_break": ("numerics.dx=0.0073", "case.end_time=0.02"),
             "elastic_gate": ("numerics.dx=0.005", "case.end_time=0.004")}[case]
    for n in (1, 2):
        result = sphfsi("run", ROOT / "cases" / f"{case}.toml", "--out", tmp_path / str(n), "--quiet", "--transport",
                        "inprocess", "--threads", str(n), *sets(*short))
        assert result.returncode == 0, result.stderr
    assert (tmp_path / "1" / "probes.csv").read_bytes() == (tmp_path / "2" / "probes.csv").read_bytes()


def numba_pool() -> int:
    from sphfsi.core import thread_count
    return thread_count.cores()
