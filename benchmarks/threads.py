"""numba's threads with and without a process competing for the cores: which threading layer, wait policy and
thread count lose least when the machine is not the run's alone.

    python benchmarks/threads.py [--case cases/oscillating_plate.toml] [--set KEY=VALUE ...] [--repeats 2]
                                 [--variants NAME,NAME] [--transport inprocess] [--competitors 0,1]

Each variant is a set of environment variables for `sphfsi run` (a fresh process each time, so that numba and
its OpenMP runtime read them at start); each is run idle and beside `--competitors` busy processes (`python -c
"while True: pass"`, started before and killed after the run), all variants alternated within a repeat, best of
the repeats kept (wall_time of run.json: the run loop, start-up and compilation excluded). Default: the plate at
dx = 2.5 mm to 0.05 s in process, where the issue measured 2.79 s on 1 thread and 5.05 s on 2 beside one busy
process.

Writes benchmarks/results/threads.md (and appends to threads.jsonl).
"""
import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).parent))

from results_io import record_result  # noqa: E402  (benchmarks/)

# name -> (what it is, environment)
VARIANTS = {
    "1 thread": ("NUMBA_NUM_THREADS=1", {"NUMBA_NUM_THREADS": "1"}),
    "2 omp": ("OpenMP (libgomp), its default wait policy", {"NUMBA_NUM_THREADS": "2",
                                                             "NUMBA_THREADING_LAYER": "omp"}),
    "2 omp passive": ("OpenMP, OMP_WAIT_POLICY=passive (workers sleep at once)",
                      {"NUMBA_NUM_THREADS": "2", "NUMBA_THREADING_LAYER": "omp", "OMP_WAIT_POLICY": "passive"}),
    "2 omp spin 20k": ("OpenMP, GOMP_SPINCOUNT=20000 (the services' setting)",
                       {"NUMBA_NUM_THREADS": "2", "NUMBA_THREADING_LAYER": "omp", "GOMP_SPINCOUNT": "20000"}),
    "2 omp spin 300": ("OpenMP, GOMP_SPINCOUNT=300", {"NUMBA_NUM_THREADS": "2", "NUMBA_THREADING_LAYER": "omp",
                                                     "GOMP_SPINCOUNT": "300"}),
    "2 omp spin 3000": ("OpenMP, GOMP_SPINCOUNT=3000", {"NUMBA_NUM_THREADS": "2", "NUMBA_THREADING_LAYER": "omp",
                                                       "GOMP_SPINCOUNT": "3000"}),
    "2 workqueue": ("numba's own workqueue layer", {"NUMBA_NUM_THREADS": "2",
                                                    "NUMBA_THREADING_LAYER": "workqueue"}),
    # the `tbb` wheel puts libtbb.so.12 in <venv>/lib, where numba's tbbpool does not look by itself
    "2 tbb": ("Intel TBB (work stealing)", {"NUMBA_NUM_THREADS": "2", "NUMBA_THREADING_LAYER": "tbb",
                                            "LD_LIBRARY_PATH": str(Path(sys.prefix) / "lib")}),
    "default": ("what `sphfsi run` does by itself", {}),
}
DEFAULT_SETS = ("numerics.dx=0.0025", "case.end_time=0.05")


def _run(case: str, sets, transport: str, env: dict, out: Path) -> float:
    cmd = [sys.executable, "-m", "sphfsi", "run", case, "--out", str(out), "--quiet", "--overwrite",
           "--transport", transport]
    for s in sets:
        cmd += ["--set", s]
    full = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "OMP_", "GOMP_", "SPHFSI_THREADS"))}
    result = subprocess.run(cmd, env={**full, **env}, capture_output=True, text=True, cwd=ROOT)
    if result.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} with {env}: exit {result.returncode}: {result.stderr[-2000:]}")
    return float(json.loads((out / "run.json").read_text())["wall_time"])


def _competitors(n: int) -> list[subprocess.Popen]:
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    time.sleep(0.3)
    return procs


def _stop(procs) -> None:
    for p in procs:
        p.kill()
        p.wait()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="cases/oscillating_plate.toml")
    ap.add_argument("--set", dest="sets", action="append", default=None)
    ap.add_argument("--transport", default="inprocess")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--competitors", default="0,1")
    ap.add_argument("--name", default="threads", help="results file name (benchmarks/results/NAME.md)")
    args = ap.parse_args(argv)
    sets = tuple(args.sets) if args.sets else DEFAULT_SETS
    names = [v.strip() for v in args.variants.split(",") if v.strip()]
    loads = [int(c) for c in args.competitors.split(",")]
    best: dict[tuple[str, int], float] = {}
    with tempfile.TemporaryDirectory(prefix="sphfsi_threads_") as tmp:
        _run(args.case, sets, args.transport, VARIANTS["default"][1], Path(tmp) / "warm")   # compile once
        for r in range(args.repeats):
            for load in loads:
                for name in names:
                    procs = _competitors(load)
                    try:
                        wall = _run(args.case, sets, args.transport, VARIANTS[name][1], Path(tmp) / "r")
                    finally:
                        _stop(procs)
                    best[name, load] = min(best.get((name, load), float("inf")), wall)
                    print(f"repeat {r + 1}: {name:16s} beside {load} busy: {wall:7.2f} s", flush=True)
    one = {load: best.get(("1 thread", load)) for load in loads}
    lines = [f"# numba threads beside competing processes ({time.strftime('%Y-%m-%d')}, {platform.node()}, "
             f"{os.cpu_count()} cores)", "",
             f"`python benchmarks/threads.py --case {args.case} {' '.join('--set ' + s for s in sets)} "
             f"--transport {args.transport}`: the run loop's wall time (run.json), best of {args.repeats}, variants "
             f"alternated; a competitor is `python -c \"while True: pass\"`.", "",
             "| variant | what | " + " | ".join(f"{n} busy [s] | vs 1 thread" for n in loads) + " |",
             "|---|---|" + "---|---|" * len(loads)]
    for name in names:
        cells = []
        for load in loads:
            w = best[name, load]
            ratio = w / one[load] if one[load] else float("nan")
            cells.append(f"{w:.2f} | {ratio:.2f}")
        lines.append(f"| {name} | {VARIANTS[name][0]} | " + " | ".join(cells) + " |")
    summary = "\n".join(lines) + "\n"
    print(summary)
    record_result(args.name, {"date": time.strftime("%Y-%m-%d %H:%M"), "case": args.case, "sets": list(sets),
                              "transport": args.transport, "repeats": args.repeats,
                              "best": {f"{n}|{load}": w for (n, load), w in best.items()}}, summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
