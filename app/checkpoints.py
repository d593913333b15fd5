"""A run's checkpoints (`output.checkpoint_interval`): what one holds, when the runner writes one, and how a run is
put back to one (`sphfsi resume DIR`, `--restart-failed`).

A checkpoint (its file: sphfsi.core.output.checkpoint) is a map:

    format        "sphfsi-run-checkpoint-1"
    time          the run's simulated time [s]: an output or probe instant at or after a multiple of the interval
    sequence      its number in the run (0 at t = 0)
    case_sha256   of the resolved raw case (another case's checkpoint is not taken)
    run           the run loop: steps so far, the event clock's counters, wall time so far, warnings so far
    coupling      the coupling scheme's state (scheme.get_state(): time, windows, counts, the last window's answers,
                  the acceleration's history, e.g. IQN-ILS columns, Aitken's factor)
    participants  kind -> {"via": "participant" or "fmu", "state": the participant's get_state()} (got through the
                  contract, so over ZeroMQ a service's state travels in its reply)
    output        where the run's files stood: frames, bytes of probes.csv, bytes of each steps_<kind>.csv

A checkpoint is written between two steps of the run loop, at an instant the loop stops at anyway (an output or
probe time), so writing them changes nothing of the run's numbers: the windows and steps are those of a run
without checkpoints.
"""
import hashlib
import json
import math
import time
from pathlib import Path

from sphfsi.core.output import checkpoint as files
from sphfsi.core.output.errors import writes
from sphfsi.core.output.rewind import unreachable
from sphfsi.core.output.signals import uninterrupted

FORMAT = "sphfsi-run-checkpoint-1"


def case_digest(raw: dict) -> str:
    return hashlib.sha256(json.dumps(raw, sort_keys=True, default=str).encode()).hexdigest()


class Checkpoints:
    """Writes the checkpoints of one run (of one session of it: a resumed run goes on with the numbering)."""

    def __init__(self, out_dir, raw: dict, interval: float, participants, scheme, vias: dict,
                 after: dict | None = None):
        self.out_dir = Path(out_dir)
        self.digest = case_digest(raw)
        self.interval = interval
        self.participants = participants
        self.scheme = scheme
        self.vias = vias
        self.sequence = 0 if after is None else int(after["sequence"]) + 1
        self.next_time = 0.0 if after is None else self._after(float(after["time"]))
        self.written = 0
        self.seconds = 0.0
        self.bytes = 0
        self.last = None if after is None else (after["sequence"], float(after["time"]))
        if after is None:   # a new run: checkpoints left by an earlier run in this directory are not its own
            for _, path in files.listed(out_dir):
                path.unlink(missing_ok=True)

    def _after(self, t: float) -> float:
        return (math.floor(t / self.interval * (1.0 + 1e-12) + 1e-9) + 1) * self.interval

    def due(self, t: float) -> bool:
        return t >= self.next_time - 1e-9 * self.interval

    def write(self, t: float, run: dict, output: dict) -> None:
        start = time.perf_counter()
        content = {"format": FORMAT, "time": float(t), "sequence": self.sequence, "case_sha256": self.digest,
                   "run": run, "coupling": self.scheme.get_state(),
                   "participants": {p.kind: {"via": self.vias[p.kind], "state": p.get_state()}
                                    for p in self.participants},
                   "output": output}
        self._commit(t, content, start)

    @uninterrupted   # a Ctrl-C or SIGTERM waits for the file and the count of it (run.json's "last" is on disk)
    @writes(lambda self: files.folder(self.out_dir))
    def _commit(self, t: float, content: dict, start: float) -> None:
        _, size = files.write(self.out_dir, self.sequence, content)
        self.seconds += time.perf_counter() - start
        self.written += 1
        self.bytes = size
        self.last = (self.sequence, float(t))
        self.sequence += 1
        self.next_time = self._after(t)

    def summary(self) -> dict:
        """For run.json: the interval, how many this session wrote, their cost, the last one."""
        s = {"interval": self.interval, "written": self.written, "seconds": self.seconds,
             "seconds_each": self.seconds / self.written if self.written else 0.0, "bytes_last": self.bytes}
        if self.last is not None:
            s["last"] = {"sequence": self.last[0], "time": self.last[1]}
        return s


def restore(content: dict, participants, scheme) -> dict:
    """Put the participants and the coupler back to a checkpoint; returns kind -> the participant's time then."""
    times = {p.kind: p.set_state(content["participants"][p.kind]["state"]) for p in participants}
    scheme.set_state(content["coupling"])
    return times


def for_resume(out_dir, raw: dict, vias: dict) -> tuple[dict | None, Path | None, list[tuple[Path, str]]]:
    """The newest checkpoint of a run directory that this run can go on from: (content, path, skipped), skipped
    the newer ones with the reason each was passed over (checksum, another case, files shorter than it saw)."""
    out = Path(out_dir)
    digest = case_digest(raw)

    def usable(content):
        if content.get("format") != FORMAT:
            return f"not a run checkpoint ({content.get('format')!r})"
        if content.get("case_sha256") != digest:
            return "of another case than the run's"
        ps = content.get("participants", {})
        if set(ps) != set(vias):
            return f"of the participants {', '.join(sorted(ps))}, the run has {', '.join(sorted(vias))}"
        for kind, via in vias.items():
            if ps[kind].get("via") != via:
                return (f"its {kind} is {'the FMU' if ps[kind].get('via') == 'fmu' else 'the participant'}, this "
                        f"run's {'the FMU' if via == 'fmu' else 'the participant'} (choose --solid as the run had)")
        return unreachable(out, content.get("output", {}))   # files removed or cut short since it was written

    return files.latest(out, usable)
