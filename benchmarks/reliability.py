"""Faults injected into real coupled runs, and what the product does about each: how long until it says so, the
exit status, what was kept and what was recovered.

    python benchmarks/reliability.py [--end-time 0.06] [--dx 0.0025] [--only NAME ...]

Runs the coarse elastic gate (both participants as ZeroMQ services, the default transport) to `--end-time` once
undisturbed, then once per fault: kill -9 of each service, SIGSTOP of each service, a service whose advance
never ends (tests/support/faulty_service.py, connected with --connect, [services] advance_timeout = 5 s),
kill -9 of the coupler (then `sphfsi resume`), SIGSTOP of the coupler for 15 s, SIGTERM of the coupler (then
`sphfsi resume`), kill -9 of the solid service under --restart-failed 1, the output's disk full (a file size
limit) and result.h5 removed mid-run (then `sphfsi resume`), a same-user process trying to take a service over.
Each fault comes once the run has
written PROBE_ROWS probe rows. "Detected" is the time from the fault to the coupler's exit (its diagnosis,
the other services shut down, the output closed), or for a killed coupler to its services' exit; a resumed or
restarted run is compared byte for byte with the undisturbed run's probes.csv.

Writes benchmarks/results/reliability.md (and appends to reliability.jsonl).
"""
import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).parent))

from results_io import record_result  # noqa: E402  (benchmarks/)

GATE = ROOT / "cases" / "elastic_gate.toml"
FAULTY = ROOT / "tests" / "support" / "faulty_service.py"
WORK = ROOT / "runs" / "reliability"
PROBE_ROWS = 10


def _run_args(out: Path, end: float, dx: float, *extra) -> list[str]:
    return [sys.executable, "-m", "sphfsi", "run", str(GATE), "--out", str(out), "--quiet", "--overwrite",
            "--set", f"numerics.dx={dx}", "--set", f"case.end_time={end}",
            "--set", f"output.checkpoint_interval={end / 6:.6g}", *extra]


def _rows(out: Path) -> int:
    try:
        return len((out / "probes.csv").read_text().splitlines()) - 1
    except OSError:
        return 0


def _wait_rows(out: Path, proc, rows=PROBE_ROWS, timeout=600) -> None:
    deadline = time.monotonic() + timeout
    while _rows(out) < rows:
        if proc.poll() is not None or time.monotonic() > deadline:
            raise RuntimeError(f"the run in {out} ended or stalled before {rows} probe rows")
        time.sleep(0.05)


def _services(coupler_pid: int) -> dict:
    found = {}
    out = subprocess.run(["ps", "-o", "pid=,args=", "--ppid", str(coupler_pid)], capture_output=True, text=True)
    for line in out.stdout.splitlines():
        pid, args = line.split(None, 1)
        for kind in ("solid", "fluid"):
            if f"sphfsi.{kind}_service" in args:
                found[kind] = int(pid)
    return found


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        return state not in ("Z", "X")
    except OSError:
        return False


def _status(out: Path) -> dict:
    try:
        return json.loads((out / "run.json").read_text())
    except (OSError, ValueError):
        return {}


def _kept(out: Path) -> str:
    info = _status(out)
    checkpoints = len(list((out / "checkpoints").glob("*.ckpt"))) if (out / "checkpoints").is_dir() else 0
    return (f"{_rows(out)} probe rows, {info.get('n_frames', '?')} frames, {checkpoints} checkpoints; run.json "
            f"{info.get('status', '?')}")


def _same(out: Path, reference: Path) -> str:
    return "equal" if (out / "probes.csv").read_bytes() == (reference / "probes.csv").read_bytes() else "DIFFERENT"


def _last_line(text: str) -> str:
    lines = [line for line in text.strip().splitlines() if line.strip()]
    return lines[-1][:300] if lines else ""


def kill_service(kind: str, signum: int):
    def fault(args, reference):
        out = WORK / f"{signal.Signals(signum).name.lower()}_{kind}"
        coupler = subprocess.Popen(_run_args(out, *args), stderr=subprocess.PIPE, text=True)
        _wait_rows(out, coupler)
        pid = _services(coupler.pid)[kind]
        os.kill(pid, signum)
        hit = time.monotonic()
        _, err = coupler.communicate(timeout=600)
        took = time.monotonic() - hit
        if signum == signal.SIGSTOP and _alive(pid):
            os.kill(pid, signal.SIGKILL)
        return {"detected_s": took, "exit": coupler.returncode, "message": _last_line(err), "kept": _kept(out),
                "recovered": "sphfsi resume (not tried here)"}
    return fault


def hung_advance(args, reference):
    from sphfsi.coupler.launcher import free_loopback_port
    endpoint = f"tcp://127.0.0.1:{free_loopback_port()}"
    end, dx = args
    env = {**os.environ, "SPHFSI_TEST_HANG_AFTER": str(end / 3)}
    service = subprocess.Popen([sys.executable, str(FAULTY), "--endpoint", endpoint, "--quiet"], env=env)
    out = WORK / "hung_advance"
    try:
        coupler = subprocess.Popen(_run_args(out, end, dx, "--connect", f"solid={endpoint}", "--set",
                                             "services.advance_timeout=5"), stderr=subprocess.PIPE, text=True)
        rows, grew = 0, time.monotonic()
        while coupler.poll() is None:   # the hang starts where probes.csv stops growing
            if _rows(out) != rows:
                rows, grew = _rows(out), time.monotonic()
            time.sleep(0.05)
        _, err = coupler.communicate()
        took = time.monotonic() - grew
    finally:
        service.kill()
        service.wait()
    return {"detected_s": took, "exit": coupler.returncode, "message": _last_line(err), "kept": _kept(out),
            "recovered": "-", "note": "advance_timeout 5 s"}


def kill_coupler(signum: int, resume: bool):
    def fault(args, reference):
        out = WORK / f"coupler_{signal.Signals(signum).name.lower()}"
        coupler = subprocess.Popen(_run_args(out, *args), stderr=subprocess.PIPE, text=True)
        _wait_rows(out, coupler)
        services = _services(coupler.pid)
        coupler.send_signal(signum)
        hit = time.monotonic()
        _, err = coupler.communicate(timeout=600)
        while any(_alive(p) for p in services.values()) and time.monotonic() - hit < 300:
            time.sleep(0.02)
        took = time.monotonic() - hit
        row = {"detected_s": took, "exit": coupler.returncode, "message": _last_line(err) or "(killed: no message)",
               "kept": _kept(out)}
        status = subprocess.run([sys.executable, "-m", "sphfsi", "status", str(out)], capture_output=True, text=True)
        row["status"] = status.stdout.strip()[:200]
        if resume:
            started = time.monotonic()
            resumed = subprocess.run([sys.executable, "-m", "sphfsi", "resume", str(out), "--quiet"],
                                     capture_output=True, text=True)
            row["recovered"] = (f"sphfsi resume: exit {resumed.returncode} in {time.monotonic() - started:.0f} s, "
                                f"probes.csv {_same(out, reference)}")
        return row
    return fault


def pause_coupler(args, reference):
    out = WORK / "coupler_paused"
    coupler = subprocess.Popen(_run_args(out, *args), stderr=subprocess.PIPE, text=True)
    _wait_rows(out, coupler)
    coupler.send_signal(signal.SIGSTOP)
    time.sleep(15.0)
    coupler.send_signal(signal.SIGCONT)
    _, err = coupler.communicate(timeout=900)
    return {"detected_s": None, "exit": coupler.returncode, "message": _last_line(err) or "-", "kept": _kept(out),
            "recovered": f"run carried on; probes.csv {_same(out, reference)}", "note": "paused 15 s"}


def restart_solid(args, reference):
    out = WORK / "restart_failed"
    coupler = subprocess.Popen(_run_args(out, *args, "--restart-failed", "1"), stderr=subprocess.PIPE, text=True)
    _wait_rows(out, coupler, rows=PROBE_ROWS + 2)
    os.kill(_services(coupler.pid)["solid"], signal.SIGKILL)
    hit = time.monotonic()
    _, err = coupler.communicate(timeout=900)
    return {"detected_s": None, "exit": coupler.returncode, "message": _last_line(err) or "-", "kept": _kept(out),
            "recovered": f"relaunched and resumed, finished {time.monotonic() - hit:.0f} s after the kill; "
                         f"probes.csv {_same(out, reference)}"}


def disk_full(args, reference):
    """The output's file system fills mid-run, here as a file size limit on the run's processes (60 % of the
    undisturbed run's result.h5): then `sphfsi resume` once the limit is gone."""
    import resource
    limit = int(0.6 * (reference / "result.h5").stat().st_size)

    def limited():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    out = WORK / "disk_full"
    started = time.monotonic()
    failed = subprocess.run(_run_args(out, *args), capture_output=True, text=True, preexec_fn=limited)
    row = {"detected_s": None, "exit": failed.returncode, "message": _last_line(failed.stderr), "kept": _kept(out),
           "note": f"result.h5 limited to {limit / 1e6:.2f} MB, failed after {time.monotonic() - started:.0f} s"}
    resumed = subprocess.run([sys.executable, "-m", "sphfsi", "resume", str(out), "--quiet"], capture_output=True,
                             text=True)
    row["recovered"] = f"sphfsi resume: exit {resumed.returncode}, probes.csv {_same(out, reference)}"
    return row


def result_removed(args, reference):
    """result.h5 removed by another process mid-run; then `sphfsi resume`."""
    out = WORK / "result_removed"
    coupler = subprocess.Popen(_run_args(out, *args), stderr=subprocess.PIPE, text=True)
    _wait_rows(out, coupler)
    (out / "result.h5").unlink()
    hit = time.monotonic()
    _, err = coupler.communicate(timeout=600)
    row = {"detected_s": time.monotonic() - hit, "exit": coupler.returncode, "message": _last_line(err),
           "kept": _kept(out)}
    resumed = subprocess.run([sys.executable, "-m", "sphfsi", "resume", str(out), "--quiet"], capture_output=True,
                             text=True)
    row["recovered"] = f"sphfsi resume: exit {resumed.returncode}: {_last_line(resumed.stderr)[:160]}"
    return row


def takeover(args, reference):
    """A process of the same user looks for the services' secret in /proc/PID/environ and cmdline, then connects
    with the protocol's user name and sends handshake and initialise (a softer gate) with what it found."""
    import zmq
    from sphfsi.core.protocol import security, wire
    out = WORK / "takeover"
    coupler = subprocess.Popen(_run_args(out, *args), stderr=subprocess.PIPE, text=True)
    _wait_rows(out, coupler)
    found, answered = [], 0
    endpoints = {}
    for kind, pid in _services(coupler.pid).items():
        for name in ("environ", "cmdline"):
            text = Path(f"/proc/{pid}/{name}").read_bytes().split(b"\0")
            found += [t[:40] for t in text if b"PASSWORD" in t or b"SECRET" in t]
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        endpoints[kind] = cmd[cmd.index(b"--endpoint") + 1].decode()
    for kind, endpoint in endpoints.items():
        sock = zmq.Context.instance().socket(zmq.REQ)
        sock.setsockopt(zmq.LINGER, 0)
        sock.plain_username, sock.plain_password = security.PLAIN_USER, b"guessed-" + os.urandom(8).hex().encode()
        sock.connect(endpoint)
        sock.send(wire.encode_request(1, "handshake"))
        answered += bool(sock.poll(2000))
        sock.close()
    _, err = coupler.communicate(timeout=900)
    return {"detected_s": None, "exit": coupler.returncode, "message": _last_line(err) or "-", "kept": _kept(out),
            "recovered": f"secrets found in /proc: {len(found)}; foreign handshakes answered: {answered} of "
                         f"{len(endpoints)}; probes.csv {_same(out, reference)}"}


FAULTS = {
    "kill -9 solid service": kill_service("solid", signal.SIGKILL),
    "kill -9 fluid service": kill_service("fluid", signal.SIGKILL),
    "SIGSTOP solid service": kill_service("solid", signal.SIGSTOP),
    "SIGSTOP fluid service": kill_service("fluid", signal.SIGSTOP),
    "busy-hung advance (solid)": hung_advance,
    "kill -9 coupler": kill_coupler(signal.SIGKILL, resume=True),
    "SIGSTOP coupler 15 s": pause_coupler,
    "SIGTERM coupler": kill_coupler(signal.SIGTERM, resume=True),
    "kill -9 solid, --restart-failed 1": restart_solid,
    "disk full mid-run": disk_full,
    "result.h5 removed mid-run": result_removed,
    "same-user takeover attempt": takeover,
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--end-time", type=float, default=0.06)
    ap.add_argument("--dx", type=float, default=0.0025)
    ap.add_argument("--only", action="append", default=[])
    a = ap.parse_args(argv)
    shutil.rmtree(WORK, ignore_errors=True)   # an earlier run's directories would look like a started run
    WORK.mkdir(parents=True, exist_ok=True)
    reference = WORK / "undisturbed"
    started = time.monotonic()
    clean = subprocess.run(_run_args(reference, a.end_time, a.dx), capture_output=True, text=True)
    if clean.returncode != 0:
        print(clean.stderr, file=sys.stderr)
        return 1
    print(f"undisturbed: {time.monotonic() - started:.0f} s", flush=True)
    rows = []
    for name, fault in FAULTS.items():
        if a.only and not any(o in name for o in a.only):
            continue
        try:
            row = {"fault": name, **fault((a.end_time, a.dx), reference)}
        except Exception as e:   # a scenario that could not be carried out is a row saying so
            row = {"fault": name, "detected_s": None, "exit": "-", "message": f"not measured: {e}", "kept": "-"}
        print(json.dumps(row), flush=True)
        rows.append(row)
    lines = [f"# Faults injected into the coarse elastic gate (dx {a.dx} m, to {a.end_time} s, services over "
             f"ZeroMQ, heartbeat interval 1 s)", "",
             "Written by `python benchmarks/reliability.py`. Detected: from the fault to the coupler's exit with its "
             "diagnosis (for a coupler fault: to its services' exit).", "",
             "| fault | detected | exit | message | kept | recovered |", "|---|---|---|---|---|---|"]
    for r in rows:
        took = "-" if r["detected_s"] is None else f"{r['detected_s']:.1f} s"
        kept = r["kept"] + (f"; `sphfsi status`: {r['status']}" if r.get("status") else "")
        lines.append(f"| {r['fault']}{' (' + r['note'] + ')' if r.get('note') else ''} | {took} | {r['exit']} | "
                     f"{r['message'].replace('|', '/')} | {kept.replace('|', '/')} | {r.get('recovered', '-')} |")
    # a partial run (--only) is recorded but leaves the table of the last full one in place
    record_result("reliability", {"end_time": a.end_time, "dx": a.dx, "rows": rows, "only": a.only},
                  None if a.only else "\n".join(lines) + "\n")
    shutil.rmtree(WORK, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
