"""The elastic gate run repeatedly in several variants, for the benchmarks that compare ways of running it
(transport.py: in-process / ZeroMQ; fmu_coupling.py: solid service / solid FMU).

    args = gate_arguments(__doc__, repeats=2)            # --end-time, --dx, --repeats
    case_path, case, raw = load_gate(args)
    runs = alternate_runs(case, raw, case_path, {"inprocess": {"transport": "inprocess"},
                                                 "zmq": {"transport": "zmq"}}, args.repeats, "bench_transport")
    runs["zmq"]  # [(wall seconds, run_case summary, output directory), ...] in the order run

The variants alternate, their order reversed every other repeat (A B, B A, A B, ...), so that a slow spell of
the shared machine does not fall on one variant only; compare the fastest run of each (`fastest`).
"""
import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from sphfsi.app.runner import run_case
from sphfsi.core.case import load_case

ROOT = Path(__file__).resolve().parents[1]
GATE = ROOT / "cases" / "elastic_gate.toml"


def gate_arguments(doc: str, repeats: int) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=doc.split("\n")[0])
    ap.add_argument("--end-time", type=float, default=0.01)
    ap.add_argument("--dx", type=float, default=None)
    ap.add_argument("--repeats", type=int, default=repeats)
    return ap.parse_args()


def load_gate(args: argparse.Namespace):
    """(case path, case, raw case) of the gate over the first args.end_time seconds, at args.dx if given."""
    case, raw = load_case(GATE, gate_overrides(args))
    return GATE, case, raw


def gate_overrides(args: argparse.Namespace) -> list[str]:
    """The --set overrides of load_gate's case."""
    return [f"case.end_time={args.end_time!r}"] + ([f"numerics.dx={args.dx!r}"] if args.dx else [])


def alternate_runs(case, raw, case_path, variants: dict[str, dict], repeats: int, prefix: str,
                   fresh_overrides: list[str] | None = None) -> dict:
    """Run the case `repeats` times per variant (name -> run_case keyword arguments), alternating. With
    `fresh_overrides` (the case's --set overrides) each run is a new `python -m sphfsi run` process, as a user
    starts it, and its summary is its run.json: then an in-process run starts as cold as launched services do
    (compiled kernels loaded from numba's cache at their first call, inside the first advances), instead of
    reusing the kernels this process loaded for an earlier run."""
    names = list(variants)
    runs = {name: [] for name in names}
    for r in range(repeats):
        for name in (names if r % 2 == 0 else names[::-1]):
            out = Path(tempfile.mkdtemp(prefix=f"{prefix}_{name}_"))
            t0 = time.perf_counter()
            if fresh_overrides is None:
                summary = run_case(case, raw, str(case_path), out, quiet=True, **variants[name])
                runs[name].append((time.perf_counter() - t0, summary, out))
            else:   # its run loop's wall time (without the interpreter's start, the launch and the plots)
                summary = _fresh_run(case_path, fresh_overrides, variants[name], out)
                runs[name].append((summary["wall_time"], summary, out))
            print(name, f"{runs[name][-1][0]:.2f} s", summary["steps"], "steps", flush=True)
    return runs


def _fresh_run(case_path, overrides: list[str], options: dict, out: Path) -> dict:
    """One `python -m sphfsi run` in a process of its own (options: run_case's transport / solid); its run.json."""
    command = [sys.executable, "-m", "sphfsi", "run", str(case_path), "--quiet", "--overwrite", "--out", str(out)]
    for text in overrides:
        command += ["--set", text]
    for key in ("transport", "solid"):
        if key in options:
            command += [f"--{key}", options[key]]
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    return json.loads((out / "run.json").read_text())


def fastest(runs: list) -> tuple:
    """The (wall, summary, out) of the fastest run."""
    return min(runs, key=lambda run: run[0])
