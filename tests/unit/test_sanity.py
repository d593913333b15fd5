"""Case sanity before anything starts (app/sanity.py, core/case/schema.py): particles counted from the case's keys
as the scenes build them, the memory and output estimates, and the refusals (memory, frames, probe rows, disk),
all without building anything."""
import time

import pytest

from sphfsi.app import sanity
from sphfsi.app.study.execute import BAD_INPUT, PointTask, run_point
from sphfsi.app.study.points import Point
from sphfsi.core.case import CaseError, load_case
from sphfsi.core.case.load import FIDELITIES
from support.paths import CASES, DAM, GATE, PLATE
GiB = 1 << 30
MACHINE = 24 * GiB   # this machine's size (the workplace's machines are all of it)


def _levels():
    for path in sorted(CASES.glob("*.toml")):
        for level in FIDELITIES:
            try:
                case, _ = load_case(path, [f"case.fidelity={level}"])
            except CaseError:      # a level the case does not define
                continue
            yield pytest.param(path, case, id=f"{path.stem}-{level}")


def _built_counts(case) -> dict:
    """Particles per kind as the scenes build them (their geometry only: no solver, no neighbour search)."""
    counts = {"fluid": 0, "walls": 0, "structure": 0, "solid": 0}
    if case.solid is not None:
        from sphfsi.solid_service.scene import build_particles
        counts["solid"] = len(build_particles(case, "test")[0].X)
    if case.fluid is not None:
        from sphfsi.fluid_service.scene import _without_solid, build_fluid_particles, build_structure, build_walls
        walls = build_walls(case, "test")
        if case.coupled:
            walls = [_without_solid(w, case) for w in walls]
            counts["structure"] = len(build_structure(case, "test").x)
        counts["walls"] = sum(len(w.x) for w in walls)
        counts["fluid"] = len(build_fluid_particles(case, "test", walls))
    return counts


@pytest.mark.parametrize("path, case", list(_levels()))
def test_particle_count_is_the_scenes_count(path, case):
    built, counted = _built_counts(case), sanity.count_particles(case)
    # exact, except where a solid block reaches into a wall (the baffle's clamp in the floor): its wall particles,
    # dropped when the scene is built, are counted (2-6 of 738-1458)
    assert {k: v for k, v in counted.items() if k != "walls"} == {k: v for k, v in built.items() if k != "walls"}
    assert built["walls"] <= counted["walls"] <= built["walls"] + 6


@pytest.mark.parametrize("path, case", list(_levels()))
def test_every_shipped_case_at_every_level_passes_on_this_machine(path, case):
    for transport in ("zmq", "inprocess"):
        est = sanity.estimate_case(case, transport)
        est.available_bytes = MACHINE
        assert sanity.problems(case, est) == []
        assert est.memory_bytes < 0.1 * MACHINE    # the gate, the largest: about 0.6 GiB
    sanity.check_run(case, str(path))               # and with the memory this machine has now


def test_the_restated_kernel_support_and_wall_layers_are_the_solvers():
    from sphfsi.core.kernel import SUPPORT
    from sphfsi.fluid_service.scene import wall_layer_count
    assert sanity.SUPPORT == SUPPORT
    for h_over_dx in (1.01, 1.2, 1.5, 2.0):
        assert sanity.wall_layer_count(h_over_dx * 0.003, 0.003) == wall_layer_count(h_over_dx * 0.003, 0.003)


def test_dx_1e_5_is_refused_at_once_naming_the_key_and_the_estimate():
    case, _ = load_case(DAM, ["numerics.dx=1e-5"])
    start = time.perf_counter()
    with pytest.raises(CaseError) as e:
        sanity.check_run(case, str(DAM))
    assert time.perf_counter() - start < 0.1          # counted from the keys: nothing is built
    msg = str(e.value)
    assert msg.startswith(f"{DAM}: numerics.dx = 1e-05: the run would need about 1.34 TiB of memory")
    assert "426 million fluid" in msg and "this machine has available" in msg and "\n" not in msg


def test_a_fine_solid_names_solid_dx():
    case, _ = load_case(GATE, ["solid.dx=5e-6"])          # 16.6 million solid particles, 40 GiB
    est = sanity.estimate_case(case, "zmq")
    est.available_bytes = MACHINE
    (msg,) = sanity.problems(case, est)
    assert msg.startswith("solid.dx = 5e-06: the run would need") and "a larger solid.dx" in msg


def test_memory_is_not_checked_where_the_available_memory_is_unknown(monkeypatch):
    monkeypatch.setattr(sanity, "available_memory", lambda: None)
    case, _ = load_case(DAM, ["numerics.dx=1e-5"])
    est = sanity.check_run(case, str(DAM))
    assert est.available_bytes is None
    assert "available memory unknown here: not checked" in dict(sanity.describe(est))["memory"]


def test_available_memory_is_memavailable():
    with open("/proc/meminfo") as f:
        kib = next(int(line.split()[1]) for line in f if line.startswith("MemAvailable:"))
    assert abs(sanity.available_memory() - 1024 * kib) < 2 * GiB     # other processes come and go meanwhile


def test_services_elsewhere_are_not_counted_in_this_machines_memory():
    case, _ = load_case(GATE)
    here = sanity.estimate_case(case, "zmq")
    elsewhere = sanity.estimate_case(case, "zmq", remote={"fluid"})
    assert [name for name, _ in here.processes] == ["coupler", "solid service", "fluid service"]
    assert [name for name, _ in elsewhere.processes] == ["coupler", "solid service"] and elsewhere.remote == ["fluid"]
    case, _ = load_case(GATE, ['services.fluid="tcp://otherhost:5555"'])
    assert sanity.check_run(case, str(GATE)).remote == ["fluid"]


def test_one_process_holds_less_than_three():
    case, _ = load_case(GATE)
    alone, services = sanity.estimate_case(case, "inprocess"), sanity.estimate_case(case, "zmq")
    assert alone.processes[0][0] == "one process" and alone.memory_bytes < services.memory_bytes


def test_frames_over_the_cap_are_refused_naming_output_interval():
    case, _ = load_case(DAM, ["output.interval=1e-6"])       # 700 001 frames
    with pytest.raises(CaseError) as e:
        sanity.check_run(case, str(DAM))
    assert f"{DAM}: output.interval = 1e-06: 700,001 frames to case.end_time = 0.7 s" in str(e.value)
    assert "more than the cap of 100,000" in str(e.value)


def test_probe_rows_over_the_cap_are_refused_naming_output_probe_interval():
    case, _ = load_case(PLATE, ["output.probe_interval=1e-8", "case.end_time=1.0"])
    with pytest.raises(CaseError) as e:
        sanity.check_run(case, str(PLATE))
    assert "output.probe_interval = 1e-08: 100 million probe rows" in str(e.value)
    case, _ = load_case(PLATE, ["output.interval=1e-6", "output.probe_interval=1e-8"])
    est = sanity.estimate_case(case)
    assert est.frames == 450_001 and est.probe_rows == 45_000_001
    assert len(sanity.problems(case, est)) == 2         # both named in the one line


def test_the_default_probe_interval_is_named_as_such():
    case, _ = load_case(DAM, ["output.probe_interval=1e-3", "case.end_time=20000"])
    case.output.probe_interval = None      # interval / 20 = 5e-4: 40 million rows
    est = sanity.estimate_case(case)
    assert "output.probe_interval (default output.interval / 20) = 0.0005" in sanity.problems(case, est)[-1]


def test_a_result_file_larger_than_the_free_disk_is_refused(monkeypatch, tmp_path):
    monkeypatch.setattr(sanity, "_free_disk", lambda out: 1 << 20)
    case, _ = load_case(DAM)                                   # 71 frames, about 25 MiB (the full run wrote 24.97)
    with pytest.raises(CaseError) as e:
        sanity.check_run(case, str(DAM), out=tmp_path / "run")
    assert "output.interval = 0.01: result.h5 would take about 25.5 MiB (71 frames" in str(e.value)
    sanity.check_run(case, str(DAM))                           # no --out, no disk to check


def test_frames_and_probe_rows_are_the_runs_instants():
    case, _ = load_case(DAM)                                   # 0.7 s, frames every 0.01 s, probes every 0.002
    est = sanity.estimate_case(case)
    assert est.frames == 71 and est.probe_rows == 351


def test_interval_1e_300_is_refused_by_the_schema_naming_output_interval():
    with pytest.raises(CaseError) as e:
        load_case(DAM, ["output.interval=1e-300"])
    assert "output.interval = 1e-300 s: 7e+299 intervals to case.end_time = 0.7 s" in str(e.value)
    assert "time would stand still" in str(e.value)


def test_an_interval_below_the_fluids_shortest_step_is_refused():
    with pytest.raises(CaseError) as e:
        load_case(DAM, ["output.probe_interval=1e-8"])        # dt_min 1e-7
    assert "output.probe_interval = 1e-08 s: below fluid.time_step.dt_min = 1e-07 s" in str(e.value)
    load_case(PLATE, ["output.probe_interval=1e-8"])           # a solid has no shortest step: a volume question


def test_the_schema_allows_a_billion_intervals():
    load_case(PLATE, ["output.probe_interval=4.5e-10"])        # 1e9 intervals: the schema's edge, the cap's to refuse
    with pytest.raises(CaseError):
        load_case(PLATE, ["output.probe_interval=4.4e-10"])


def test_a_study_point_too_large_is_a_bad_input_row(tmp_path):
    case, raw = load_case(DAM)
    task = PointTask(raw=raw, source=str(DAM), point=Point(0, (("numerics.dx", "1e-5"),)), out=str(tmp_path / "p"))
    start = time.perf_counter()
    row = run_point(task)
    assert row["status"] == BAD_INPUT and "numerics.dx = 1e-05: the run would need" in row["message"]
    assert time.perf_counter() - start < 5 and not (tmp_path / "p").exists()
