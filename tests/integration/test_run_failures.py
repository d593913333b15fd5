"""Runs that cannot finish: an unstable solid and a PPE that cannot converge stop with exit status 3 and a one-line
diagnosis, Ctrl-C stops with 130; each keeps the output written up to then and says in run.json how it ended."""
import json
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from support.cli import sets, sphfsi
from support.paths import DAM, PLATE, ROOT


def _status(out):
    return json.loads((out / "run.json").read_text())


def _frames(out):
    with h5py.File(out / "result.h5", "r") as f:
        return len(f["time"])


# ------------------------------------------------------------------------------------------ an unstable solid
@pytest.fixture(scope="module")
def unstable(tmp_path_factory):
    """The plate made unstable by a large initial velocity, the energy guard (which stops it earlier) set aside so
    that the solid's own guard is what stops it: (out, result)."""
    out = tmp_path_factory.mktemp("unstable") / "unstable"
    result = sphfsi("run", str(PLATE), "--out", str(out), "--quiet",
                    *sets("numerics.dx=0.005", "solid.initial_velocity.vf=3.0", "output.interval=1e-4",
                         "case.energy_tolerance=100"), timeout=600)
    return out, result


def test_unstable_solid_exits_3(unstable):
    _, result = unstable
    assert result.returncode == 3, result.stderr


def test_unstable_solid_is_diagnosed_in_one_last_line(unstable):
    out, result = unstable
    line = result.stderr.strip().splitlines()[-1]
    assert "solid unstable at step" in line and "particle" in line and str(out) in line


def test_unstable_run_json_says_failed_and_why(unstable):
    run = _status(unstable[0])
    assert run["status"] == "failed" and "unstable" in run["message"]


def test_unstable_run_keeps_its_frames(unstable):
    assert _frames(unstable[0]) >= 2  # the frames before the failure and the failed state


# ---------------------------------------------------------------------------------- a PPE that cannot converge
@pytest.fixture(scope="module")
def ppe_failure(tmp_path_factory):
    """The coarse dam break with one PPE iteration to reach 1e-14: (out, result)."""
    out = tmp_path_factory.mktemp("ppe") / "bad"
    result = sphfsi("run", str(DAM), "--out", str(out), "--quiet", "--set", "numerics.dx=0.0073",
                    "--set", "fluid.pressure_solver.max_iterations=1", "--set", "fluid.pressure_solver.rtol=1e-14")
    return out, result


def test_ppe_failure_exits_3(ppe_failure):
    assert ppe_failure[1].returncode == 3, ppe_failure[1].stderr


def test_ppe_failure_names_the_solver_and_its_iterations(ppe_failure):
    # a PPE that cannot reach its tolerance stops the run: the solver, residual and iterations named
    stderr = ppe_failure[1].stderr
    assert "PPE solver amg did not converge" in stderr and "after" in stderr


def test_ppe_failure_run_json_says_failed(ppe_failure):
    assert _status(ppe_failure[0])["status"] == "failed"


# ------------------------------------------------------------------------------------------------- Ctrl-C
@pytest.fixture(scope="module")
def interrupted(tmp_path_factory):
    """The plate run interrupted by SIGINT once more than 50 probe rows are on disk: (out, returncode, stderr)."""
    out = tmp_path_factory.mktemp("interrupted") / "interrupted"
    args = [sys.executable, "-m", "sphfsi", "run", str(PLATE), "--out", str(out), "--quiet",
            "--set", "numerics.dx=0.0025", "--set", "output.interval=0.002"]
    # a suite started in the background inherits an ignored SIGINT (the shell's rule for background jobs): the
    # run under test gets the default disposition, as when started from a terminal
    proc = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:  # wait until a few frames are on disk
            rows = (out / "probes.csv").read_text().count("\n") if (out / "probes.csv").exists() else 0
            if rows > 50:
                break
            time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    return out, proc.returncode, err


def test_interrupted_run_exits_130(interrupted):
    _, returncode, err = interrupted
    assert returncode == 130, err


def test_interrupted_run_says_so_without_a_traceback(interrupted):
    _, _, err = interrupted
    assert "interrupted" in err and "Traceback" not in err


def test_interrupted_run_json_says_interrupted(interrupted):
    assert _status(interrupted[0])["status"] == "interrupted"


def test_interrupted_run_keeps_its_probes(interrupted):
    data = np.loadtxt(interrupted[0] / "probes.csv", delimiter=",", skiprows=1)
    assert len(data) >= 50     # the 50 rows waited for (header excluded) were kept


def test_interrupted_run_keeps_its_frames(interrupted):
    assert _frames(interrupted[0]) >= 2


def test_a_fluid_blowing_up_stops_when_its_speed_leaves_the_scenes_scale(tmp_path):
    """The coarse dam break without shifting and with the difference form of the pressure gradient clumps at the
    toe and blows up (with Eq. 8 it runs through); the energy guard set aside, it is stopped when a speed passes
    5 times sqrt(2 g H), not steps later at dt_min with tens of m/s written meanwhile."""
    out = tmp_path / "noshift"
    result = sphfsi("run", DAM, "--out", out, "--quiet", "--transport", "inprocess",
                    *sets("numerics.dx=0.0073", 'fluid.shifting="none"', 'fluid.pressure_gradient="difference"',
                         "case.energy_tolerance=100"), timeout=600)
    assert result.returncode == 3 and "more than 5 times the scene's speed scale" in result.stderr
    header = (out / "probes.csv").read_text().splitlines()[0].split(",")
    speeds = np.loadtxt(out / "probes.csv", delimiter=",", skiprows=1)[:, header.index("fluid_max_speed")]
    assert speeds.max() < 5 * 2.45   # nothing beyond the limit was written
