"""Run a case: assemble the participants the scene declares, drive them to the end time, write the output."""
from pathlib import Path

from sphcore.case import CaseError
from sphcore.case.schema import Case
from sphcore.output import RunWriter

from .call_costs import TimedParticipant
from .fmu_participant import FmuError
from .participant import Participant, ParticipantFailure
from .progress import Progress


class RunFailed(RuntimeError):
    """The run stopped before its end time; the message says why and where the output is."""


def build_participants(case: Case, source: str, kinds=None) -> list[Participant]:
    """Only what the scene declares is constructed (a solid-only scene starts no fluid); `kinds`: only these."""
    participants = []
    if case.solid is not None and (kinds is None or "solid" in kinds):
        from solid_service.participant import SolidParticipant
        participants.append(SolidParticipant(case, source))
    if case.fluid is not None and (kinds is None or "fluid" in kinds):
        from fluid_service.participant import FluidParticipant
        participants.append(FluidParticipant(case, source))
    return participants


class StepLog:
    """steps_<kind>.csv: one line per participant step (the fluid's PPE iterations and residual, dt, ...),
    written as the run goes. Columns come from the first record."""

    def __init__(self, path: Path):
        self.path = path
        self.columns = None
        self.file = None

    def write(self, records: list[dict]) -> None:
        for r in records:
            if self.file is None:
                self.columns = list(r)
                self.file = open(self.path, "w", buffering=1)
                self.file.write(",".join(self.columns) + "\n")
            self.file.write(",".join(repr(r.get(c, "")) for c in self.columns) + "\n")

    def close(self):
        if self.file is not None:
            self.file.close()


class EventClock:
    """Output and probe instants as integer multiples of their intervals, so that no drift accumulates."""

    def __init__(self, end_time: float, *intervals: float):
        self.end = end_time
        self.intervals = intervals
        self.counts = [1] * len(intervals)

    def next_time(self) -> float:
        return min([self.end] + [k * dt for k, dt in zip(self.counts, self.intervals)])

    def due(self, t: float) -> list[bool]:
        """Which events fall on t (advancing their counters)."""
        hits = []
        for i, dt in enumerate(self.intervals):
            hit = abs(self.counts[i] * dt - t) <= 1e-9 * dt
            if hit:
                self.counts[i] += 1
            hits.append(hit)
        return hits


TRANSPORTS = ("zmq", "inprocess")
SOLIDS = ("service", "fmu")  # the solid participant as --transport says, or the solid FMU driven through fmpy
FMU_FILE = "solid.fmu"       # the FMU of a --solid fmu run, built into its output directory
CONNECT_TIMEOUT = 10.0  # [s] for a named service to answer the handshake


def scene_kinds(case: Case) -> list[str]:
    """The participants a scene needs, in the coupler's order (a solid-only scene starts no fluid service)."""
    return [k for k in ("solid", "fluid") if getattr(case, k) is not None]


def run_case(case: Case, raw: dict, source: str, out_dir, quiet: bool = False, transport: str = "inprocess",
             endpoints: dict | None = None, solid: str | None = None) -> dict:
    """Run a case into out_dir. transport "inprocess" calls the participants directly; "zmq" talks to one service
    per participant over ZeroMQ: services already running at `endpoints` (kind -> endpoint, e.g. on other
    hosts; from the command line or the case's [services]) are connected to, the others are launched as child
    processes on free loopback ports (coupler.services). Every service is shut down at the end, on an error and
    on Ctrl-C. solid "fmu": the solid is the case's solid FMU (built into out_dir/solid.fmu) driven through fmpy
    in this process (coupler.fmu_participant), whatever the transport of the others; None: as the case's
    [services] solid says ("fmu"), else "service"."""
    if solid is None:
        solid = "fmu" if case.services is not None and case.services.solid_is_fmu else "service"
    if transport not in TRANSPORTS:
        raise ValueError(f"unknown transport {transport!r}; choose one of {', '.join(TRANSPORTS)}")
    if solid not in SOLIDS:
        raise ValueError(f"unknown solid {solid!r}; choose one of {', '.join(SOLIDS)}")
    endpoints = dict(endpoints or {})
    if case.services is not None:
        endpoints = {**case.services.endpoints(), **endpoints}
    kinds = scene_kinds(case)
    unused = sorted(set(endpoints) - set(kinds))
    if unused:
        raise CaseError(f"{source}: an endpoint is given for {', '.join(unused)}, which the scene does not have "
                        f"(participants: {', '.join(kinds)})")
    if solid == "fmu":
        if case.solid is None:
            raise CaseError(f"{source}: the solid as an FMU (--solid fmu or [services] solid = \"fmu\"): the case "
                            "has no [solid] section (no solid to run as an FMU)")
        if "solid" in endpoints:
            raise CaseError(f"{source}: --solid fmu and a solid service endpoint ({endpoints['solid']}) exclude "
                            "each other: choose one")
    if transport == "inprocess" and endpoints:
        raise CaseError(f"{source}: service endpoints ({', '.join(endpoints)}) need --transport zmq")
    out_dir = Path(out_dir)
    from .remote import RemoteError
    local, connected = {}, {}
    try:
        if solid == "fmu":
            local["solid"] = _solid_fmu(case, raw, source, out_dir)
        rest = [k for k in kinds if k not in local]
        if transport == "inprocess":
            by_kind = {**local, **{p.kind: p for p in build_participants(case, source, rest)}}
            return _run(case, raw, source, out_dir, quiet, [by_kind[k] for k in kinds], transport, solid)
        from .remote import RemoteParticipant
        from .services import remote_participants
        for kind, endpoint in endpoints.items():
            try:
                connected[kind] = RemoteParticipant(endpoint, kind, raw, source, timeout=CONNECT_TIMEOUT)
            except RemoteError as e:
                raise CaseError(f"{source}: {kind} service at {endpoint}: {e}") from None
            connected[kind].timeout = None      # a long solve on the other side is not a failure
        with remote_participants([k for k in rest if k not in connected], raw, source) as launched:
            by_kind = {**local, **connected, **{p.kind: p for p in launched}}
            return _run(case, raw, source, out_dir, quiet, [by_kind[k] for k in kinds], transport, solid)
    except RemoteError as e:
        raise RunFailed(f"service error: {e}") from None
    except FmuError as e:
        raise RunFailed(str(e)) from None
    finally:
        for p in connected.values():
            try:
                p.shutdown()
            finally:
                p.close()
        for p in local.values():
            p.close()


def _solid_fmu(case, raw, source, out_dir):
    """The case's solid as an FMU (built into out_dir), wrapped as a participant."""
    from fmu.build import build_case_fmu
    from .fmu_participant import FmuParticipant
    return FmuParticipant(build_case_fmu(case, raw, source, out_dir / FMU_FILE))


def _run(case, raw, source, out_dir, quiet, participants, transport, solid="service") -> dict:
    # every participant's calls are timed, remote ones by their channel, local ones here (run.json transport_costs)
    participants = [p if hasattr(p, "transport_stats") else TimedParticipant(p) for p in participants]
    infos = [p.initialise() for p in participants]
    from .coupling import make_scheme
    scheme = make_scheme(case, participants)
    columns = [c for p in participants for c in p.probe_columns()] + scheme.probe_columns()
    end = case.case.end_time
    progress = Progress(end, case.output.progress_interval, quiet)
    meta = {"source": source, "participants": infos, "coupling": scheme.name, "transport": transport,
            "solid": solid}
    with RunWriter(out_dir, raw, columns, meta) as writer:
        def frame(t):
            sets = {}
            for p in participants:
                sets.update(p.output_fields())
            writer.write_frame(t, sets)

        def probes(t):
            if columns:
                writer.write_probes(t, [v for p in participants for v in p.probe_values()] + scheme.probe_values())

        logs = {p.kind: StepLog(out_dir / f"steps_{p.kind}.csv") for p in participants if hasattr(p, "step_records")}

        if case.coupled:
            logs["coupling"] = StepLog(out_dir / "steps_coupling.csv")

        def log_steps():
            for p in participants:
                if p.kind in logs:
                    logs[p.kind].write(p.step_records())
            if "coupling" in logs:
                logs["coupling"].write(scheme.records())

        t = 0.0
        frame(t)
        probes(t)
        clock = EventClock(end, case.output.interval, case.probe_interval)
        steps = 0
        try:
            while t < end * (1.0 - 1e-12):
                t_next = clock.next_time()
                steps += scheme.advance(t_next)
                log_steps()
                t = t_next
                frame_due, probe_due = clock.due(t)
                if probe_due or t >= end * (1.0 - 1e-12):
                    probes(t)
                if frame_due or t >= end * (1.0 - 1e-12):
                    frame(t)
                progress.update(t, steps, extra="  ".join(p.status() for p in participants if hasattr(p, "status")))
        except ParticipantFailure as e:
            log_steps()
            frame(max(t, e.time))  # the state that failed, for diagnosis in ParaView
            writer.update(steps=steps, wall_time=progress.wall_time,
                          diagnostics=[p.diagnostics() for p in participants])
            writer.close("failed", str(e))
            raise RunFailed(f"{e}; output up to the failure kept in {out_dir}") from None
        finally:
            for log in logs.values():
                log.close()
        progress.update(t, steps, force=True)
        summary = {"steps": steps, "wall_time": progress.wall_time,
                   "diagnostics": [p.diagnostics() for p in participants]}
        summary["transport_costs"] = {p.kind: p.transport_stats() for p in participants}
        writer.update(**summary)
    return summary

