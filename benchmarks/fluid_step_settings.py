"""What the fluid's settings cost per step: the dam break's step with the earlier method (Eq. 12's rows, the dry
wall in the classes and the shift, Eq. 17's source, the shift per step) against the default one (the consistent
rows, the wetted walls, the relaxed source, the shift per time) and the dam break case's own (the same with Eq. 8).

    python benchmarks/fluid_step_settings.py [--across 40 140] [--steps 30] [--repeats 3] [--threads 1]

Each setting's solver steps the same collapsing column (5 steps not timed, then `--steps` timed), the settings
alternated within each repeat so that a slow spell of the machine falls on all of them; the best of the repeats
per setting, and its ratio to the earlier method's. Writes benchmarks/results/fluid_step_settings.md (and
appends to .jsonl).
"""
import argparse
import platform
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

import sphfsi  # noqa: E402,F401  (limits BLAS threads before numpy loads)
import numba  # noqa: E402

from sphfsi.core.case import load_case  # noqa: E402
from sphfsi.fluid_service.scene import build_solver  # noqa: E402
from results_io import record_result  # noqa: E402  (benchmarks/)

SETTINGS = {
    "earlier method": ["fluid.laplacian=standard", "fluid.dry_wall=included", "fluid.divergence_relaxation=0",
                       'fluid.shifting_per="step"', 'fluid.pressure_gradient="difference"'],
    "default": ['fluid.pressure_gradient="difference"'],
    "dam break case (Eq. 8)": [],
}


def time_steps(across: int, overrides, steps: int) -> float:
    case, _ = load_case(ROOT / "cases" / "dam_break.toml", [f"numerics.dx={0.146 / across!r}", *overrides])
    solver = build_solver(case, "bench")
    for _ in range(5):
        solver.step(solver.time_step())
    t0 = time.perf_counter()
    for _ in range(steps):
        solver.step(solver.time_step())
    return (time.perf_counter() - t0) / steps


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--across", type=int, nargs="+", default=[40, 140])
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    numba.set_num_threads(args.threads)
    best = {}
    for across in args.across:
        for _ in range(args.repeats):
            for name, overrides in SETTINGS.items():
                t = time_steps(across, overrides, args.steps)
                key = (across, name)
                best[key] = min(best.get(key, float("inf")), t)
    lines = [f"# The fluid step's cost by setting ({time.strftime('%Y-%m-%d %H:%M')}, {platform.node()})", "",
             f"`python benchmarks/fluid_step_settings.py --across {' '.join(map(str, args.across))} --steps "
             f"{args.steps} --repeats {args.repeats} --threads {args.threads}`: the dam break's step, the best of "
             "the repeats, the settings alternated within each.", "",
             "| particles across L | setting | ms per step | vs the earlier method |", "|---|---|---|---|"]
    for across in args.across:
        base = best[(across, "earlier method")]
        for name in SETTINGS:
            t = best[(across, name)]
            lines.append(f"| {across} | {name} | {1000 * t:.2f} | {t / base:.3f} |")
    text = "\n".join(lines) + "\n"
    record_result("fluid_step_settings", {"across": args.across, "steps": args.steps, "threads": args.threads,
                                          "best_s": {f"{a}|{n}": t for (a, n), t in best.items()}}, text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
