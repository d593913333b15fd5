"""The dam break's second act beside PySPH 1.0b2: impact on the far wall, run-up, overturning wave and re-entry,
t* = t sqrt(2 g / L) from 0 to 8, compared by measures both codes' particles give.

    python benchmarks/peer_second_act.py [--across 40,80] [--schemes wcsph,sisph] [--skip-build]
                                         [--pysph-venv benchmarks/.pysph-venv] [--skip-project] [--skip-peer]
                                         [--work runs/peer_second_act] [--reuse]

PySPH: its example `pysph.examples.dam_break_2d` (column 1 m x 2 m at the left of a tank 4 m long and 4 m high,
as the project's column L x 2L in a tank 4L long) with `--dx 1/N` for N particles across the column (its module
constants dx, h, m set from that spacing first, as benchmarks/peer_pysph.py does), to t* = 8 (1.806 s), particle
positions saved at every 0.25 of t*. This project: `sphfsi run cases/dam_break.toml --set numerics.dx=L/N`
to t* = 8 (0.70 s; the case's tank is 4L high and spray leaving the domain above it is removed), the frames of
result.h5 (every 0.01 s) read at the same instants (the nearest frame).

Measures, all lengths over the column width L (particles of a spray with fewer than two neighbours within 1.5
spacings are left out of the heights, so that one droplet does not set them):
  front      the surge front along the floor (before the impact, t* < 3), as the case's probe
  runup_right, runup_left  the highest water within 2 spacings of the far (right) and the near (left) wall
  x_c, y_c   the water's centre of mass
The PySPH runs at two resolutions tell how far the peer itself has converged; its schemes WCSPH (artificial
viscosity alpha 0.1) and SISPH (its incompressible scheme) tell how much the model matters.

Writes benchmarks/results/peer_second_act.md and .jsonl, and the reference curves the validation compares with
(validation/reference_data/dam_break_second_act_pysph_<scheme>_<N>.csv, with the command in their header).
"""
import argparse
import csv
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).parent))

from peer_pysph import _clean_env, _pysph_env, _pysph_ok, _python, build_venv, venv_versions  # noqa: E402
from results_io import record_result  # noqa: E402  (benchmarks/)

G = 9.81
L_PROJECT = 0.146
T_STAR_END = 8.0
T_STARS = np.round(np.arange(0.0, T_STAR_END + 1e-9, 0.25), 2)
REFERENCE_DIR = ROOT / "validation" / "reference_data"
MEASURES = ("front", "runup_right", "runup_left", "x_c", "y_c")

# run inside the PySPH venv: argv = dx t*,t*,... then the example's own options (its output files are collected
# by COLLECTOR, also after a run that died)
DRIVER = r'''
import sys
import numpy as np
import pysph.examples.dam_break_2d as db

dx, tstars = float(sys.argv[1]), [float(v) for v in sys.argv[2].split(",")]
factor = np.sqrt(2.0 * db.g / db.fluid_column_width)
db.dx, db.h, db.m = dx, db.hdx * dx, dx * dx * db.ro
app = db.DamBreak2D()
app.setup(sys.argv[3:])
app.solver.set_output_at_times([ts / factor for ts in tstars])
app.solve()
'''

# argv = out.npz output_dir: the particle positions of every output file, t* of each
COLLECTOR = r'''
import sys
import numpy as np
import pysph.examples.dam_break_2d as db
from pysph.solver.utils import get_files, load

out_npz, out_dir = sys.argv[1], sys.argv[2]
factor = np.sqrt(2.0 * db.g / db.fluid_column_width)
out = {}
for k, fname in enumerate(get_files(out_dir)):
    data = load(fname)
    fluid, boundary = data["arrays"]["fluid"], data["arrays"]["boundary"]
    out[f"t_{k}"] = np.array([data["solver_data"]["t"] * factor])
    out[f"x_{k}"], out[f"y_{k}"] = np.array(fluid.x), np.array(fluid.y)
    if k == 0:
        out["bx"], out["by"] = np.array(boundary.x), np.array(boundary.y)
        out["fx0"], out["fy0"] = np.array(fluid.x), np.array(fluid.y)
np.savez(out_npz, **out)
'''


def heights(x, y, left, right, floor, dx, L):
    """The measures of one snapshot (positions of the water), lengths over L."""
    from scipy.spatial import cKDTree
    pts = np.column_stack([x, y])
    tree = cKDTree(pts)
    counts = np.array([len(n) - 1 for n in tree.query_ball_point(pts, 1.5 * dx)])
    body = counts >= 2
    near_floor = body & (y - floor < 1.5 * dx)
    front = (x[near_floor].max() + 0.5 * dx - left) / L if near_floor.any() else math.nan
    def runup(side):
        band = body & (np.abs(x - side) < 2.0 * dx)
        return (y[band].max() + 0.5 * dx - floor) / L if band.any() else 0.0
    return {"front": front, "runup_right": runup(right), "runup_left": runup(left),
            "x_c": (x.mean() - left) / L, "y_c": (y.mean() - floor) / L}


def run_peer(venv: Path, scheme: str, across: int, out: Path):
    """PySPH's run to t* = 8 and the measures of its snapshots; returns (rows, seconds, how it ended). A run that
    dies on the way (its WCSPH at 40 across segfaulted past t* = 5.75) keeps the snapshots it wrote."""
    for name, text in (("peer_second_act.py", DRIVER), ("peer_collect.py", COLLECTOR)):
        script = venv / name
        if not script.exists() or script.read_text() != text:
            script.write_text(text)
    out.mkdir(parents=True, exist_ok=True)
    npz = out / "snapshots.npz"
    dx = 1.0 / across
    tf = T_STAR_END / math.sqrt(2.0 * G / 1.0)
    cmd = [str(_python(venv)), str(venv / "peer_second_act.py"), repr(dx), ",".join(f"{t:g}" for t in T_STARS),
           "--scheme", scheme, "--dx", repr(dx), "--tf", repr(tf), "--pfreq", "1000000", "-d", str(out / "out"), "-q"]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=_pysph_env(venv, 1), capture_output=True, text=True, cwd=out)
    seconds = time.perf_counter() - t0
    ended = "completed" if r.returncode == 0 else f"died with exit {r.returncode}"
    c = subprocess.run([str(_python(venv)), str(venv / "peer_collect.py"), str(npz), str(out / "out")],
                       env=_pysph_env(venv, 1), capture_output=True, text=True, cwd=out)
    if c.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {ended}: {r.stderr[-1500:]}; collecting: {c.stderr[-1500:]}")
    data = np.load(npz)
    bx, by, fx0, fy0 = data["bx"], data["by"], data["fx0"], data["fy0"]
    left = 0.5 * (bx[bx < fx0.min()].max() + fx0.min())
    floor = 0.5 * (by[by < fy0.min()].max() + fy0.min())
    right = left + 4.0   # the tank is 4 columns long
    rows = []
    k = 0
    while f"t_{k}" in data:
        m = heights(data[f"x_{k}"], data[f"y_{k}"], left, right, floor, dx, 1.0)
        rows.append({"t_star": float(data[f"t_{k}"][0]), **m})
        k += 1
    return rows, seconds, ended


def _completed(out: Path, dx: float, t_end: float):
    """The wall time of a completed run of the case at this dx to t_end (or beyond) already in `out`, else None."""
    try:
        run = json.loads((out / "run.json").read_text())
        case = run["case"]
    except (OSError, ValueError, KeyError):
        return None
    same = (math.isclose(float(case["numerics"]["dx"]), dx, rel_tol=1e-9)
            and float(case["case"]["end_time"]) >= t_end * (1.0 - 1e-9))
    return float(run.get("wall_time", math.nan)) if run.get("status") == "completed" and same else None


def run_project(across: int, out: Path, reuse: bool = False) -> tuple[list[dict], float]:
    import h5py
    dx = L_PROJECT / across
    t_end = T_STAR_END / math.sqrt(2.0 * G / L_PROJECT)
    elapsed = _completed(out, dx, t_end) if reuse else None
    if elapsed is None:
        cmd = [sys.executable, "-m", "sphfsi", "run", "cases/dam_break.toml", "--out", str(out), "--overwrite",
               "--quiet", "--threads", "1", "--transport", "inprocess", "--set", f"numerics.dx={dx!r}",
               "--set", f"case.end_time={t_end!r}"]
        t0 = time.perf_counter()
        r = subprocess.run(cmd, env=_clean_env(), capture_output=True, text=True, cwd=ROOT)
        elapsed = time.perf_counter() - t0
        if r.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)}: exit {r.returncode}: {r.stderr[-2500:]}")
    factor = math.sqrt(2.0 * G / L_PROJECT)
    rows = []
    with h5py.File(out / "result.h5", "r") as f:
        times = f["time"][:] * factor
        for ts in T_STARS:
            k = int(np.argmin(np.abs(times - ts)))
            pos = f["frames"][f"{k:06d}"]["fluid"]["position"][:]
            m = heights(pos[:, 0], pos[:, 1], 0.0, 4 * L_PROJECT, 0.0, dx, L_PROJECT)
            rows.append({"t_star": float(times[k]), **m})
    return rows, elapsed


def write_reference(rows, scheme, across, ended):
    REFERENCE_DIR.mkdir(parents=True, exist_ok=True)
    path = REFERENCE_DIR / f"dam_break_second_act_pysph_{scheme}_{across}.csv"
    with open(path, "w", newline="") as f:
        f.write(f"# PySPH 1.0b2, pysph.examples.dam_break_2d --scheme {scheme} --dx {1.0 / across!r} (column 1 m x 2 m,"
                f" tank 4 m long and high), asked for t* 8, {ended} (its last snapshot at t* {rows[-1]['t_star']:.2f});"
                f" written by benchmarks/peer_second_act.py (this project's measures of its particle positions,"
                f" lengths over the column width)\n")
        w = csv.DictWriter(f, fieldnames=["t_star", *MEASURES])
        w.writeheader()
        for r in rows:
            w.writerow({k: f"{r[k]:.6g}" for k in ["t_star", *MEASURES]})
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--across", default="40,80", help="particles across the column, comma-separated")
    ap.add_argument("--schemes", default="wcsph,sisph", help="PySPH schemes, comma-separated")
    ap.add_argument("--pysph-venv", default=str(ROOT / "benchmarks" / ".pysph-venv"))
    ap.add_argument("--skip-build", action="store_true")
    ap.add_argument("--skip-project", action="store_true", help="only the peer's runs")
    ap.add_argument("--skip-peer", action="store_true", help="only this project's runs (the references as stored)")
    ap.add_argument("--work", default=str(ROOT / "runs" / "peer_second_act"))
    ap.add_argument("--reuse", action="store_true",
                    help="read this project's completed runs already in --work (sphfsi_<N>) instead of running them")
    args = ap.parse_args(argv)
    venv = Path(args.pysph_venv)
    work = Path(args.work)
    across = [int(v) for v in args.across.split(",")]
    schemes = [s for s in args.schemes.split(",") if s]
    results = {}
    if not args.skip_peer:
        if not _pysph_ok(venv):
            if args.skip_build:
                raise SystemExit(f"no working PySPH in {venv} (--skip-build given)")
            print(f"building PySPH 1.0b2 into {venv} ...", flush=True)
            build_venv(venv)
        for n in across:
            for scheme in schemes:
                rows, seconds, ended = run_peer(venv, scheme, n, work / f"pysph_{scheme}_{n}")
                write_reference(rows, scheme, n, ended)
                results[f"pysph-{scheme}-{n}"] = {"rows": rows, "seconds": seconds, "ended": ended}
                print(f"pysph {scheme} {n} across: {seconds:.0f} s, {ended} at t* {rows[-1]['t_star']:.2f}",
                      flush=True)
    else:
        for n in across:
            for scheme in schemes:
                path = REFERENCE_DIR / f"dam_break_second_act_pysph_{scheme}_{n}.csv"
                if path.exists():
                    with open(path) as f:
                        rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(
                            line for line in f if not line.startswith("#"))]
                    results[f"pysph-{scheme}-{n}"] = {"rows": rows, "seconds": None, "ended": None}
    if not args.skip_project:
        for n in across:
            rows, seconds = run_project(n, work / f"sphfsi_{n}", args.reuse)
            results[f"sphfsi-{n}"] = {"rows": rows, "seconds": seconds, "ended": "completed"}
            print(f"sphfsi {n} across: {seconds:.0f} s", flush=True)
    lines = [f"# The dam break's second act beside PySPH 1.0b2 ({time.strftime('%Y-%m-%d %H:%M')})", "",
             f"`python benchmarks/peer_second_act.py --across {args.across} --schemes {args.schemes}`: measures at "
             "t* = 1 .. 8 (lengths over the column width L; docstring).", ""]
    header = "| run | " + " | ".join(f"t* {t:g}" for t in (1, 2, 3, 4, 5, 6, 7, 8)) + " |"
    for measure in MEASURES:
        lines += [f"## {measure}", "", header, "|---" * 9 + "|"]
        for name, res in results.items():
            by_t = {round(r["t_star"] * 4) / 4: r[measure] for r in res["rows"]}
            lines.append(f"| {name} | " + " | ".join(
                f"{by_t.get(float(t), math.nan):.3f}" for t in (1, 2, 3, 4, 5, 6, 7, 8)) + " |")
        lines.append("")
    if not args.skip_peer:
        lines.append("PySPH venv: " + ", ".join(f"{k} {v}" for k, v in venv_versions(venv).items() if v) + ".")
    text = "\n".join(lines) + "\n"
    (ROOT / "benchmarks" / "results" / "peer_second_act.md").write_text(text)
    record_result("peer_second_act", {"across": across, "schemes": schemes,
                                      "results": {k: {"seconds": v["seconds"], "ended": v["ended"], "rows": v["rows"]}
                                                  for k, v in results.items()}})
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
