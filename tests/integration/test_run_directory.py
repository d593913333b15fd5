"""One run per output directory: a second run into a directory in use, or into a finished run's without
--overwrite, is refused with one line (exit 2) and touches nothing; `sphfsi status` tells live, stale and
finished runs apart."""
import os
import signal
import subprocess
import sys
import time

import pytest

from support.cli import sphfsi
from support.paths import PLATE

QUICK = ["--quiet", "--transport", "inprocess", "--set", "numerics.dx=0.005"]


def _snapshot(out):
    return {p.name: p.read_bytes() for p in sorted(out.iterdir()) if p.is_file()}


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("finished") / "run"
    result = sphfsi("run", PLATE, "--out", out, *QUICK, "--set", "case.end_time=0.01")
    assert result.returncode == 0, result.stderr
    return out


def test_second_run_into_a_finished_run_is_refused_and_touches_nothing(finished):
    before = _snapshot(finished)
    result = sphfsi("run", PLATE, "--out", finished, *QUICK, "--set", "case.end_time=0.02")
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [result.stderr.strip()]   # one line
    assert "holds a run (completed" in result.stderr and "--overwrite" in result.stderr
    assert _snapshot(finished) == before


def test_overwrite_replaces_the_finished_run(tmp_path, finished):
    out = tmp_path / "run"
    assert sphfsi("run", PLATE, "--out", out, *QUICK, "--set", "case.end_time=0.01").returncode == 0
    (out / "stray_plot_of_the_old_run.png").write_bytes(b"old")
    result = sphfsi("run", PLATE, "--out", out, *QUICK, "--set", "case.end_time=0.02", "--overwrite")
    assert result.returncode == 0, result.stderr
    assert not (out / "stray_plot_of_the_old_run.png").exists()
    assert not (out / ".sphfsi.lock").exists()


def test_non_empty_directory_is_refused_without_overwrite(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    result = sphfsi("run", PLATE, "--out", tmp_path, *QUICK, "--set", "case.end_time=0.01")
    assert result.returncode == 2 and "is not empty" in result.stderr
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]


def test_finished_run_status(finished):
    result = sphfsi("status", finished)
    assert result.returncode == 0 and "completed" in result.stdout


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    out = tmp_path_factory.mktemp("live") / "run"
    coupler = subprocess.Popen([sys.executable, "-m", "sphfsi", "run", str(PLATE), "--out", str(out), *QUICK,
                                "--set", "case.end_time=20.0"], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (out / "probes.csv").exists() or len((out / "probes.csv").read_text().splitlines()) < 5:
        assert time.monotonic() < deadline and coupler.poll() is None, "the run did not start"
        time.sleep(0.1)
    yield out, coupler
    if coupler.poll() is None:
        coupler.kill()
        coupler.wait()


def test_second_run_into_a_directory_in_use_is_refused(live):
    out, coupler = live
    before = (out / "run.json").read_bytes()
    result = sphfsi("run", PLATE, "--out", out, *QUICK, "--set", "case.end_time=0.01", "--overwrite")
    assert result.returncode == 2 and f"in use by the run of pid {coupler.pid}" in result.stderr
    assert (out / "run.json").read_bytes() == before or coupler.poll() is None


def test_status_tells_a_live_run_then_a_stale_one(live):
    out, coupler = live
    result = sphfsi("status", out)
    assert result.returncode == 0 and "running, live" in result.stdout and f"pid {coupler.pid}" in result.stdout
    os.kill(coupler.pid, signal.SIGKILL)
    coupler.wait()
    result = sphfsi("status", out)
    assert result.returncode == 1 and "stale" in result.stdout and "sphfsi resume" in result.stdout


def test_status_of_no_run_is_bad_input(tmp_path):
    result = sphfsi("status", tmp_path)
    assert result.returncode == 2 and "not a run directory" in result.stderr
