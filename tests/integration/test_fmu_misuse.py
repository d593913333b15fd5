"""The solid FMU misused where FMI 2.0 says what must happen (its guard layer, fmu/fmi2_guard.c): from a C host,
each scenario in a process of its own (tests/integration/fmu_misuse_host.c), so that a crash fails only its test,
and the same calls from fmpy in this process."""
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import fmpy
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from sphfsi.fmu.build import build_fmu
from support.fmu import PLATE_SET, STEP, Instance, compile_c_host, extracted, host_environment
from support.paths import PLATE, ROOT

SCENARIOS = ["double_free", "call_after_free", "step_after_terminate", "set_output", "set_unknown",
             "set_parameter_late", "long_step", "wrong_guid", "state_twice_freed", "bad_parameter"]
ERROR = 3


@pytest.fixture(scope="module")
def plate(tmp_path_factory):
    return build_fmu(PLATE, tmp_path_factory.mktemp("misuse") / "plate.fmu", PLATE_SET)


@pytest.fixture(scope="module")
def runs(plate, tmp_path_factory):
    """Every scenario of the misuse host run against the plate FMU, two at a time: scenario -> finished
    process."""
    tmp = tmp_path_factory.mktemp("misuse_host")
    exe, libpython = compile_c_host(ROOT / "tests" / "integration" / "fmu_misuse_host.c", tmp / "fmu_misuse_host")
    binary, resources, md = extracted(plate, tmp / "plate")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unknown = max(vr.values()) + 7

    def run(scenario):
        args = [str(exe), str(libpython), str(binary), resources, md.guid, scenario, str(vr["tip_x"]),
                str(vr["damping"]), str(unknown)]
        return subprocess.run(args, capture_output=True, text=True, env=host_environment(), cwd=tmp, timeout=300)
    with ThreadPoolExecutor(2) as pool:
        return dict(zip(SCENARIOS, pool.map(run, SCENARIOS))) | {"unknown": unknown, "vr": vr}


def statuses(run) -> dict:
    """The host's "LABEL STATUS" lines; fails the test if the host did not survive (a crash, an abort)."""
    assert run.returncode == 0 and run.stdout.endswith("survived\n"), \
        f"the host did not survive (exit {run.returncode}):\n{run.stdout}\n{run.stderr[-3000:]}"
    return dict(line.rsplit(" ", 1) for line in run.stdout.splitlines() if " " in line)


# ---------------------------------------------------------------------------------------------- from a C host
def test_a_second_free_instance_is_ignored(runs):
    out = statuses(runs["double_free"])
    assert out["terminate"] == "0" and "freed twice" in runs["double_free"].stdout


def test_every_call_on_a_freed_instance_is_an_error(runs):
    out = statuses(runs["call_after_free"])
    after = {k: v for k, v in out.items() if k.endswith("_after_free")}
    assert len(after) == 11 and set(after.values()) == {str(ERROR)}, after


def test_a_freed_handle_does_not_reach_a_newer_instance(runs):
    out = statuses(runs["call_after_free"])
    assert out["step_new"] == "0" and out["step_old_after_new"] == str(ERROR) and out["terminate_new"] == "0"


def test_do_step_after_terminate_is_an_error_with_a_log_line(runs):
    out = statuses(runs["step_after_terminate"])
    assert out["step_after_terminate"] == str(ERROR)
    assert out["get_real_after_terminate"] == "0"   # reading the last values is allowed
    assert out["terminate_again"] == str(ERROR)
    assert "[misuse status 3] fmi2DoStep is not allowed in state terminated" in runs["step_after_terminate"].stderr


def test_set_real_on_an_output_is_an_error_with_a_log_line(runs):
    out = statuses(runs["set_output"])
    assert out["set_output"] == str(ERROR) and out["step"] == "0"   # refused, nothing changed
    assert (f"fmi2SetReal: value reference {runs['vr']['tip_x']} (tip_x) is an output: only inputs and parameters "
            "can be set") in runs["set_output"].stderr


def test_set_and_get_real_of_an_unknown_reference_are_errors_with_a_log_line(runs):
    out = statuses(runs["set_unknown"])
    assert out["set_unknown"] == str(ERROR) and out["get_unknown"] == str(ERROR)
    assert out["get_unknown_value"] == "nan" and out["step"] == "0"
    err = runs["set_unknown"].stderr
    assert f"fmi2SetReal: value reference {runs['unknown']} is no variable of this FMU" in err
    assert f"fmi2GetReal: value reference {runs['unknown']} is no variable of this FMU" in err


def test_set_real_of_a_fixed_parameter_after_initialisation_is_an_error(runs):
    out = statuses(runs["set_parameter_late"])
    assert out["set_parameter_after_init"] == str(ERROR)
    assert "(damping) is a fixed parameter: it can be set only before fmi2ExitInitializationMode" in \
        runs["set_parameter_late"].stderr


def test_an_over_long_do_step_is_refused_at_once_naming_the_bound(runs):
    out = statuses(runs["long_step"])
    assert out["long_step"] == str(ERROR) and float(out["long_step_seconds"]) < 0.5
    assert out["step"] == "0"   # the instance steps on
    assert ("fmi2DoStep at t = 0 s: step size 1000000 s is longer than this FMU's bound on one step, 0.01 s "
            "(the case's end time, case.end_time") in runs["long_step"].stderr


def test_a_wrong_guid_fails_instantiation(runs):
    out = statuses(runs["wrong_guid"])
    assert out["instantiate"] == "null"
    assert "fmi2Instantiate: GUID '{00000000-0000-0000-0000-000000000000}' is not this FMU's" in \
        runs["wrong_guid"].stderr


def test_a_freed_fmu_state_is_refused(runs):
    out = statuses(runs["state_twice_freed"])
    assert out["free_state"] == "0" and out["free_state_again"] == str(ERROR)
    assert out["set_freed_state"] == str(ERROR) and out["step"] == "0"


def test_a_parameter_the_case_rejects_is_an_error_of_exit_initialisation(runs):
    out = statuses(runs["bad_parameter"])
    assert out["set_parameter"] == "0" and out["exit"] == str(ERROR) and out["step"] == str(ERROR)
    assert "cannot build the solid: parameters" in runs["bad_parameter"].stderr


def _rewrite_table(table, changes: dict) -> None:
    """The guard table with the lines of the keys in `changes` given those values."""
    lines = [f"{line.split()[0]} {changes[line.split()[0]]}" if line.split() and line.split()[0] in changes else line
             for line in table.read_text().splitlines()]
    table.write_text("\n".join(lines) + "\n")


def _host_alone_with_table(plate, tmp_path, changes: dict):
    """The C host under env -i on the plate FMU whose guard table has `changes`: the finished process."""
    exe, _ = compile_c_host(ROOT / "tests" / "integration" / "fmu_host.c", tmp_path / "fmu_host")
    binary, resources, md = extracted(plate, tmp_path / "plate")
    _rewrite_table(tmp_path / "plate" / "resources" / "fmi2_guard.txt", changes)
    run = subprocess.run([str(exe), "-", str(binary), resources, md.guid, repr(STEP), "1", "0"], capture_output=True,
                         text=True, env={}, timeout=60)
    assert run.returncode == 1 and "fmi2Instantiate failed" in run.stderr   # the host's dlopen of the FMU worked
    return run


def test_an_fmu_whose_python_is_gone_fails_instantiation_naming_the_library(plate, tmp_path):
    """A host without Python, and the Python the FMU was built with not on this machine (its table points
    elsewhere): fmi2Instantiate returns NULL with a message naming the library, instead of a crash."""
    run = _host_alone_with_table(plate, tmp_path, {"python_library": "/nowhere/libpython3.11.so.1.0",
                                                   "python_soname": "libpython-not-installed.so.1"})
    assert "cannot load the Python library this FMU was built with: /nowhere/libpython3.11.so.1.0" in run.stderr
    assert "libpython-not-installed.so.1" in run.stderr


def test_an_fmu_whose_standard_library_is_gone_is_refused_before_python_starts(plate, tmp_path):
    """A missing standard library would end the host's process inside the interpreter's start: refused first."""
    run = _host_alone_with_table(plate, tmp_path, {"python_stdlib": "/nowhere/lib/python3.11"})
    assert "the standard library of the Python this FMU was built with is not at /nowhere/lib/python3.11" in run.stderr


# ------------------------------------------------------------------------------------------ from fmpy, in process
def test_fmpy_wrong_guid_fails_instantiation(plate, capsys):
    md = fmpy.read_model_description(str(plate))
    fmu = FMU2Slave(guid="not-the-guid", unzipDirectory=fmpy.extract(str(plate)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="guid")
    with pytest.raises(Exception, match="Failed to instantiate"):
        fmu.instantiate(loggingOn=True)
    fmu.freeLibrary()
    assert "fmi2Instantiate: GUID 'not-the-guid' is not this FMU's" in capsys.readouterr().out


def test_fmpy_over_long_do_step_is_an_error_at_once(plate, capsys):
    inst = Instance(plate, "long")
    started = time.perf_counter()
    with pytest.raises(FMICallException, match="error"):
        inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e6)
    assert time.perf_counter() - started < 0.5
    inst.step()   # refused, nothing changed
    inst.close()
    assert "step size 1000000 s is longer than this FMU's bound on one step, 0.01 s" in capsys.readouterr().out


def test_fmpy_a_step_as_long_as_the_bound_is_taken(plate):
    inst = Instance(plate, "bound")
    inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)
    assert inst.get(["solid_time"])[0] == 0.01
    inst.close()


def test_fmpy_do_step_after_terminate_is_an_error(plate, capsys):
    inst = Instance(plate, "terminated")
    inst.step()
    inst.fmu.terminate()
    with pytest.raises(FMICallException, match="error"):
        inst.fmu.doStep(currentCommunicationPoint=STEP, communicationStepSize=STEP)
    inst.fmu.freeInstance()
    assert "fmi2DoStep is not allowed in state terminated" in capsys.readouterr().out


def test_fmpy_reset_makes_a_terminated_instance_new(plate, capsys):
    inst = Instance(plate, "reset")
    inst.step()
    first = inst.get(["tip_y"])
    inst.fmu.terminate()
    inst.fmu.reset()
    inst.fmu.setupExperiment(startTime=0.0)
    inst.fmu.enterInitializationMode()
    inst.fmu.exitInitializationMode()
    inst.t = 0.0
    inst.step()
    assert inst.get(["tip_y"]) == first
    inst.close()


def test_an_fmu_for_another_python_version_is_refused_before_its_backend_loads(plate, tmp_path):
    """pythonfmu's wrapper is built against one Python's C API: in a process with another version it would
    crash the host, so the guard compares the version recorded at build time first."""
    run = _host_alone_with_table(plate, tmp_path, {"python_version": "2.7"})
    assert f"this FMU was built for Python 2.7, the Python in this process is {sys.version.split()[0]}" in run.stderr


def test_fmpy_in_a_python_of_another_version_than_the_fmus_is_refused(plate, capsys):
    """The same check in a host that runs Python itself (fmpy here, the table saying another version)."""
    from pathlib import Path
    md = fmpy.read_model_description(str(plate))
    unzipped = Path(fmpy.extract(str(plate)))
    _rewrite_table(unzipped / "resources" / "fmi2_guard.txt", {"python_version": "3.99"})
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipped), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="version")
    with pytest.raises(Exception, match="Failed to instantiate"):
        fmu.instantiate(loggingOn=True)
    fmu.freeLibrary()
    assert "this FMU was built for Python 3.99, the Python in this process is" in capsys.readouterr().out
