"""Output that cannot be written ends a run in one line with exit 5, naming the file and the cause, run.json
"failed", everything written before kept; `resume` then goes on to the same probes as an undisturbed run, or
refuses in one line (exit 2) when a file it needs is gone. The disk is filled by a file size limit
(RLIMIT_FSIZE) on the run's process alone, so the test needs no privilege and touches no shared disk."""
import json
import resource
import signal
import subprocess
import sys
import time

import pytest

from support.cli import sets, sphfsi
from support.paths import PLATE

PLATE_RUN = sets("numerics.dx=0.005", "case.end_time=0.2", "output.interval=0.001",
                 "output.checkpoint_interval=0.02")
LIMIT = 1_000_000   # [bytes] result.h5 of the run above reaches it near t = 0.1 s (about 6 MB at the end)


def _file_size_limit():
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)   # a write past the limit then fails with EFBIG
    resource.setrlimit(resource.RLIMIT_FSIZE, (LIMIT, LIMIT))


def _run(out, preexec=None, extra=()):
    return subprocess.run([sys.executable, "-m", "sphfsi", "run", str(PLATE), "--out", str(out), "--quiet",
                           "--transport", "inprocess", *PLATE_RUN, *extra], capture_output=True, text=True,
                          timeout=600, preexec_fn=preexec)


@pytest.fixture(scope="module")
def undisturbed(tmp_path_factory):
    out = tmp_path_factory.mktemp("undisturbed") / "run"
    assert _run(out).returncode == 0
    return out


def test_a_full_disk_is_one_line_exit_5_and_resume_gives_the_undisturbed_result(tmp_path, undisturbed):
    out = tmp_path / "run"
    failed = _run(out, preexec=_file_size_limit)
    assert failed.returncode == 5, failed.stderr
    lines = failed.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in failed.stderr, failed.stderr
    assert "result.h5" in lines[0] and "larger than this process may write" in lines[0] and "resume" in lines[0]
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "failed" and "result.h5" in info["message"]
    kept = (out / "probes.csv").read_bytes()
    assert kept and (undisturbed / "probes.csv").read_bytes().startswith(kept[:kept.rfind(b"\n") + 1])
    resumed = sphfsi("resume", out, "--quiet", timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    assert (out / "probes.csv").read_bytes() == (undisturbed / "probes.csv").read_bytes()
    assert json.loads((out / "run.json").read_text())["status"] == "completed"


def test_a_result_file_removed_under_the_run_is_one_line_and_resume_refuses_in_one_line(tmp_path):
    out = tmp_path / "run"
    run = subprocess.Popen([sys.executable, "-m", "sphfsi", "run", str(PLATE), "--out", str(out), "--quiet",
                            "--transport", "inprocess",
                            *sets("numerics.dx=0.005", "case.end_time=2.0", "output.interval=0.001")],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    xdmf = out / "result.xdmf"
    while time.monotonic() < deadline and not (xdmf.exists() and "frame_000005" in xdmf.read_text()):
        time.sleep(0.05)
    (out / "result.h5").unlink()
    _, err = run.communicate(timeout=300)
    assert run.returncode == 5, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "result.h5" in err and "removed under the run" in err and "run the case again" in err
    assert json.loads((out / "run.json").read_text())["status"] == "failed"
    resumed = sphfsi("resume", out, "--quiet")
    assert resumed.returncode == 2 and len(resumed.stderr.strip().splitlines()) == 1, resumed.stderr
    assert "result.h5 is missing" in resumed.stderr and "Traceback" not in resumed.stderr


@pytest.mark.parametrize("args, named", [
    (["resume", "A_FILE"], "is a file, not a run directory"),
    (["resume", "MISSING"], "does not exist"),
    (["keys", "generate", "/proc/sphfsi-keys"], "not writable"),
    (["run", str(PLATE), "--out", "/proc/sphfsi-run"], "not writable"),
    (["serve", "solid", "--endpoint", "notaurl"], "is not an endpoint"),
    (["serve", "solid", "--endpoint", "tcp://127.0.0.1:70000"], "port '70000' is not 1 to 65535"),
    (["run", str(PLATE), "--out", "OUT", "--connect", "solid=notaurl"], "is not an endpoint"),
    (["run", str(PLATE), "--out", "OUT", "--connect", "solid=tcp://127.0.0.1:1", "--set",
      "services.connect_timeout=1"], "connection refused for 1 s"),
], ids=["resume a file", "resume nothing", "keys into /proc", "run into /proc", "serve at no url",
        "serve at no port", "connect to no url", "connect refused"])
def test_misplaced_paths_and_endpoints_are_one_line_exit_2(tmp_path, args, named):
    (tmp_path / "a_file").write_text("not a run")
    places = {"A_FILE": tmp_path / "a_file", "MISSING": tmp_path / "missing", "OUT": tmp_path / "out"}
    result = sphfsi(*[places.get(a, a) for a in args], timeout=120)
    assert result.returncode == 2 and named in result.stderr, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr
