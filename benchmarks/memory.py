"""Peak memory of real runs, the measurement behind app/sanity.py's per-particle costs.

    python benchmarks/memory.py CASE.toml [--transport inprocess|zmq] [--set key=value ...] [--label NAME]

Runs `sphfsi run CASE --quiet` in a child process and samples, every 20 ms, the resident set (RSS) and the
proportional set (PSS: shared pages split between the processes that map them) of the child and of every process
below it (the launched services), summed. The peak of each sum is reported, and the exact peak RSS the kernel
counts (ru_maxrss through wait4: the child's in one process; with services, the largest of the coupler's and the
services'). Appends a record to benchmarks/results/memory.jsonl with the particle counts of app/sanity.py's
estimate, the estimate itself and the result.h5 size against its estimate (the estimates of the records there are
those of the constants as fitted to them). Linux only (/proc). In one process compare peak_rss_child with the
estimate, over ZeroMQ peak_rss_tree.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from results_io import record_result  # noqa: E402  (benchmarks/, beside this script)

from sphfsi.app.sanity import estimate_case  # noqa: E402
from sphfsi.core.case import load_case  # noqa: E402

PAGE = os.sysconf("SC_PAGE_SIZE")


def _children() -> dict[int, list[int]]:
    tree: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        tree.setdefault(ppid, []).append(int(entry))
    return tree


def _tree(pid: int) -> list[int]:
    tree, out, todo = _children(), [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo.extend(tree.get(p, []))
    return out


def _rss_pss(pid: int) -> tuple[int, int]:
    try:
        with open(f"/proc/{pid}/smaps_rollup") as f:
            values = {line.split(":")[0]: int(line.split()[1]) * 1024 for line in f if line.split()[-1] == "kB"}
        return values.get("Rss", 0), values.get("Pss", 0)
    except (OSError, ValueError, IndexError):
        return 0, 0


def measure(case_file: str, transport: str, overrides: list[str]) -> dict:
    with tempfile.TemporaryDirectory(prefix="sphfsi_mem_") as tmp:
        out = Path(tmp) / "run"
        cmd = [sys.executable, "-m", "sphfsi", "run", case_file, "--out", str(out), "--quiet",
               "--transport", transport] + [a for o in overrides for a in ("--set", o)]
        start = time.perf_counter()
        child = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        peak_rss = peak_pss = processes = 0
        while True:
            done, status, usage = os.wait4(child.pid, os.WNOHANG)
            if done:
                break
            pids = _tree(child.pid)
            sums = [_rss_pss(p) for p in pids]
            peak_rss = max(peak_rss, sum(s[0] for s in sums))
            peak_pss = max(peak_pss, sum(s[1] for s in sums))
            processes = max(processes, len(pids))
            time.sleep(0.02)
        wall = time.perf_counter() - start
        err = child.stderr.read().decode()
        code = os.waitstatus_to_exitcode(status)
        if code != 0:
            raise SystemExit(f"run failed ({code}): {err}")
        h5 = (out / "result.h5").stat().st_size
        rows = sum(1 for _ in open(out / "probes.csv")) - 1
    case, _ = load_case(ROOT / case_file if not Path(case_file).is_absolute() else case_file, overrides)
    est = estimate_case(case, transport=transport)
    return {"case": case_file, "overrides": overrides, "transport": transport, "wall_s": round(wall, 2),
            "processes": processes, "peak_rss_child": usage.ru_maxrss * 1024, "peak_rss_tree": peak_rss,
            "peak_pss_tree": peak_pss, "particles": est.particles, "memory_estimate": est.memory_bytes,
            "result_h5": h5, "result_h5_estimate": est.result_bytes, "frames": est.frames,
            "probe_rows": rows, "probe_rows_estimate": est.probe_rows}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("case")
    ap.add_argument("--transport", default="inprocess", choices=("inprocess", "zmq"))
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--label", default="")
    args = ap.parse_args()
    row = measure(args.case, args.transport, args.overrides)
    record = {"label": args.label, "time": time.strftime("%Y-%m-%d %H:%M:%S"), **row}
    path = record_result("memory", record)
    mib = 1 << 20
    print(f"{args.case} {' '.join(args.overrides)} [{args.transport}]: particles {row['particles']}; peak RSS "
          f"{row['peak_rss_child'] / mib:.0f} MiB (child), {row['peak_rss_tree'] / mib:.0f} MiB (tree of "
          f"{row['processes']}), PSS {row['peak_pss_tree'] / mib:.0f} MiB; estimate {row['memory_estimate'] / mib:.0f}"
          f" MiB; result.h5 {row['result_h5'] / mib:.2f} MiB, estimate {row['result_h5_estimate'] / mib:.2f} MiB; "
          f"{row['wall_s']} s; appended to {path}")


if __name__ == "__main__":
    main()
