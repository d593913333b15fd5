"""`sphfsi status DIR`: what a run directory holds, and for a run that says "running" whether it is live or
stale (its coupler killed with SIGKILL, its host gone), from run.json's coupler pid, host and heartbeat and from
the directory's lock (core/output/lock.py)."""
import json
import os
import platform
from datetime import datetime
from pathlib import Path

from sphfsi.core import exit_codes
from sphfsi.core.case import CaseError
from sphfsi.core.output.layout import RUN_JSON
from sphfsi.core.output.lock import HEARTBEAT, lock_is_held, read_holder
from sphfsi.core.protocol.service import process_alive

STALE_AFTER = 10 * HEARTBEAT   # [s] a lock file not touched for this long belongs to no live run
EXIT_STALE = exit_codes.STALE   # a run that says running but is not


def _age(stamp: str | None) -> str:
    try:
        seconds = (datetime.now().astimezone() - datetime.fromisoformat(stamp)).total_seconds()
        return f"{seconds:.0f} s ago"
    except (TypeError, ValueError):
        return "at an unknown time"


def run_status(out_dir: Path) -> tuple[str, int]:
    """(one line, exit status): 0 for a live or finished run, EXIT_STALE for a stale "running"."""
    path = out_dir / RUN_JSON
    if not path.is_file():
        raise CaseError(f"{out_dir}: no {RUN_JSON}: not a run directory")
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
        status = info["status"]
    except (OSError, ValueError, KeyError, TypeError):
        raise CaseError(f"{path}: unreadable (not the run.json of a run)") from None
    name = (info.get("case") or {}).get("case", {}).get("name", "?") if isinstance(info.get("case"), dict) else "?"
    if status != "running":
        message = f": {info['message']}" if info.get("message") else ""
        return f"{out_dir}: {status} (case '{name}', finished {info.get('finished', '?')}){message}", 0
    coupler = info.get("coupler") or {}
    pid, host = coupler.get("pid"), coupler.get("host")
    where = f"pid {pid} on {host}, last heartbeat {_age(info.get('heartbeat'))}"
    held = lock_is_held(out_dir)
    holder = read_holder(out_dir)
    if host == platform.node() and isinstance(pid, int):
        live = held if held is not None else process_alive(pid)
    elif holder is not None:   # another host: the lock file's own heartbeat
        live = holder["heartbeat_age"] < STALE_AFTER
        where += f", lock touched {holder['heartbeat_age']:.0f} s ago"
    else:
        live = False
    if live:
        return f"{out_dir}: running, live (case '{name}', {where})", 0
    return (f"{out_dir}: stale: run.json says running but its coupler is gone (case '{name}', {where}); "
            f"`sphfsi resume {out_dir}` goes on from its last checkpoint"), EXIT_STALE
