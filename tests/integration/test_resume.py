"""`sphfsi resume DIR`: a run killed (SIGKILL) or terminated (SIGTERM) after a checkpoint goes on from it, and its
probes.csv and last frame are those of the run left alone, to the last bit: the plate in process, the dam break
over ZeroMQ, the coarse gate (implicit, IQN-ILS) over ZeroMQ, in process and with the solid FMU. A corrupt newest
checkpoint is passed over for the one before it with a line saying so; none usable is exit 2 with one line. With
--restart-failed a service killed mid-run (SIGKILL) is launched again and the run goes on from its last checkpoint to
the same numbers (the solid here; the fluid behind the validation marker)."""
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from sphfsi.core.case import CaseError, load_case
from sphfsi.core.interface import interface_indices
from sphfsi.core.output import read_frames
from sphfsi.coupler.remote import RemoteParticipant
from sphfsi.solid_service.participant import SolidParticipant
from support.cli import run_case, sets, sphfsi
from support.services import PLATE as PLATE_SOURCE
from support.paths import DAM, GATE, PLATE
from support.schemes import IMPLICIT

# short runs, each stopped after its first checkpoint past t = 0 with at least a second of computing left
PLATE_SHORT = ("numerics.dx=0.005", "case.end_time=0.1", "output.checkpoint_interval=0.01")
DAM_SHORT = ("numerics.dx=0.0146", "case.end_time=0.03", "output.checkpoint_interval=0.01")
GATE_SHORT = ("numerics.dx=0.0025", "case.end_time=0.002", "output.interval=0.001",
              "output.checkpoint_interval=0.001", *IMPLICIT)


def stopped_run(case, out, overrides, options=(), sig=signal.SIGKILL, after=1):
    """`sphfsi run` stopped by `sig` as soon as checkpoint number `after` is written; returns its exit status."""
    args = [sys.executable, "-m", "sphfsi", "run", str(case), "--out", str(out), "--quiet", *options, *sets(*overrides)]
    run = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    while run.poll() is None and time.monotonic() < deadline:
        if (out / "checkpoints" / f"{after:06d}.ckpt").exists():
            run.send_signal(sig)
            break
        time.sleep(0.02)
    _, err = run.communicate(timeout=120)
    assert run.returncode in (-signal.SIGKILL, 143), f"the run was not stopped ({run.returncode}): {err[-800:]}"
    return run.returncode


def resumed(out, *options):
    result = sphfsi("resume", out, "--quiet", *options)
    assert result.returncode == 0, result.stderr[-2000:]
    return result


def last_frames(out_a, out_b):
    (t_a, a), (t_b, b) = read_frames(out_a)[-1], read_frames(out_b)[-1]
    return t_a, a, t_b, b


def assert_same_last_frame(out, ref):
    t, frame, t_ref, frame_ref = last_frames(out, ref)
    assert t == t_ref and frame.keys() == frame_ref.keys()
    for name, fields in frame_ref.items():
        assert fields.keys() == frame[name].keys()
        for field, values in fields.items():
            assert np.array_equal(frame[name][field], values), (name, field)


# ------------------------------------------------------------------------------- a participant's state over ZeroMQ
def test_a_state_travels_to_a_service_and_one_of_another_form_is_refused(solid_service, plate):
    case, raw = plate
    local = SolidParticipant(case, PLATE_SOURCE)
    local.initialise()
    local.advance(0.004)
    with RemoteParticipant(solid_service.endpoint, "solid", raw, PLATE_SOURCE, process=solid_service.process,
                           secure=solid_service.secure) as remote:
        remote.initialise()
        assert remote.set_state(local.get_state()) == 0.004
        local.advance(0.008)
        remote.advance(0.008)
        assert np.array_equal(remote.probe_values(), local.probe_values())   # goes on bit for bit
        bad = local.get_state()
        bad["solver"]["x"] = bad["solver"]["x"][:-1]
        with pytest.raises(CaseError, match=r"solid state\.solver\.x: expected shape"):
            remote.set_state(bad)
        with pytest.raises(CaseError, match="not a state of the solid participant"):
            remote.set_state({"format": "sphfsi-fluid-state-1"})
        assert np.array_equal(remote.probe_values(), local.probe_values())   # a refused state changes nothing


# ---------------------------------------------------------------------------------------------------- the plate
@pytest.fixture(scope="module")
def plate_ref(tmp_path_factory):
    out = tmp_path_factory.mktemp("resume") / "plate_ref"
    run_case(PLATE, out, *PLATE_SHORT, options=["--transport", "inprocess"])
    return out


@pytest.fixture(scope="module")
def plate_stopped(tmp_path_factory):
    """The plate in process terminated (SIGTERM) after its checkpoints at 0.01 and 0.02 s (two kept)."""
    out = tmp_path_factory.mktemp("resume") / "plate"
    status = stopped_run(PLATE, out, PLATE_SHORT, ["--transport", "inprocess"], sig=signal.SIGTERM, after=2)
    return out, status


@pytest.fixture(scope="module")
def plate_resumed(plate_stopped, tmp_path_factory):
    """The stopped plate resumed with its newest checkpoint corrupt (one byte flipped): from the one before."""
    out = tmp_path_factory.mktemp("resume") / "plate_resumed"
    shutil.copytree(plate_stopped[0], out)
    newest = out / "checkpoints" / "000002.ckpt"
    data = bytearray(newest.read_bytes())
    data[len(data) // 2] ^= 0xFF
    newest.write_bytes(bytes(data))
    return out, resumed(out)


def test_a_terminated_run_says_interrupted_and_keeps_its_last_two_checkpoints(plate_stopped):
    out, status = plate_stopped
    info = json.loads((out / "run.json").read_text())
    assert status == 143 and info["status"] == "interrupted"
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["000001.ckpt", "000002.ckpt"]
    assert info["checkpoints"]["last"] == {"sequence": 2, "time": pytest.approx(0.02)}


def test_the_resumed_plate_repeats_the_uninterrupted_probes_and_frames(plate_resumed, plate_ref):
    out, _ = plate_resumed
    assert (out / "probes.csv").read_bytes() == (plate_ref / "probes.csv").read_bytes()
    # the energy account goes on from the same start (its reference and lowest point kept in the checkpoint)
    assert (out / "steps_energy.csv").read_bytes() == (plate_ref / "steps_energy.csv").read_bytes()
    assert_same_last_frame(out, plate_ref)
    assert (out / "result.xdmf").read_bytes() == (plate_ref / "result.xdmf").read_bytes()


def test_a_corrupt_newest_checkpoint_is_passed_over_for_the_one_before_with_a_line(plate_resumed):
    lines = [ln for ln in plate_resumed[1].stderr.splitlines() if "checkpoint" in ln]
    assert len(lines) == 1 and "000002.ckpt is unusable (corrupt: checksum mismatch); resuming from the one " \
                               "before it, 000001.ckpt" in lines[0]


def test_the_resumed_run_records_where_it_went_on_from(plate_resumed):
    info = json.loads((plate_resumed[0] / "run.json").read_text())
    assert info["status"] == "completed"
    assert [(r["checkpoint"], r["time"]) for r in info["resumed"]] == [(1, pytest.approx(0.01))]


def test_no_usable_checkpoint_is_bad_input_in_one_line_and_changes_nothing(plate_stopped, tmp_path):
    out = tmp_path / "plate"
    shutil.copytree(plate_stopped[0], out)
    (out / "checkpoints" / "000002.ckpt").write_bytes(b"SPHFSICK")              # truncated
    first = out / "checkpoints" / "000001.ckpt"
    first.write_bytes(first.read_bytes()[:-10])                                   # truncated too
    probes = (out / "probes.csv").read_bytes()
    result = sphfsi("resume", out)
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert "no usable checkpoint" in result.stderr and "truncated" in result.stderr
    assert (out / "probes.csv").read_bytes() == probes


def test_a_completed_run_is_not_resumed(plate_ref):
    result = sphfsi("resume", plate_ref)
    assert result.returncode == 2 and "completed" in result.stderr


# ---------------------------------------------------------------------------------------------------- dam break
def test_the_dam_break_killed_over_zeromq_resumes_to_the_same_numbers(tmp_path):
    ref, out = tmp_path / "ref", tmp_path / "dam"
    run_case(DAM, ref, *DAM_SHORT, options=["--transport", "inprocess"])
    assert stopped_run(DAM, out, DAM_SHORT, ["--transport", "zmq"]) == -signal.SIGKILL
    resumed(out)
    assert (out / "probes.csv").read_bytes() == (ref / "probes.csv").read_bytes()
    assert_same_last_frame(out, ref)


# ------------------------------------------------------------------------------------------- the coupled gate
@pytest.fixture(scope="module")
def gate_ref(tmp_path_factory):
    """The coarse gate's first two windows, uninterrupted, in process."""
    out = tmp_path_factory.mktemp("resume") / "gate_ref"
    run_case(GATE, out, *GATE_SHORT, options=["--transport", "inprocess"])
    return out


def assert_same_gate(out, ref):
    assert (out / "probes.csv").read_bytes() == (ref / "probes.csv").read_bytes()
    assert (out / "steps_coupling.csv").read_bytes() == (ref / "steps_coupling.csv").read_bytes()
    assert (out / "steps_energy.csv").read_bytes() == (ref / "steps_energy.csv").read_bytes()
    assert_same_last_frame(out, ref)


def test_the_gate_killed_over_zeromq_after_a_window_resumes_to_the_same_numbers(gate_ref, tmp_path):
    out = tmp_path / "gate"
    stopped_run(GATE, out, GATE_SHORT, ["--transport", "zmq"])
    resumed(out)
    assert_same_gate(out, gate_ref)


def test_the_gate_in_process_goes_on_from_a_checkpoint_its_files_ran_past(gate_ref, tmp_path):
    # the uninterrupted run's directory, as a run stopped after its last frame would leave it (a frame, probe rows
    # and step-log lines past its last checkpoint, at 0.001 s): resumed, it computes its last window again
    out = tmp_path / "gate"
    shutil.copytree(gate_ref, out)
    info = json.loads((out / "run.json").read_text())
    (out / "run.json").write_text(json.dumps({**info, "status": "interrupted"}))
    resumed(out, "--transport", "inprocess")
    assert_same_gate(out, gate_ref)


def test_the_gate_with_the_solid_fmu_resumes_to_the_same_numbers(gate_ref, tmp_path):
    out = tmp_path / "gate"
    stopped_run(GATE, out, GATE_SHORT, ["--solid", "fmu"])
    resumed(out)
    assert (out / "probes.csv").read_bytes() == (gate_ref / "probes.csv").read_bytes()
    t, frame, t_ref, ref = last_frames(out, gate_ref)
    assert t == t_ref
    for name in ref.keys() - {"solid"}:            # the FMU's frames hold its interface, not the whole solid
        assert all(np.array_equal(frame[name][f], ref[name][f]) for f in ref[name]), name
    interface = interface_indices(load_case(GATE, list(GATE_SHORT))[0])
    assert np.array_equal(frame["solid_interface"]["position"], ref["solid"]["position"][interface])


# ------------------------------------------------------------------------------------------ --restart-failed
def service_pid(coupler: int, kind: str) -> int | None:
    out = subprocess.run(["ps", "-o", "pid=,args=", "--ppid", str(coupler)], capture_output=True, text=True).stdout
    pids = [int(line.split()[0]) for line in out.splitlines() if f"sphfsi.{kind}_service" in line]
    return pids[0] if pids else None


@pytest.mark.parametrize("kind", ["solid", pytest.param("fluid", marks=pytest.mark.validation)])
def test_a_service_killed_mid_run_is_restarted_from_the_last_checkpoint(gate_ref, tmp_path, kind):
    out = tmp_path / "gate"
    args = [sys.executable, "-m", "sphfsi", "run", str(GATE), "--out", str(out), "--quiet", "--restart-failed", "1",
            *sets(*GATE_SHORT)]
    run = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline, killed = time.monotonic() + 300, None
    while run.poll() is None and time.monotonic() < deadline and killed is None:
        if (out / "checkpoints" / "000001.ckpt").exists():
            killed = service_pid(run.pid, kind)
            os.kill(killed, signal.SIGKILL)
        time.sleep(0.02)
    _, err = run.communicate(timeout=300)
    assert killed and run.returncode == 0, err[-1500:]
    assert "restart 1 of 1: the participants start again from checkpoint 000001.ckpt" in err
    assert_same_gate(out, gate_ref)
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "completed" and info["resumed"][-1]["restart"] == 1
