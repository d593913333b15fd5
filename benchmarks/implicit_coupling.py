"""Coupling variants on the gate and the baffle: iterations per window, wall time and the peak (the implicit
scheme's accelerations, and the explicit scheme with the fluid's Robin interface).

    python benchmarks/implicit_coupling.py [--cases gate,baffle] [--variants NAME,...] [--gate-dx 0.0025]
                                           [--baffle-dx 0.0073] [--end-time T] [--name implicit_coupling]

Each variant is a set of case keys ([coupling] and [coupling.acceleration]) run with `sphfsi run --transport
inprocess --threads 1` (one thread: two variants' times are comparable on a machine that is not idle); variants
alternated within each case. Reported per run: windows, mean evaluations per window (run.json coupling_summary),
how many windows needed one, the first guess's residual (median over windows, from steps_coupling.csv), wall time,
and the validation's peak (gate: tip x and its time; baffle: its tip's peak). Default: the draft resolutions
to their case's end time, where all variants are cheap enough to run side by side.

Writes benchmarks/results/NAME.md (and appends to NAME.jsonl).
"""
import argparse
import csv
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).parent))

from results_io import RESULTS, record_result  # noqa: E402  (benchmarks/)

CASES = {"gate": ROOT / "cases" / "elastic_gate.toml", "baffle": ROOT / "cases" / "elastic_baffle.toml"}
# every variant spells out the keys the defaults changed in (so that it means the same after a change): the
# scheme and the fluid's interface condition (the gate's default became explicit with the Robin interface on
# 2026-12-18, the baffle's implicit with it and the second-order guess on 2026-12-22), the first guess, the
# acceleration's reuse and scaling (a key given twice: the later one holds)
_IMPLICIT = ("coupling.scheme=implicit", "coupling.interface=dirichlet", "coupling.predictor=velocity")
_PLAIN = (*_IMPLICIT, "coupling.acceleration.reuse_windows=0", "coupling.acceleration.scaling=none")
VARIANTS = {
    "iqn_ils": ("IQN-ILS, no reuse, velocities in m/s (the default until 2026-12)", _PLAIN),
    "reuse 5": ("IQN-ILS reusing the last 5 windows' columns", (*_IMPLICIT, "coupling.acceleration.reuse_windows=5",
                                                              "coupling.acceleration.scaling=none")),
    "scaled": ("IQN-ILS, velocities times the window length", (*_IMPLICIT, "coupling.acceleration.reuse_windows=0",
                                                             "coupling.acceleration.scaling=window")),
    "scaled + reuse 5": ("both", (*_IMPLICIT, "coupling.acceleration.scaling=window",
                                  "coupling.acceleration.reuse_windows=5")),
    "scaled + reuse 10": ("both, 10 windows (the implicit scheme's default)",
                          (*_IMPLICIT, "coupling.acceleration.scaling=window", "coupling.acceleration.reuse_windows=10")),
    "scaled + reuse 20": ("both, 20 windows", (*_IMPLICIT, "coupling.acceleration.scaling=window",
                                               "coupling.acceleration.reuse_windows=20")),
    "2nd-order guess": ("first guess to second order", (*_PLAIN, "coupling.predictor=acceleration")),
    "scaled + reuse 5 + 2nd order": ("all three", (*_IMPLICIT, "coupling.acceleration.scaling=window",
                                                   "coupling.acceleration.reuse_windows=5",
                                                   "coupling.predictor=acceleration")),
    "aitken": ("Aitken relaxation", ("coupling.acceleration.kind=aitken", *_PLAIN)),
    "AMG every step": ("the implicit default (scaled + reuse 10), a new AMG hierarchy every fluid step",
                                          (*_IMPLICIT, "coupling.acceleration.scaling=window",
                                           "coupling.acceleration.reuse_windows=10",
                                           "fluid.pressure_solver.amg_reuse=1")),
    "tolerance 1e-5": ("the implicit default at a ten times tighter tolerance: how far the converged answer moves",
                       (*_IMPLICIT, "coupling.acceleration.scaling=window", "coupling.acceleration.reuse_windows=10",
                        "coupling.tolerance=1e-5")),
    "scaled + reuse 10 + 2nd order": ("the implicit default, first guess to second order",
                                      (*_IMPLICIT, "coupling.acceleration.scaling=window",
                                       "coupling.acceleration.reuse_windows=10", "coupling.predictor=acceleration")),
    "implicit Robin": ("implicit, the fluid's Robin interface (the structure's inertia in its pressure, the change "
                       "of the force from the last evaluation's), plain iteration",
                       ("coupling.scheme=implicit", "coupling.interface=robin", "coupling.predictor=velocity")),
    "implicit Robin + 2nd order": ("the same, first guess to second order",
                                   ("coupling.scheme=implicit", "coupling.interface=robin",
                                    "coupling.predictor=acceleration")),
    "explicit Robin": ("explicit, one pass per window, the structure's inertia in the fluid's pressure",
                        ("coupling.scheme=explicit", "coupling.interface=robin")),
    "explicit Dirichlet": ("explicit, one pass per window, the fluid given the structure's velocity",
                            ("coupling.scheme=explicit", "coupling.interface=dirichlet")),
}


def _run(case: Path, sets, out: Path) -> dict:
    cmd = [sys.executable, "-m", "sphfsi", "run", str(case), "--out", str(out), "--quiet", "--overwrite",
           "--transport", "inprocess", "--threads", "1"]
    for s in sets:
        cmd += ["--set", s]
    result = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    run = json.loads((out / "run.json").read_text()) if (out / "run.json").exists() else {}
    row = {"status": run.get("status", f"exit {result.returncode}"), "exit": result.returncode,
           "message": run.get("message", result.stderr.strip().splitlines()[-1] if result.stderr.strip() else "")}
    if not run:
        return row
    summary = run.get("coupling_summary", {})
    with open(out / "steps_coupling.csv") as f:
        windows = list(csv.DictReader(f))
    first = [float(w["first_residual"]) for w in windows if w.get("first_residual")]
    row.update(wall_s=float(run.get("wall_time", float("nan"))), windows=summary.get("windows"),
               mean_iterations=summary.get("mean_iterations"), not_converged=summary.get("not_converged"),
               one_pass=sum(1 for w in windows if int(w["iterations"]) == 1) / max(1, len(windows)),
               first_residual_median=statistics.median(first) if first else None)
    with open(out / "probes.csv") as f:   # the tip probe: the first displacement column
        probes = list(csv.DictReader(f))
    tip = next(c for c in probes[0] if c.endswith("_x") and not c.startswith("interface"))
    peak = max(probes, key=lambda r: float(r[tip]))
    row["peak"] = {"peak_x_m": float(peak[tip]), "peak_x_time_s": float(peak["t"])}
    row["tip_x"] = [float(r[tip]) for r in probes]   # the history, to compare variants whole
    return row


def _history_difference(ref, row) -> str:
    both = min(len(ref or []), len(row.get("tip_x") or []))
    return f"{1000 * max(abs(a - b) for a, b in zip(ref[:both], row['tip_x'][:both])):.2f} mm" if both else ""


def table(rows, command: str) -> str:
    """The summary of a run's rows (also rebuilt from a recorded run: --table-only)."""
    tight = {r["case"]: r.get("tip_x") for r in rows if r["variant"] == TIGHT}
    lines = [f"# Coupling variants ({time.strftime('%Y-%m-%d')}, {platform.node()}, {os.cpu_count()} cores)",
             "", f"`{command}`, in process on one thread, one run each, variants alternated. Iterations: evaluations "
             "of the fluid and the solid per window. Tip histories: the largest difference of the tip's x over the "
             f"run, against the case's first variant and, where it ran, against '{TIGHT}' (the answer the "
             "tolerance converges to, nearest).", "",
             "| case | variant | status | windows | iterations / window | one pass | first residual (median) | "
             "wall [s] | peak | tip history vs the first variant | vs tolerance 1e-5 |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    first = {}
    for r in rows:
        ref = first.setdefault(r["case"], r.get("tip_x"))
        peak = r.get("peak", {})
        peak_text = ", ".join(f"{k} {v * 1000:.2f} mm" if not k.endswith("time_s") else f"at {v:.3f} s"
                              for k, v in peak.items())
        lines.append(f"| {r['case']} | {r['variant']} | {r['status']} | {r.get('windows', '')} | "
                     f"{r.get('mean_iterations') or float('nan'):.2f} | {100 * r.get('one_pass', 0):.0f} % | "
                     f"{r.get('first_residual_median') or float('nan'):.2g} | {r.get('wall_s', float('nan')):.1f} | "
                     f"{peak_text} | {_history_difference(ref, r)} | "
                     f"{_history_difference(tight[r['case']], r) if r['case'] in tight else ''} |")
    return "\n".join(lines) + "\n"


TIGHT = "tolerance 1e-5"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="gate,baffle")
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--gate-dx", default="0.0025")
    ap.add_argument("--baffle-dx", default="0.0073")
    ap.add_argument("--end-time", default=None, help="case.end_time for every run (default: each case's own)")
    ap.add_argument("--name", default="implicit_coupling")
    ap.add_argument("--table-only", action="store_true",
                    help="rewrite NAME.md from the last run recorded in NAME.jsonl, running nothing")
    args = ap.parse_args(argv)
    if args.table_only:
        last = json.loads((RESULTS / f"{args.name}.jsonl").read_text().splitlines()[-1])
        command = f"python benchmarks/implicit_coupling.py {' '.join(_quoted(a) for a in last['argv'])}"
        (RESULTS / f"{args.name}.md").write_text(table(last["rows"], command))
        return 0
    names = [v.strip() for v in args.variants.split(",") if v.strip()]
    rows = []
    with tempfile.TemporaryDirectory(prefix="sphfsi_implicit_") as tmp:
        for case in [c.strip() for c in args.cases.split(",") if c.strip()]:
            base = [f"numerics.dx={args.gate_dx if case == 'gate' else args.baffle_dx}"]
            if args.end_time:
                base.append(f"case.end_time={args.end_time}")
            for name in names:
                row = {"case": case, "variant": name, **_run(CASES[case], [*base, *VARIANTS[name][1]],
                                                              Path(tmp) / f"{case}_{len(rows)}")}
                rows.append(row)
                print(json.dumps({k: v for k, v in row.items() if k != "tip_x"}), flush=True)
    summary = table(rows, f"python benchmarks/implicit_coupling.py {' '.join(_quoted(a) for a in sys.argv[1:])}")
    print(summary)
    record_result(args.name, {"date": time.strftime("%Y-%m-%d %H:%M"), "argv": sys.argv[1:], "rows": rows}, summary)
    return 0


def _quoted(arg: str) -> str:
    return f'"{arg}"' if any(c in arg for c in " ,+") else arg


if __name__ == "__main__":
    sys.exit(main())
