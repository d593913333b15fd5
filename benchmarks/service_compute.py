"""Does a participant compute slower as a service than in process? Measured two ways that the machine's spells
blur less than they blur a comparison of whole runs:

    python benchmarks/service_compute.py [--windows 400] [--repeats 3] [--end-time 0.1] [--dx 0.0025]

1. Lockstep: the elastic gate at `--dx` built twice, its solid and fluid in this process and as launched
   services, both pairs coupled by the explicit scheme's window (kinematics to the fluid, its advance, its
   loads to the solid, the solid's advance) through the same windows, one pair's window after the other's (the
   same numbers: their loads are compared to the bit at every window), so that both meet the machine in the
   same moment. Both on 2 threads (SPHFSI_THREADS=2: each side's thread governor would otherwise count the
   other side as a competing process). The ratio is of a service's advance time (its replies' busy time) to
   the in-process advance's, summed over the windows after the first 20 and per window.
2. The spread of whole runs: `python -m sphfsi run` of the gate to `--end-time`, in process twice and over
   ZeroMQ twice per repeat, alternated (each a process of its own, as transport.py runs them); each
   participant's own time from run.json's transport costs. The ratio within a pair of identical runs (in
   process / in process, ZeroMQ / ZeroMQ) is what the spells alone give; the pair in process / ZeroMQ is
   transport.py's measurement.
Appends to benchmarks/results/service_compute.jsonl and rewrites benchmarks/results/service_compute.md.
"""
import argparse
import os
import time

os.environ["SPHFSI_THREADS"] = "2"   # before the package decides its threads; launched services inherit it

import sphfsi  # noqa: E402,F401  (limits BLAS threads before numpy loads)
import numpy as np  # noqa: E402
from sphfsi.app.api import load_case  # noqa: E402
from sphfsi.coupler.launcher import remote_participants  # noqa: E402
from sphfsi.fluid_service.participant import FluidParticipant  # noqa: E402
from sphfsi.solid_service.participant import SolidParticipant  # noqa: E402
from gate_runs import GATE, alternate_runs  # noqa: E402  (benchmarks/)
from results_io import record_result  # noqa: E402  (benchmarks/, beside this script)

SKIP = 20   # the first windows: kernels still being loaded, the flow starting


def _advance_busy(remote) -> float:
    return remote.transport_stats()["by_operation"].get("advance", {}).get("busy_s", 0.0)


def lockstep(windows: int, dx: float) -> dict:
    loaded = load_case(GATE, [f"numerics.dx={dx!r}"])
    local = {"solid": SolidParticipant(loaded.case, loaded.source),
             "fluid": FluidParticipant(loaded.case, loaded.source)}
    particles = {k: p.initialise()["particles"] for k, p in local.items()}
    own = {(side, kind): [] for side in ("service", "inprocess") for kind in ("solid", "fluid")}

    def timed_local(kind, t_next):
        start = time.perf_counter()
        local[kind].advance(t_next)
        own["inprocess", kind].append(time.perf_counter() - start)

    with remote_participants(["solid", "fluid"], loaded.raw, loaded.source) as (solid, fluid):
        remote = {"solid": solid, "fluid": fluid}
        for p in remote.values():
            p.initialise()

        def timed_remote(kind, t_next):
            before = _advance_busy(remote[kind])
            remote[kind].advance(t_next)
            own["service", kind].append(_advance_busy(remote[kind]) - before)

        sides = {"service": (remote, timed_remote), "inprocess": (local, timed_local)}
        t = 0.0
        for k in range(windows):
            dt = local["fluid"].time_step()
            if dt != remote["fluid"].time_step():
                raise RuntimeError(f"window {k}: the two fluids' steps differ")
            t_next = t + dt
            loads = {}
            for side, (parts, advance) in sides.items():   # one explicit window each, one after the other
                parts["fluid"].set_interface_kinematics(*parts["solid"].interface_kinematics())
                advance("fluid", t_next)
                loads[side] = np.asarray(parts["fluid"].interface_loads())
                parts["solid"].set_interface_loads(loads[side])
                advance("solid", t_next)
            if not np.array_equal(loads["service"], loads["inprocess"]):
                raise RuntimeError(f"window {k}: the loads differ between the two")
            t = t_next
    out = {"windows": windows - SKIP, "particles": particles}
    for kind in ("fluid", "solid"):
        s, l = np.array(own["service", kind][SKIP:]), np.array(own["inprocess", kind][SKIP:])
        out[kind] = {"service_advance_s": float(s.sum()), "inprocess_advance_s": float(l.sum()),
                     "ratio_of_sums": float(s.sum() / l.sum()), "median_window_ratio": float(np.median(s / l))}
    return out


def run_spread(repeats: int, end_time: float, dx: float) -> dict:
    overrides = [f"case.end_time={end_time!r}", f"numerics.dx={dx!r}"]
    variants = {"inprocess": {"transport": "inprocess"}, "zmq": {"transport": "zmq"},
                "inprocess_again": {"transport": "inprocess"}, "zmq_again": {"transport": "zmq"}}
    runs = alternate_runs(None, None, GATE, variants, repeats, "bench_service_compute", fresh_overrides=overrides)

    def busy(name, kind):
        return [r[1]["transport_costs"][kind]["busy_s"] for r in runs[name]]

    pairs = {"inprocess / inprocess": ("inprocess_again", "inprocess"), "zmq / zmq": ("zmq_again", "zmq"),
             "zmq / inprocess": ("zmq", "inprocess")}
    out = {}
    for kind in ("fluid", "solid"):
        out[kind] = {label: [a / b for a, b in zip(busy(num, kind), busy(den, kind))]
                     for label, (num, den) in pairs.items()}
    out["walls_s"] = {name: [r[0] for r in v] for name, v in runs.items()}
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--windows", type=int, default=400)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--end-time", type=float, default=0.1)
    ap.add_argument("--dx", type=float, default=0.0025)
    args = ap.parse_args()
    step = lockstep(args.windows, args.dx)
    print("lockstep:", step, flush=True)
    del os.environ["SPHFSI_THREADS"]   # whole runs as a user starts them: the default thread count
    spread = run_spread(args.repeats, args.end_time, args.dx)
    record = {"date": time.strftime("%Y-%m-%d %H:%M"), "case": "elastic_gate", "dx": args.dx,
              "lockstep": step, "runs_end_time": args.end_time, "repeats": args.repeats, "run_pairs": spread}

    def ratios(values):
        return ", ".join(f"{v:.3f}" for v in values)

    lines = [f"# A participant's own compute as a service and in process ({record['date']})", "",
             f"`python benchmarks/service_compute.py --windows {args.windows} --repeats "
             f"{args.repeats} --end-time {args.end_time:g} --dx {args.dx:g}` (the script's docstring says how).", "",
             f"Lockstep, the gate at dx = {args.dx:g} m ({step['particles']['fluid']} fluid, "
             f"{step['particles']['solid']} solid particles), {step['windows']} windows after the first {SKIP}, "
             "the loads equal to the bit at every window:", "",
             "| participant | as a service [s] | in process [s] | ratio | median per window |", "|---|---|---|---|---|",
             *[f"| {k} | {step[k]['service_advance_s']:.3f} | {step[k]['inprocess_advance_s']:.3f} | "
               f"**{step[k]['ratio_of_sums']:.3f}** | {step[k]['median_window_ratio']:.3f} |"
               for k in ("fluid", "solid")],
             "",
             f"Whole runs of the gate to {args.end_time:g} s, {args.repeats} repeats, each participant's own time "
             "(run.json), the ratio of the two runs named, within each repeat (its four runs alternated):", "",
             "| pair | fluid | solid |", "|---|---|---|"]
    for label in ("inprocess / inprocess", "zmq / zmq", "zmq / inprocess"):
        lines.append(f"| {label} | {ratios(spread['fluid'][label])} | {ratios(spread['solid'][label])} |")
    lines += ["", "Run-loop walls [s]: " + "; ".join(f"{k} {ratios(v)}" for k, v in spread["walls_s"].items()), ""]
    md = "\n".join(lines)
    record_result("service_compute", record, md)
    print(md)


if __name__ == "__main__":
    main()
