"""The dam break converges in time, and runs on through its second act (the impact on the far wall, the run-up, the
overturning wave and its re-entry) beside PySPH 1.0b2's incompressible scheme run to t* = 8
(benchmarks/peer_second_act.py; its curves in validation/reference_data/). All marked `validation`."""
import csv
import json
import math

import h5py
import numpy as np
import pytest

from sphfsi.validation.kind import REFERENCE_DIR

from support.cli import run_case
from support.paths import DAM

L = 0.146
T_STAR = math.sqrt(2 * 9.81 / L)
CFLS = (0.25, 0.125, 0.0625, 0.03125)


def _front_at(out, t_stars):
    rows = list(csv.DictReader(open(out / "probes.csv")))
    t = np.array([float(r["t"]) for r in rows]) * T_STAR
    z = np.array([float(r["front_x"]) for r in rows]) / L
    return np.interp(t_stars, t, z)


@pytest.mark.validation
@pytest.mark.parametrize("across", [20, 40])
def test_the_front_converges_in_time(tmp_path, across):
    """Every CFL number completes; the front at t* = 1, 2, 2.5 changes by less than 1.5 % between the two smallest
    and lies within 5 % of the inviscid MPS result at every one (docs/validation.md has the table, and 80 across)."""
    fronts = []
    for cfl in CFLS:
        val, _ = run_case(DAM, tmp_path / f"cfl{cfl}", f"numerics.dx={L / across!r}", "case.end_time=0.26",
                          f"fluid.time_step.cfl={cfl}", timeout=3600)
        assert val["measured"]["max_relative_error"] <= 0.05, (cfl, val["measured"])
        fronts.append(_front_at(tmp_path / f"cfl{cfl}", [1.0, 2.0, 2.5]))
    print(f"front z* at t* 1, 2, 2.5, {across} across, CFL {CFLS}:", np.round(fronts, 3).tolist())
    change = np.abs(fronts[-1] / fronts[-2] - 1.0)
    assert change.max() < 0.015, change


def _measures(out, dx):
    """The second act's measures of benchmarks/peer_second_act.py at every frame: t*, run-up on the far wall,
    centre of mass (lengths over L)."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from peer_second_act import heights
    rows = []
    with h5py.File(out / "result.h5", "r") as f:
        for k, t in enumerate(f["time"][:]):
            pos = f["frames"][f"{k:06d}"]["fluid"]["position"][:]
            rows.append({"t_star": t * T_STAR, **heights(pos[:, 0], pos[:, 1], 0.0, 4 * L, 0.0, dx, L)})
    return rows


def _reference(name):
    with open(REFERENCE_DIR / name) as f:
        rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(l for l in f if not l.startswith("#"))]
    return rows


@pytest.mark.validation
def test_the_second_act_runs_to_t_star_8_beside_pysph(tmp_path):
    """cases/dam_break.toml as it is (40 across, to t* = 8): it completes, its energy only falls (it rises from its
    lowest by less than 0.5 % of its scale), the water's centre of mass follows PySPH's SISPH at the same spacing
    within 0.1 L horizontally and 0.15 L vertically over the whole run (measured 0.03 and 0.09 L: SISPH, inviscid,
    climbs higher late), and the run-up climbs the far wall past 1 L and 2 L within 0.3 of t* of it (measured
    3.48 / 3.83 against 3.5 / 4.0, PySPH's sampled every 0.25)."""
    out = tmp_path / "dam"
    run_case(DAM, out, timeout=3600)
    run = json.loads((out / "run.json").read_text())
    assert run["status"] == "completed" and run["energy"]["largest_rise_relative"] < 0.005, run["energy"]
    mine = _measures(out, L / 40)
    ref = _reference("dam_break_second_act_pysph_sisph_40.csv")
    t_ref = np.array([r["t_star"] for r in ref])
    t_mine = np.array([r["t_star"] for r in mine])
    for key, bound in (("x_c", 0.1), ("y_c", 0.15)):
        diff = np.abs(np.interp(t_ref, t_mine, [r[key] for r in mine]) - [r[key] for r in ref])
        print(key, "largest difference from PySPH SISPH [L]:", round(float(diff.max()), 3))
        assert diff.max() < bound, (key, diff.max())

    def climbs(rows, level):
        return next(r["t_star"] for r in rows if r["runup_right"] >= level)
    for level in (1.0, 2.0):
        print(f"run-up past {level} L at t*", round(climbs(mine, level), 2), "PySPH SISPH", climbs(ref, level))
        assert abs(climbs(mine, level) - climbs(ref, level)) < 0.3
