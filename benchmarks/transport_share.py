"""What the ZeroMQ transport costs in every shipped case: its share of the run's wall time, read from the run's
own run.json (transport_costs: per participant the requests, their round trips and the services' busy time).

    python benchmarks/transport_share.py [--cases NAME,NAME] [--whole]

Each case runs as a user runs it (`sphfsi run CASE --transport zmq --quiet`, services launched on the loopback
with a password of the launch's), over its whole run or, for the longer ones, its first `end_time` seconds
below (the transport's cost per request does not grow with the run; its share is smallest where the steps are
dearest); `--whole` runs every case to its own end time (the gate's two to three minutes), the main job as
`make demo` runs it. The transport's cost is the round trips less the services' busy time: encoding, the
sockets, the threads waking; its share is that over run.json's wall_time (the run loop; the services' start-up
is reported beside it, not in it). The main job (the gate at dx = 2.5 mm, `make demo`) is measured beside the
shipped files.

Writes benchmarks/results/transport_share.md, or transport_share_whole.md with `--whole` (and appends to the
.jsonl of the same name).
"""
import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).parent))

from results_io import record_result  # noqa: E402  (benchmarks/)

# name -> (case file, overrides): whole runs where they take a minute or less, else their first part, with the
# checkpoints as often as in the whole run (their default interval is a twentieth of the end time)
CASES = {
    "oscillating_plate": ("oscillating_plate.toml", ()),
    "hydrostatic_tank": ("hydrostatic_tank.toml", ("case.end_time=0.5", "output.checkpoint_interval=0.1")),
    "dam_break": ("dam_break.toml", ()),
    "elastic_gate": ("elastic_gate.toml", ("case.end_time=0.04", "output.checkpoint_interval=0.02")),
    "elastic_baffle": ("elastic_baffle.toml", ("case.end_time=0.06", "output.checkpoint_interval=0.03")),
    "main job (gate at dx 2.5 mm)": ("elastic_gate.toml", ("numerics.dx=0.0025", "case.end_time=0.1",
                                                           "output.checkpoint_interval=0.02")),
}
RESOLUTION = ("numerics.dx",)   # the overrides --whole keeps: they make the case what it is (the main job)


def whole_run(overrides) -> tuple:
    """The overrides of a case's whole run: its resolution kept, its end time and checkpoints its own."""
    return tuple(o for o in overrides if o.split("=")[0] in RESOLUTION)


def run(case: str, overrides, out: Path) -> tuple[dict, float]:
    cmd = [sys.executable, "-m", "sphfsi", "run", str(ROOT / "cases" / case), "--out", str(out), "--quiet",
           "--overwrite", "--transport", "zmq"]
    for o in overrides:
        cmd += ["--set", o]
    t0 = time.perf_counter()
    result = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    elapsed = time.perf_counter() - t0
    if result.returncode != 0:
        raise SystemExit(f"{case}: exit {result.returncode}: {result.stderr.strip()[-2000:]}")
    return json.loads((out / "run.json").read_text()), elapsed


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated names of CASES")
    ap.add_argument("--whole", action="store_true", help="every case to its own end time")
    args = ap.parse_args()
    rows, records = [], []
    for name in args.cases.split(","):
        case, overrides = CASES[name]
        if args.whole:
            overrides = whole_run(overrides)
        with tempfile.TemporaryDirectory(prefix="bench_share_") as tmp:
            info, elapsed = run(case, overrides, Path(tmp) / "run")
        costs = info["transport_costs"]
        wall = info["wall_time"]
        requests = sum(c["requests"] for c in costs.values())
        overhead = sum(c["overhead_s"] for c in costs.values())
        busy = {k: c["busy_s"] for k, c in costs.items()}
        record = {"date": time.strftime("%Y-%m-%d %H:%M"), "case": name, "file": case, "overrides": list(overrides),
                  "end_time": info["case"].get("end_time") if isinstance(info.get("case"), dict) else None,
                  "wall_s": wall, "elapsed_s": elapsed, "requests": requests, "overhead_s": overhead,
                  "share": overhead / wall, "ms_per_request": 1000 * overhead / max(requests, 1), "busy_s": busy,
                  "thread_use": info.get("thread_use"), "whole": args.whole}
        records.append(record)
        rows.append(f"| {name} | {' '.join(overrides) or 'as shipped'} | {wall:.1f} | {requests} | {overhead:.2f} | "
                    f"{100 * overhead / wall:.1f} % | {record['ms_per_request']:.2f} | "
                    + ", ".join(f"{k} {v:.1f}" for k, v in sorted(busy.items())) + f" | {elapsed - wall:.1f} |")
        print(rows[-1], flush=True)
    md = (f"# The ZeroMQ transport's share of every shipped case ({time.strftime('%Y-%m-%d %H:%M')}, 2 cores)\n\n"
          f"`python benchmarks/transport_share.py{' --whole' if args.whole else ''}`: each case run once as "
          "`sphfsi run CASE --transport zmq`; the "
          "transport is the round trips less the services' busy time, from the run's own run.json.\n\n"
          "| case | run | wall [s] | requests | transport [s] | share | ms per request | services busy [s] | "
          "start-up and plots outside the wall [s] |\n|---|---|---|---|---|---|---|---|---|\n" + "\n".join(rows)
          + "\n")
    name = "transport_share_whole" if args.whole else "transport_share"
    for i, record in enumerate(records):
        record_result(name, record, md if i == len(records) - 1 else None)
    print(md)


if __name__ == "__main__":
    main()
