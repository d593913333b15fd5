"""Cost of the ISPH fluid step at about 10k, 40k and 160k fluid particles, and the PPE's share of it.

    python benchmarks/fluid_step.py [--sizes 70 140 280] [--steps 20] [--threads 2,1]

Scene: the dam break of cases/dam_break.toml scaled to n x 2n fluid particles (column L x 2L, tank 4L long,
default parts: free-surface shifting, kernel correction, AMG PPE to the default rtol), numba's parallel loops on.
The first 5 steps (compilation, start-up) are not timed; then `--steps` steps of the collapsing column are.
Reports wall time per step, particle-steps per second, PPE time share and iterations, and the growth exponent
of the cost per step between sizes (target: no faster than N^1.1), at each thread count of `--threads`, one
after the other (the same steps of the same particles: the numbers do not depend on the count); the two-thread
speed-up is the ratio of their times. Appends to benchmarks/results/fluid_step.jsonl
and rewrites benchmarks/results/fluid_step.md.
"""
import argparse
import math
import platform
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

import sphfsi  # noqa: E402,F401  (limits BLAS threads before numpy loads)
import numba  # noqa: E402
import numpy as np  # noqa: E402

from sphfsi.fluid_service.scene import build_solver  # noqa: E402
from sphfsi.core.case import load_case  # noqa: E402
from results_io import record_result  # noqa: E402  (benchmarks/, beside this script)


def measure(n, steps, thread_counts):
    L = 0.146
    dx = L / n
    case, _ = load_case(ROOT / "cases" / "dam_break.toml", [f"numerics.dx={dx!r}"])
    total, ppe, iters = {}, {}, {}
    for k in thread_counts:      # the same steps of the same scene (the numbers do not depend on the count)
        numba.set_num_threads(k)
        solver = build_solver(case, "bench")
        for _ in range(5):
            solver.step(solver.time_step())
        total[k] = ppe[k] = 0.0
        iters[k] = []
        for _ in range(steps):
            dt = solver.time_step()
            t0 = time.perf_counter()
            info = solver.step(dt)
            total[k] += time.perf_counter() - t0
            ppe[k] += info["ppe_seconds"]
            iters[k].append(info["ppe_iterations"])
    numba.set_num_threads(max(thread_counts))
    N = len(solver.x)
    main = thread_counts[-1]
    row = {"n_across": n, "fluid_particles": N, "boundary_particles": sum(len(b) for b in solver.boundaries),
           "steps": steps, "threads": main, "seconds_per_step": total[main] / steps,
           "particle_steps_per_s": N * steps / total[main], "ppe_share": ppe[main] / total[main],
           "ppe_iterations_mean": float(np.mean(iters[main])),
           "seconds_per_step_by_threads": {str(k): v / steps for k, v in total.items()}}
    if 1 in total and len(total) > 1:
        row["speedup_vs_1_thread"] = total[1] / total[main]
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[70, 140, 280])
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--threads", default=f"1,{numba.config.NUMBA_NUM_THREADS}",
                    help="thread counts, the last the one the table's other columns are of")
    args = ap.parse_args()
    counts = list(dict.fromkeys(int(k) for k in args.threads.split(",")))
    rows = []
    for n in args.sizes:
        r = measure(n, args.steps, counts)
        rows.append(r)
        print(r, flush=True)
    for a, b in zip(rows, rows[1:]):
        b["exponent_vs_previous"] = math.log(b["seconds_per_step"] / a["seconds_per_step"]) / \
            math.log(b["fluid_particles"] / a["fluid_particles"])
    record = {"date": time.strftime("%Y-%m-%d %H:%M"), "machine": platform.machine(), "threads": counts[-1],
              "thread_counts": counts, "rows": rows}
    lines = ["| fluid particles | boundary particles | s/step | particle-steps/s | PPE share | PPE iterations | "
             "cost exponent vs previous | s/step on 1 thread | speed-up of the last count |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        e = r.get("exponent_vs_previous")
        one = r["seconds_per_step_by_threads"].get("1")
        up = r.get("speedup_vs_1_thread")
        lines.append(f"| {r['fluid_particles']} | {r['boundary_particles']} | {r['seconds_per_step']:.4f} | "
                     f"{r['particle_steps_per_s']:.3g} | {100 * r['ppe_share']:.0f} % | "
                     f"{r['ppe_iterations_mean']:.1f} | {'-' if e is None else f'{e:.2f}'} | "
                     f"{'-' if one is None else f'{one:.4f}'} | {'-' if up is None else f'{up:.2f}'} |")
    record_result("fluid_step", record,
                  f"{record['date']}, {record['threads']} numba threads\n\n" + "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
