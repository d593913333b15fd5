"""What the process split costs: the elastic gate run in-process and over ZeroMQ services, and the time of one
interface exchange.

    python benchmarks/transport.py [--end-time 0.01] [--dx 0.00125] [--repeats 1]

Runs cases/elastic_gate.toml (default resolution, the first `--end-time` seconds) with --transport inprocess and
with --transport zmq, alternating, `--repeats` times each, each run a `python -m sphfsi run` process of its own as
a user starts it (so that the in-process participants start as cold as the launched services: compiled kernels
loaded from numba's cache at their first call, inside the first advances; a benchmark process reusing its
warmed kernels made the services look 9 % slower). The machine is a shared virtual one: single runs scatter by
+-10 % and more over a spell, so the ratio is taken of the fastest run of each, and within each repeat's pair of
back-to-back runs. Reported: the run loops' wall-time ratio (run.json wall_time, without the launch and the
handshake; target: at most 1.03), the transport's own cost inside the ZeroMQ runs (round trips minus the time
the services reported working, summed over all requests: run.json transport_costs), each participant's own time
in both transports (in-process calls are timed alike: those of the fastest runs, and per participant the ratio
within each back-to-back pair), and the start-up (building and initialising the participants; launching the
services and their handshake for ZeroMQ) timed separately in this process.
Then times the exchange of one explicit coupling window over ZeroMQ on the same case, its advances taking no step:
interface_kinematics from the solid, set_interface_kinematics, advance and interface_loads on the fluid,
set_interface_loads and advance on the solid (mean of 200; the client sends them as 2 batched requests).
Appends to benchmarks/results/transport.jsonl and rewrites benchmarks/results/transport.md.
"""
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

import sphfsi  # noqa: E402,F401  (limits BLAS threads before numpy loads)
import numpy as np  # noqa: E402
from sphfsi.coupler.launcher import remote_participants  # noqa: E402
from gate_runs import alternate_runs, fastest, gate_arguments, gate_overrides, load_gate  # noqa: E402  (benchmarks/)
from results_io import record_result  # noqa: E402  (benchmarks/, beside this script)


def main():
    args = gate_arguments(__doc__, repeats=1)
    case_path, case, raw = load_gate(args)
    # each run a process of its own, as a user starts it: in-process participants start as cold as services
    runs = alternate_runs(case, raw, case_path, {"inprocess": {"transport": "inprocess"},
                                                 "zmq": {"transport": "zmq"}}, args.repeats, "bench_transport",
                          fresh_overrides=gate_overrides(args))
    walls = {k: fastest(v)[0] for k, v in runs.items()}
    pair_ratios = [z[0] / i[0] for i, z in zip(runs["inprocess"], runs["zmq"])]
    best = fastest(runs["zmq"])[1]["transport_costs"]
    # each participant's own time as a service over in process, within each back-to-back pair (the pair shares the
    # machine's spell, so this ratio scatters less than the runs themselves)
    busy_ratios = {k: [z[1]["transport_costs"][k]["busy_s"] / i[1]["transport_costs"][k]["busy_s"]
                       for i, z in zip(runs["inprocess"], runs["zmq"])] for k in sorted(best)}
    local = fastest(runs["inprocess"])[1]["transport_costs"]
    overhead = sum(c["overhead_s"] for c in best.values())
    requests = sum(c["requests"] for c in best.values())
    from sphfsi.app.participants import in_process as build_participants
    t0 = time.perf_counter()
    for p in build_participants(case, str(case_path)):
        p.initialise()
    start = {"inprocess": time.perf_counter() - t0}
    t0 = time.perf_counter()
    with remote_participants(["solid", "fluid"], raw, str(case_path)) as (solid, fluid):
        solid.initialise()
        fluid.initialise()
        start["zmq"] = time.perf_counter() - t0
        n = solid.interface_size()
        sent_before = sum(p.transport_stats()["requests"] for p in (solid, fluid))
        t0 = time.perf_counter()
        reps = 200
        for _ in range(reps):   # an explicit window's calls, its advances taking no step (already at t = 0)
            x, v = solid.interface_kinematics()
            fluid.set_interface_kinematics(x, v)
            fluid.advance(0.0)
            loads = fluid.interface_loads()
            solid.set_interface_loads(loads)
            solid.advance(0.0)
        exchange = (time.perf_counter() - t0) / reps
        exchange_requests = (sum(p.transport_stats()["requests"] for p in (solid, fluid)) - sent_before) / reps
    record = {"date": time.strftime("%Y-%m-%d %H:%M"), "case": "elastic_gate", "end_time": args.end_time,
              "dx": case.numerics.dx, "inprocess_s": walls["inprocess"], "zmq_s": walls["zmq"],
              "ratio": walls["zmq"] / walls["inprocess"], "repeats": args.repeats,
              # each repeat runs the two back to back: their ratio shares the machine's spell
              "pair_ratios": pair_ratios, "median_pair_ratio": float(np.median(pair_ratios)),
              "inprocess_runs_s": [r[0] for r in runs["inprocess"]], "zmq_runs_s": [r[0] for r in runs["zmq"]],
              "in_run_requests": requests, "in_run_overhead_s": overhead,
              "in_run_overhead_share": overhead / walls["zmq"],
              "service_busy_s": {k: c["busy_s"] for k, c in best.items()},
              "inprocess_busy_s": {k: c["busy_s"] for k, c in local.items()},
              "pair_busy_ratios": busy_ratios,
              "median_pair_busy_ratio": {k: float(np.median(v)) for k, v in busy_ratios.items()},
              "startup_inprocess_s": start["inprocess"],
              "startup_zmq_s": start["zmq"],
              "interface_particles": n,
              "exchange_ms": 1000 * exchange, "exchange_requests": exchange_requests}
    md = (f"{record['date']}: elastic gate, dx = {record['dx']:g} m, first {args.end_time:g} s, each run a "
          f"process of its own, run loops, fastest of {args.repeats}: in-process {record['inprocess_s']:.1f} s, ZeroMQ {record['zmq_s']:.1f} s, ratio "
          f"{record['ratio']:.3f}; ratio within each back-to-back pair "
          + ", ".join(f"{r:.3f}" for r in pair_ratios) + f" (median {record['median_pair_ratio']:.3f})"
          f"; in the fastest ZeroMQ run {requests} requests cost the transport {overhead:.2f} s "
          f"({100 * overhead / walls['zmq']:.1f} % of its wall time, {1000 * overhead / max(requests, 1):.2f} ms "
          f"each); the participants' own time in-process / as services: "
          + ", ".join(f"{k} {local[k]['busy_s']:.1f} / {best[k]['busy_s']:.1f} s" for k in sorted(best))
          + "; as services over in process within each pair: "
          + "; ".join(f"{k} " + ", ".join(f"{r:.3f}" for r in v) + f" (median {np.median(v):.3f})"
                      for k, v in busy_ratios.items())
          + "; start-up "
          f"in-process {start['inprocess']:.2f} s, ZeroMQ {start['zmq']:.2f} s (outside the walls); one "
          f"explicit window's exchange without steps ({n} particles, {exchange_requests:g} requests) "
          f"{record['exchange_ms']:.2f} ms\n")
    record_result("transport", record, md)
    print(md)


if __name__ == "__main__":
    main()
