"""`sphfsi resume DIR`: a stopped, failed or killed run goes on from its last good checkpoint (app/checkpoints.py),
with the case, the transport and the solid it had, its files cut back to the checkpoint; from there it computes
what the uninterrupted run would have, to the last bit."""
import sys
from pathlib import Path

from sphfsi.core.case import CaseError, validate_case
from sphfsi.core.output import read_run_info
from sphfsi.core.output.rewind import RewindError

from .checkpoints import for_resume
from .participants import SOLIDS, TRANSPORTS
from .runner import run_case, vias


def resume_run(out: Path, quiet: bool = False, transport: str | None = None, endpoints: dict | None = None,
               solid: str | None = None, restart_failed: int = 0, curve: str | None = None):
    """Resume the run in `out`; returns (case, out, summary) as run_case. Bad input (not a run directory, a run
    that completed, no usable checkpoint, another solid than the run's) is a CaseError, before anything runs."""
    if not (out / "run.json").is_file():
        raise CaseError(f"{out}: not a run directory (no run.json)")
    try:
        info = read_run_info(out)
    except ValueError as e:
        raise CaseError(f"{out / 'run.json'}: unreadable ({e})") from None
    if info.get("status") == "completed":
        raise CaseError(f"{out}: the run completed; there is nothing to resume")
    raw, source = info.get("case"), info.get("source") or str(out / "run.json")
    if not isinstance(raw, dict):
        raise CaseError(f"{out / 'run.json'}: holds no case")
    case = validate_case(raw, source)
    ran_with = info.get("solid") if info.get("solid") in SOLIDS else "service"
    if solid is not None and solid != ran_with:
        raise CaseError(f"{out}: the run's solid was {'the FMU' if ran_with == 'fmu' else 'the participant'} "
                        f"(--solid {ran_with}); a checkpoint holds that one's state, so it resumes with it")
    transport = transport or (info.get("transport") if info.get("transport") in TRANSPORTS else "zmq")
    content, path, skipped = for_resume(out, raw, vias(case, ran_with))
    if content is None:
        why = "; ".join(f"{p.name}: {reason}" for p, reason in skipped) or "none was written"
        raise CaseError(f"{out}: no usable checkpoint to resume from ({why})")
    for p, reason in skipped:
        print(f"warning: checkpoint {p} is unusable ({reason}); resuming from the one before it, {path.name}",
              file=sys.stderr, flush=True)
    if not quiet:
        print(f"resuming '{case.case.name}' in {out} from checkpoint {path.name} at t = {content['time']:g} s",
              file=sys.stderr, flush=True)
    try:
        summary = run_case(case, raw, source, out, quiet=quiet, transport=transport, endpoints=endpoints,
                           solid=ran_with, resume=content, restart_failed=restart_failed, curve=curve)
    except RewindError as e:   # what unreachable() cannot see without changing the files (frames inside result.h5)
        raise CaseError(f"{out}: cannot resume from checkpoint {path.name}: {e} (changed since the run stopped); "
                        f"run the case again (--overwrite)") from None
    return case, out, summary
