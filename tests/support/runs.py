"""The coarse runs that several test files look at, each made once per session (tests/conftest.py): what they
ran and where their output is."""
import fcntl
import json
import os
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

from support.cli import run_case
from support.paths import DAM, GATE, PLATE, TANK

# the oscillating plate at 8 particles through its thickness, 0.3 s (over one period)
COARSE_PLATE = ("numerics.dx=0.0025", "case.end_time=0.3")
# the hydrostatic tank at 20 particles over its depth, 2 s
COARSE_TANK = ("numerics.dx=0.025", "case.end_time=5")
# the dam break at 20 particles across the water column
COARSE_DAM = ("numerics.dx=0.0073",)
# the coupled gate's first 10 ms
COARSE_GATE = ("numerics.dx=0.0025", "case.end_time=0.01", "output.interval=0.005")


@dataclass
class Run:
    """A finished `sphfsi run`: its output folder, its validation.json (None without one), the process result."""
    out: Path
    validation: dict | None
    result: subprocess.CompletedProcess


def launched_services(out: Path) -> dict[str, int]:
    """The pids of the services a run launched, as its run.json records them ("launched service (pid N) ...")."""
    participants = json.loads((Path(out) / "run.json").read_text())["models"]["participants"]
    found = {kind: re.search(r"launched service \(pid (\d+)\)", p.get("reached", "")) for kind, p in
             participants.items()}
    return {kind: int(m.group(1)) for kind, m in found.items() if m}


def still_a_service(pid: int) -> bool:
    """Whether process `pid` runs, as a participant service (a reused pid running something else does not count)."""
    try:
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        status = Path(f"/proc/{pid}/status").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False
    return "_service" in cmdline and "State:\tZ" not in status


def shared(tmp_path_factory, name: str, make) -> Run:
    """The run `make(folder)` makes, made once per test session: with pytest-xdist once for all its workers (the
    first worker to ask makes it under a lock, the others read what it recorded), so that each coarse run costs
    its time once however the test files are spread over the workers."""
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent   # the session's folder, above each worker's own
    folder = base / "shared_runs"
    folder.mkdir(exist_ok=True)
    record = folder / f"{name}.json"
    with open(folder / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if record.exists():
            saved = json.loads(record.read_text())
            result = subprocess.CompletedProcess(saved["args"], saved["returncode"], saved["stdout"], saved["stderr"])
            return Run(Path(saved["out"]), saved["validation"], result)
        run = make(folder / name)
        record.write_text(json.dumps({"out": str(run.out), "validation": run.validation,
                                      "args": [str(a) for a in run.result.args], "returncode": run.result.returncode,
                                      "stdout": run.result.stdout, "stderr": run.result.stderr}))
        return run


def plate_run(out: Path) -> Run:
    return Run(out, *run_case(PLATE, out, *COARSE_PLATE, timeout=3600))


def tank_run(out: Path) -> Run:
    return Run(out, *run_case(TANK, out, *COARSE_TANK))


def dam_break_run(out: Path) -> Run:
    return Run(out, *run_case(DAM, out, *COARSE_DAM))


def gate_run(out: Path, transport: str) -> Run:
    return Run(out, *run_case(GATE, out, *COARSE_GATE, options=["--transport", transport], timeout=900))
