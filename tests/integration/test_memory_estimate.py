"""The start-up estimate (app/sanity.py) against a real run: the dam break at 214 418 fluid-side particles
(numerics.dx = 0.00045625, 64 times the standard's), two steps in one process (the first step alone peaks lower, at
506 MiB), its peak RSS as the kernel counts it (ru_maxrss) and the result.h5 it wrote. Measured when the estimate
was refitted (2026-12-22): 902 MiB against 975 estimated with numba's cache warm, 1108-1215 MiB with it cold (a
fresh clone's first run compiles in the process), 28.14 MiB of result.h5 against 28.17 (benchmarks/memory.py,
benchmarks/results/memory.jsonl). 13-36 s, as busy as the machine is."""
import os
import subprocess
import sys

import pytest

from sphfsi.app.sanity import estimate_case
from sphfsi.core.case import load_case
from support.cli import sets
from support.paths import DAM, ROOT

OVERRIDES = ["numerics.dx=0.00045625", "case.end_time=0.002", "output.interval=0.002", "output.probe_interval=0.001"]


@pytest.fixture(scope="module")
def measured(tmp_path_factory):
    out = tmp_path_factory.mktemp("memory") / "run"
    with open(out.parent / "stderr.txt", "w") as err:
        child = subprocess.Popen([sys.executable, "-m", "sphfsi", "run", str(DAM), "--out", str(out), "--quiet",
                                  "--transport", "inprocess", *sets(*OVERRIDES)], cwd=ROOT,
                                 stdout=subprocess.DEVNULL, stderr=err)
        _, status, usage = os.wait4(child.pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0, (out.parent / "stderr.txt").read_text()
    case, _ = load_case(DAM, OVERRIDES)
    return {"peak_rss": usage.ru_maxrss * 1024, "result_h5": (out / "result.h5").stat().st_size,
            "estimate": estimate_case(case, "inprocess")}


def test_the_memory_estimate_is_within_a_factor_2_of_the_runs_peak_rss(measured):
    est = measured["estimate"]
    assert sum(est.particles.values()) == 216_338
    ratio = est.memory_bytes / measured["peak_rss"]
    assert 0.5 <= ratio <= 2.0, ratio


def test_the_result_file_estimate_is_within_10_percent_of_the_file_written(measured):
    ratio = measured["estimate"].result_bytes / measured["result_h5"]
    assert 0.9 <= ratio <= 1.1, ratio
