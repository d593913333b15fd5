"""The solid FMU as the coupler's solid participant (`sphfsi run --solid fmu`, [services] solid = "fmu"): the
coarse gate with the FMU gives the in-process run's probes to the last bit, over both schemes and with the fluid
as a ZeroMQ service; a failing FMU solid fails as in-process; bad combinations are refused; the plate FMU alone
oscillates with the in-process period."""
import contextlib
import io
import json

import fmpy
import h5py
import numpy as np
import pytest

from sphfsi.app.cli import main
from sphfsi.app.runner import RunFailed, run_case
from sphfsi.core.case import load_case
from sphfsi.core.output import read_probes
from sphfsi.fmu.build import build_fmu
from support.paths import DAM, GATE, PLATE

# the explicit scheme with the fluid's Robin interface (the gate's default; docs/method-notes.md, Coupling), and
# the implicit scheme, which saves and restores the FMU's state
GATE_SET = {"explicit": ["numerics.dx=0.0025", "case.end_time=0.002", "output.probe_interval=0.001",
                         "coupling.scheme=explicit", "coupling.interface=robin"],
            "implicit": ["numerics.dx=0.0025", "case.end_time=0.006", "output.probe_interval=0.0005",
                         "coupling.scheme=implicit", "coupling.interface=dirichlet"]}
SCHEMES = pytest.mark.parametrize("scheme", ["explicit", "implicit"])


def gate_run(out, scheme, solid, transport="inprocess"):
    """Probes, failure message (None: completed) and run.json of the coarse gate's first milliseconds."""
    case, raw = load_case(GATE, GATE_SET[scheme])
    failure = None
    try:
        run_case(case, raw, str(GATE), out, quiet=True, transport=transport, solid=solid)
    except RunFailed as e:
        failure = str(e).replace(str(out), "OUT")
    columns, data = read_probes(out)
    return columns, np.asarray(data), failure, json.loads((out / "run.json").read_text())


def _main(args):
    """`sphfsi ARGS` in this process: (exit status, what it wrote on stderr)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        status = main(args)
    return status, err.getvalue()


@pytest.fixture(scope="module")
def gate_reference(tmp_path_factory):
    """The coarse gate with the solid in-process, per scheme."""
    d = tmp_path_factory.mktemp("gate")
    return {s: gate_run(d / s, s, "service") for s in ("explicit", "implicit")}


@pytest.fixture(scope="module")
def gate_with_fmu(tmp_path_factory):
    """The coarse gate with the solid FMU driven through fmpy, per scheme, on first use: (out, gate_run's answer)."""
    done = {}

    def get(scheme):
        if scheme not in done:
            out = tmp_path_factory.mktemp("fmu") / scheme
            done[scheme] = out, gate_run(out, scheme, "fmu")
        return done[scheme]
    return get


# ------------------------------------------------------------------------------------ the coupler's FMU solid
@SCHEMES
def test_coarse_gate_completes_with_either_solid(gate_reference, gate_with_fmu, scheme):
    _, (_, _, failure, _) = gate_with_fmu(scheme)
    assert gate_reference[scheme][2] is None and failure is None


@SCHEMES
def test_gate_with_fmu_writes_the_same_probe_table(gate_reference, gate_with_fmu, scheme):
    columns, ref, _, _ = gate_reference[scheme]
    _, (got_columns, got, _, _) = gate_with_fmu(scheme)
    assert got_columns == columns and got.shape == ref.shape and len(ref) == {"explicit": 3, "implicit": 13}[scheme]


@SCHEMES
def test_gate_with_fmu_gives_the_in_process_probes_to_the_last_bit(gate_reference, gate_with_fmu, scheme):
    """Tip history, coupling iterations, interface force: the implicit scheme saves and restores the FMU's state
    every iteration."""
    columns, ref, _, _ = gate_reference[scheme]
    _, (_, got, _, _) = gate_with_fmu(scheme)
    assert np.abs(ref[:, columns.index("tip_x")]).max() > 1e-5  # the gate has moved
    np.testing.assert_array_equal(got, ref)


def test_implicit_gate_iterates_its_windows(gate_reference):
    columns, ref, _, _ = gate_reference["implicit"]
    assert ref[1:, columns.index("coupling_iterations")].max() > 1  # windows were iterated (state restored)


@SCHEMES
def test_gate_with_fmu_run_json_names_the_fmu_solid(gate_with_fmu, scheme):
    _, (_, _, _, info) = gate_with_fmu(scheme)
    assert info["status"] == "completed" and info["solid"] == "fmu"


@SCHEMES
def test_gate_with_fmu_keeps_the_fmu_it_ran(gate_with_fmu, scheme):
    out, _ = gate_with_fmu(scheme)
    assert (out / "solid.fmu").is_file()


@SCHEMES
def test_gate_with_fmu_writes_the_solid_interface_not_the_solid(gate_with_fmu, scheme):
    out, _ = gate_with_fmu(scheme)
    with h5py.File(out / "result.h5", "r") as f:
        last = f["frames"][sorted(f["frames"])[-1]]
        assert set(last["solid_interface"]) >= {"position", "velocity"} and "solid" not in last


# ------------------------------------------------------------------------ `sphfsi run --solid fmu`, fluid service
@pytest.fixture(scope="module")
def cli_fmu_with_fluid_service(tmp_path_factory):
    """`sphfsi run --solid fmu` with the default transport: the fluid a ZeroMQ service, the solid the FMU."""
    out = tmp_path_factory.mktemp("cli") / "cli"
    args = ["run", str(GATE), "--solid", "fmu", "--quiet", "--out", str(out)]
    for s in GATE_SET["explicit"]:
        args += ["--set", s]
    status, _ = _main(args)
    assert status == 0
    return out


def test_fmu_with_fluid_service_gives_the_in_process_probes(gate_reference, cli_fmu_with_fluid_service):
    columns, ref, _, _ = gate_reference["explicit"]
    got_columns, got = read_probes(cli_fmu_with_fluid_service)
    assert got_columns == columns
    np.testing.assert_array_equal(np.asarray(got), ref)


def test_fmu_with_fluid_service_run_json_names_the_fmu_and_zeromq(cli_fmu_with_fluid_service):
    info = json.loads((cli_fmu_with_fluid_service / "run.json").read_text())
    assert info["solid"] == "fmu" and info["transport"] == "zmq"


# -------------------------------------------------------------------------------- [services] solid = "fmu"
BASE = ["run", str(GATE), "--transport", "inprocess", "--quiet", "--set", "services.solid=fmu"]
for _s in GATE_SET["explicit"]:
    BASE += ["--set", _s]


@pytest.fixture(scope="module")
def case_key_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("key") / "key"
    status, _ = _main(BASE + ["--out", str(out)])
    assert status == 0
    return out


def test_case_key_asks_for_the_solid_fmu(gate_reference, case_key_run):
    """[services] solid = "fmu" in the case does what --solid fmu does."""
    columns, ref, _, _ = gate_reference["explicit"]
    got_columns, got = read_probes(case_key_run)
    assert got_columns == columns
    np.testing.assert_array_equal(np.asarray(got), ref)
    assert json.loads((case_key_run / "run.json").read_text())["solid"] == "fmu"


def test_command_line_wins_over_the_case_key(tmp_path):
    status, _ = _main(BASE + ["--out", str(tmp_path / "cli"), "--solid", "service"])
    assert status == 0
    assert json.loads((tmp_path / "cli" / "run.json").read_text())["solid"] == "service"


def test_case_key_that_is_neither_fmu_nor_an_endpoint_is_one_line_and_exit_2(tmp_path):
    bad = [a if a != "services.solid=fmu" else "services.solid=fmx" for a in BASE]
    status, err = _main(bad + ["--out", str(tmp_path / "bad")])
    assert status == 2
    assert err.count("\n") == 1 and "services.solid" in err and not (tmp_path / "bad").exists()


# --------------------------------------------------------------------------------------- a failing FMU solid
@pytest.fixture(scope="module")
def unstable_runs(tmp_path_factory):
    """The plate made unstable, in-process and as the FMU: {"ref"|"fmu": (exit status, stderr with OUT, out)}."""
    d = tmp_path_factory.mktemp("unstable")
    base = ["run", str(PLATE), "--transport", "inprocess", "--quiet", "--set", "numerics.dx=0.005",
            "--set", "case.end_time=0.05", "--set", "solid.initial_velocity.vf=3.0",
            "--set", "case.energy_tolerance=100"]    # the solid's own guard, not the energy guard (earlier)
    runs = {}
    for name, extra in (("ref", []), ("fmu", ["--solid", "fmu"])):
        status, err = _main(base + ["--out", str(d / name)] + extra)
        runs[name] = status, err.replace(str(d / name), "OUT"), d / name
    return runs


def test_unstable_solid_stops_the_run_with_exit_3_either_way(unstable_runs):
    assert unstable_runs["ref"][0] == 3 and unstable_runs["fmu"][0] == 3


def test_unstable_fmu_solid_gives_the_in_process_message(unstable_runs):
    """Step, time, particle: the same message."""
    ref, got = unstable_runs["ref"][1], unstable_runs["fmu"][1]
    assert "solid unstable at step" in ref and "det F <= 0" in ref
    assert got == ref


def test_unstable_runs_keep_their_output_marked_failed(unstable_runs):
    for name in ("ref", "fmu"):
        assert json.loads((unstable_runs[name][2] / "run.json").read_text())["status"] == "failed"


# -------------------------------------------------------------------------------------- refused combinations
def test_solid_fmu_of_a_case_without_a_solid_is_refused(tmp_path):
    status, err = _main(["run", str(DAM), "--solid", "fmu", "--out", str(tmp_path / "a")])
    assert status == 2
    assert err.count("\n") == 1 and "--solid fmu" in err and "the case has no [solid] section" in err
    assert not (tmp_path / "a").exists()


def test_solid_fmu_and_a_solid_endpoint_exclude_each_other(tmp_path):
    status, err = _main(["run", str(PLATE), "--solid", "fmu", "--connect", "solid=tcp://127.0.0.1:9", "--out",
                         str(tmp_path / "b")])
    assert status == 2
    assert err.count("\n") == 1 and "exclude each other" in err
    assert not (tmp_path / "b").exists()


# ------------------------------------------------------------------------------- the plate FMU alone, its period
@pytest.fixture(scope="module")
def plate_periods(tmp_path_factory):
    """The oscillating plate (8 particles through the thickness, 1.75 periods) run in-process and as the FMU
    alone, stepped by fmpy.simulate_fmu at the case's probe interval (no inputs: a solid-only FMU has no loads),
    both measured the same way from the tip probe: (in-process, FMU, beam theory's period)."""
    from sphfsi.validation.plate import measure_plate, plate_reference
    tmp_path = tmp_path_factory.mktemp("plate8")
    sets = ["numerics.dx=0.0025", "output.interval=0.45"]
    case, raw = load_case(PLATE, sets)
    run_case(case, raw, str(PLATE), tmp_path / "run", quiet=True, transport="inprocess")
    columns, data = read_probes(tmp_path / "run")
    data = np.asarray(data)
    ref = measure_plate(data[:, 0], data[:, columns.index("tip_y")])
    path = build_fmu(PLATE, tmp_path / "plate8.fmu", sets)
    result = fmpy.simulate_fmu(str(path), stop_time=case.case.end_time, output_interval=case.probe_interval,
                               output=["tip_y"])
    got = measure_plate(result["time"], result["tip_y"])
    return ref, got, plate_reference(case)["period_s"]


def test_in_process_plate_oscillates_with_the_beam_period(plate_periods):
    ref, _, beam = plate_periods
    assert abs(ref["period_s"] / beam - 1.0) < 0.05  # the plate oscillates as it should (+3.8 % at this dx)


def test_plate_fmu_alone_has_the_in_process_period(plate_periods):
    ref, got, _ = plate_periods
    assert abs(got["period_s"] / ref["period_s"] - 1.0) < 1e-9


def test_plate_fmu_alone_has_the_in_process_first_peak(plate_periods):
    ref, got, _ = plate_periods
    assert abs(got["first_peak_m"] / ref["first_peak_m"] - 1.0) < 1e-9
