"""The Python API (sphfsi.load_case, sphfsi.run, sphfsi.open_run; app/api.py): the same run as the command line,
results as arrays, a finished run read back, bad input as CaseError naming it."""
import subprocess
import sys

import numpy as np
import pytest

import sphfsi
from support.paths import DAM, PLATE, ROOT

SMALL = {"numerics.dx": 0.005, "case.end_time": 0.02}


@pytest.fixture(scope="module")
def plate_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("api") / "plate"
    return sphfsi.run(sphfsi.load_case(PLATE, SMALL), out=out, transport="inprocess")


@pytest.fixture(scope="module")
def cli_plate_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("api_cli") / "plate"
    cmd = [sys.executable, "-m", "sphfsi", "run", str(PLATE), "--out", str(out), "--transport", "inprocess",
           "--quiet"]
    for key, value in SMALL.items():
        cmd += ["--set", f"{key}={value}"]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert done.returncode == 0, done.stderr
    return out


def test_dict_and_list_overrides_and_fidelity_give_the_same_case():
    as_dict = sphfsi.load_case(PLATE, SMALL)
    as_list = sphfsi.load_case(PLATE, [f"{k}={v}" for k, v in SMALL.items()])
    assert as_dict.raw == as_list.raw and as_dict.case == as_list.case
    assert as_dict.case.numerics.dx == 0.005 and as_dict.name == "oscillating_plate"
    draft = sphfsi.load_case(DAM, fidelity="draft")
    assert draft.case.numerics.dx != sphfsi.load_case(DAM).case.numerics.dx
    # more overrides on top of the first, which stay
    longer = as_dict.with_overrides({"case.end_time": 0.03})
    assert longer.case.case.end_time == 0.03 and longer.case.numerics.dx == 0.005


def test_a_run_gives_its_probes_as_arrays_and_its_run_json(plate_run):
    assert plate_run.status == "completed"
    probes = plate_run.probes
    assert list(probes) == ["t", "tip_x", "tip_y"]
    assert probes["t"][0] == 0.0 and probes["t"][-1] == pytest.approx(0.02)
    assert np.all(np.isfinite(probes["tip_y"])) and probes["tip_y"].max() > 1e-4   # the plate moves
    assert plate_run.info["case"]["numerics"]["dx"] == 0.005 and plate_run.info["wall_time"] > 0


def test_the_api_run_is_the_command_lines_to_the_last_bit(plate_run, cli_plate_dir):
    cli = sphfsi.open_run(cli_plate_dir)
    for column, values in plate_run.probes.items():
        np.testing.assert_array_equal(values, cli.probes[column])
    assert (plate_run.dir / "probes.csv").read_bytes() == (cli_plate_dir / "probes.csv").read_bytes()


def test_a_finished_run_is_read_back_frame_by_frame(plate_run):
    run = sphfsi.open_run(plate_run.dir)
    times = run.frame_times
    assert times[0] == 0.0 and len(times) >= 2
    last = run.frame(-1)
    assert set(last) == {"solid"} and last["solid"]["position"].shape[1] == 2
    assert not np.array_equal(last["solid"]["position"], run.frame(0)["solid"]["position"])
    with pytest.raises(IndexError, match=f"frame {len(times)} of {len(times)}"):
        run.frame(len(times))
    assert run.plots and all(p.suffix == ".png" for p in run.plots)


def test_a_run_without_reference_data_in_reach_says_so_in_its_validation(plate_run):
    # the plate's reference period needs a longer run: the comparison says why it was not made
    assert plate_run.validation is not None and "unavailable" in plate_run.validation


def test_step_logs_are_read_as_arrays_and_a_missing_one_is_named(tmp_path):
    run = sphfsi.run(sphfsi.load_case(DAM, {"case.end_time": 0.005}, fidelity="draft"), out=tmp_path / "dam",
                     transport="inprocess", plots=False)
    steps = run.steps("fluid")
    assert len(steps["t"]) >= 2 and np.all(np.diff(steps["t"]) > 0)
    with pytest.raises(sphfsi.CaseError, match="no step log 'solid' in this run \\(it has: energy, fluid\\)"):
        run.steps("solid")
    assert not run.plots


@pytest.mark.parametrize("call, message", [
    (lambda tmp: sphfsi.load_case(PLATE, {"numerics.dx": -1.0}), "numerics.dx = -1.0"),
    (lambda tmp: sphfsi.load_case(PLATE, {"numerics.dx": float("nan")}), "must be finite"),
    (lambda tmp: sphfsi.load_case(PLATE, {"numerics.dx": object()}), "a number, boolean, string or list"),
    (lambda tmp: sphfsi.load_case(PLATE, "numerics.dx=1"), "a dict"),
    (lambda tmp: sphfsi.load_case(tmp / "none.toml"), "none.toml"),
    (lambda tmp: sphfsi.run(sphfsi.load_case(PLATE), out=tmp / "x", transport="carrier pigeon"),
     "transport 'carrier pigeon': choose one of"),
    (lambda tmp: sphfsi.run(sphfsi.load_case(PLATE), out=tmp / "x", solid="clay"), "solid 'clay': choose one of"),
    (lambda tmp: sphfsi.run(42, out=tmp / "x"), "expected a case from sphfsi.load_case or a case file path"),
    (lambda tmp: sphfsi.run(sphfsi.load_case(PLATE), out=tmp / "x", restart_failed=-1), "must be 0 or more"),
    (lambda tmp: sphfsi.open_run(tmp / "nothing"), "no such run directory"),
    (lambda tmp: sphfsi.open_run(tmp), "not a run directory"),
])
def test_bad_input_is_a_case_error_naming_it(tmp_path, call, message):
    with pytest.raises(sphfsi.CaseError, match=message.replace("(", "\\(").replace(")", "\\)")):
        call(tmp_path)
    assert not (tmp_path / "x").exists()   # nothing written


def test_a_run_over_an_earlier_one_needs_overwrite(plate_run):
    with pytest.raises(sphfsi.CaseError, match="overwrite"):
        sphfsi.run(sphfsi.load_case(PLATE, SMALL), out=plate_run.dir, transport="inprocess")


def test_a_run_over_zeromq_services_gives_the_in_process_probes(plate_run, tmp_path):
    over_services = sphfsi.run(sphfsi.load_case(PLATE, SMALL), out=tmp_path / "zmq", transport="zmq", plots=False)
    assert over_services.info["transport"] == "zmq"
    for column, values in plate_run.probes.items():
        np.testing.assert_array_equal(values, over_services.probes[column])


@pytest.mark.parametrize("content, message", [(b"{not json", "cannot be read as a run's run.json"),
                                              (b"\xff\xfe", "cannot be read as a run's run.json"),
                                              (b"[1, 2]", "a JSON list, not an object")])
def test_a_damaged_run_json_is_named(tmp_path, content, message):
    (tmp_path / "run.json").write_bytes(content)
    with pytest.raises(sphfsi.CaseError, match=message):
        sphfsi.open_run(tmp_path).status


def test_a_damaged_probe_table_is_named_with_its_line(plate_run, tmp_path):
    import shutil
    copy = tmp_path / "copy"
    shutil.copytree(plate_run.dir, copy)
    with open(copy / "probes.csv", "a") as fh:
        fh.write("0.5,1.0\n")   # two values for three columns
    with pytest.raises(sphfsi.CaseError, match=r"probes.csv:\d+: 2 values for 3 columns"):
        sphfsi.open_run(copy).probes
