"""A bare ZeroMQ round trip between two processes, by security mechanism and message size: what a coupled
request costs below the participants (no msgpack, no participant), REQ to ROUTER over tcp on the loopback, the
sockets set up as the services' are (security.py's ServerGuard and client options).

    python benchmarks/round_trip.py [--sizes 1,16,66,264] [--trips 400] [--repeats 3] [--idle-ms 0,5,15,50]

Mechanisms: none (NULL), password (ZAP PLAIN: what launched services use), curve (CurveZMQ: services started by
hand). Each size is sent each way (request and reply of that many KB); the median round trip of `trips`, best of
`repeats` alternated. Then, with the password and 16 KB, what a round trip costs beyond the server's own time
when the server sleeps `idle-ms` before it answers, as a coupled participant computes while the coupler waits
for it: the processes' wake-up from idle. Writes benchmarks/results/round_trip.md (and appends to
round_trip.jsonl).
"""
import argparse
import multiprocessing as mp
import os
import statistics
import struct
import sys
import time
from pathlib import Path

import numpy as np
import zmq

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).parent))

from results_io import record_result  # noqa: E402  (benchmarks/)
from sphfsi.core.protocol import security  # noqa: E402

MECHANISMS = ("none", "password", "curve")


def _credentials(mechanism: str):
    if mechanism == "password":
        password = security.ephemeral_password()
        return password, password
    if mechanism == "curve":
        return security.ephemeral()
    return None, None


def _echo(endpoint: str, server_keys, ready, idle_s: float = 0.0, computing: bool = False) -> None:
    ctx = zmq.Context()
    guard = security.ServerGuard(ctx, server_keys) if server_keys is not None else None
    sock = ctx.socket(zmq.ROUTER)
    if guard is not None:
        guard.apply(sock)
    sock.bind(endpoint)
    big = np.ones(8_000_000) if computing else None
    ready.set()
    while True:
        frames = sock.recv_multipart()
        if frames[-1] == b"stop":
            sock.send_multipart(frames)
            break
        if idle_s:   # the reply's last 8 bytes say how long the server slept or computed
            start = time.perf_counter()
            if computing:   # sweeps over 64 MB, as a participant's kernels go through its arrays
                while time.perf_counter() - start < idle_s:
                    np.multiply(big, 1.0, out=big)
            else:
                time.sleep(idle_s)
            frames[-1] = frames[-1][:-8] + struct.pack("<d", time.perf_counter() - start)
        sock.send_multipart(frames)
    sock.close(linger=1000)
    if guard is not None:
        guard.stop()
    ctx.term()


def measure(mechanism: str, size_kb: int, trips: int, idle_ms: float = 0.0, computing: bool = False) -> float:
    """Median round trip in ms of `trips` requests of size_kb KB echoed back, less the server's sleep (or, with
    `computing`, its computing) of `idle_ms` before each answer."""
    from sphfsi.coupler.launcher import free_loopback_port
    endpoint = f"tcp://127.0.0.1:{free_loopback_port()}"
    server_keys, client_keys = _credentials(mechanism)
    ready = mp.Event()
    echo = mp.Process(target=_echo, args=(endpoint, server_keys, ready, idle_ms / 1e3, computing))
    echo.start()
    ready.wait(30)
    ctx = zmq.Context()
    sock = ctx.socket(zmq.REQ)
    if client_keys is not None:
        security.client_options(client_keys)(sock)
    sock.connect(endpoint)
    payload = os.urandom(size_kb * 1024)
    times = []
    for i in range(trips + 20):          # the first 20 warm the connection up (the handshake, the buffers)
        t0 = time.perf_counter()
        sock.send(payload)
        answer = sock.recv()
        if i >= 20:
            slept = struct.unpack("<d", answer[-8:])[0] if idle_ms else 0.0
            times.append(time.perf_counter() - t0 - slept)
    sock.send(b"stop")
    sock.recv()
    sock.close(linger=0)
    ctx.term()
    echo.join(10)
    return 1e3 * statistics.median(times)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="1,16,66,264", help="KB each way, comma-separated")
    ap.add_argument("--trips", type=int, default=400)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--idle-ms", default="0,5,15,50", help="the server's sleep before each answer, ms, comma-separated")
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    idles = [float(s) for s in args.idle_ms.split(",")]
    idle_trips = max(20, args.trips // 8)
    load = os.getloadavg()[0]
    best = {}
    for _ in range(args.repeats):
        for size in sizes:
            for mechanism in MECHANISMS:
                ms = measure(mechanism, size, args.trips)
                best[(mechanism, size)] = min(ms, best.get((mechanism, size), float("inf")))
        for idle in idles:
            for computing in (False, True):
                key = ("computing" if computing else "idle", idle)
                ms = measure("password", 16, idle_trips, idle, computing)
                best[key] = min(ms, best.get(key, float("inf")))
    date = time.strftime("%Y-%m-%d %H:%M")
    rows = ["| KB each way | " + " | ".join(f"{m} [ms]" for m in MECHANISMS) + " | curve / password |",
            "|---|" + "---|" * (len(MECHANISMS) + 1)]
    for size in sizes:
        cells = [f"{best[(m, size)]:.3f}" for m in MECHANISMS]
        rows.append(f"| {size} | " + " | ".join(cells) + f" | {best[('curve', size)] / best[('password', size)]:.2f} |")
    idle_rows = ["| server's time before answering [ms] | beyond it, server sleeping [ms] | beyond it, server "
                 "computing [ms] |", "|---|---|---|"]
    idle_rows += [f"| {idle:g} | {best[('idle', idle)]:.3f} | {best[('computing', idle)]:.3f} |" for idle in idles]
    summary = "\n".join([
        f"# A bare ZeroMQ round trip by security mechanism ({date}, {os.cpu_count()} cores)", "",
        f"`python benchmarks/round_trip.py --sizes {args.sizes} --trips {args.trips} --repeats {args.repeats}`: "
        f"REQ to ROUTER over tcp on the loopback between two processes, the message sent each way; the median of "
        f"{args.trips} round trips, best of {args.repeats} alternated. pyzmq {zmq.pyzmq_version()}, libzmq "
        f"{zmq.zmq_version()}. 1-minute load average before: {load:.2f}.", "", *rows, "",
        f"With the password and 16 KB each way, the server sleeping, or computing (sweeps over 64 MB), before each "
        f"answer, the client blocked in its receive meanwhile, as the coupler waits for a participant: the round "
        f"trip less the server's time, median of {idle_trips}, best of {args.repeats}. What grows with that time "
        f"is the processes' wake-up from idle and, computing, their caches refilled: every blocking exchange "
        f"between processes pays it here.", "", *idle_rows, ""])
    record_result("round_trip", {"date": date, "sizes_kb": sizes, "trips": args.trips, "repeats": args.repeats,
                                 "load_before": load,
                                 "ms": {f"{m}|{s}": best[(m, s)] for m in MECHANISMS for s in sizes},
                                 "idle_ms": {f"{i:g}": best[("idle", i)] for i in idles},
                                 "computing_ms": {f"{i:g}": best[("computing", i)] for i in idles}}, summary)
    print(summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
