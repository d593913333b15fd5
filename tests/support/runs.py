"""The coarse runs that several test files look at, each made once per session (tests/conftest.py): what they
ran and where their output is."""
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


def services_running() -> list[str]:
    """The command lines of the participant services running on this machine."""
    out = subprocess.run(["ps", "-eo", "pid,args"], capture_output=True, text=True).stdout
    return [ln for ln in out.splitlines() if "_service --endpoint" in ln and "ps -eo" not in ln]


def plate_run(out: Path) -> Run:
    return Run(out, *run_case(PLATE, out, *COARSE_PLATE, timeout=3600))


def tank_run(out: Path) -> Run:
    return Run(out, *run_case(TANK, out, *COARSE_TANK))


def dam_break_run(out: Path) -> Run:
    return Run(out, *run_case(DAM, out, *COARSE_DAM))


def gate_run(out: Path, transport: str) -> Run:
    return Run(out, *run_case(GATE, out, *COARSE_GATE, options=["--transport", transport], timeout=900))
