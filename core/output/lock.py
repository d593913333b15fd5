"""One run per output directory: an exclusive lock held for the life of the run, and what tells a live run from a
stale one.

    with RunLock.acquire(out_dir, overwrite=False, resume=False) as lock:
        ...   # the run; lock.holder() is what the lock file says (pid, host, started)

`DIR/.sphfsi.lock` is created and locked with flock (advisory, released by the kernel when the process dies,
however it dies); it holds JSON {pid, host, started}, and a thread of the holder touches its modification
time every HEARTBEAT seconds, so that a reader on another host (a shared file system, where flock may not
reach) can still tell a live holder from a dead one by its age.

Refused with DirectoryInUse (a CaseError: one line, exit 2) and before anything in the directory is touched:
- a directory whose lock another process holds (a second run into a directory in use);
- a directory that holds a run (run.json) or other files, unless `overwrite` (replace it: a run's directory is
  emptied once the lock is taken; other files are left beside the new run's) or `resume` (go on with it).
"""
import json
import os
import socket
import threading
import time
from datetime import datetime, timezone
from pathlib import Path

try:
    import fcntl
except ImportError:   # no advisory locks (Windows): the pid in the lock file is all there is
    fcntl = None

from sphfsi.core.case import CaseError

from .layout import RUN_JSON

LOCK_FILE = ".sphfsi.lock"
HEARTBEAT = 2.0    # [s] between touches of the lock file by its holder


class DirectoryInUse(CaseError):
    """The output directory cannot take this run (in use, or holds a run and neither overwrite nor resume)."""


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def read_holder(out_dir: Path) -> dict | None:
    """What the lock file says, with `heartbeat_age` [s] (its modification time); None without one."""
    path = Path(out_dir) / LOCK_FILE
    try:
        text = path.read_text(encoding="utf-8")
        age = time.time() - path.stat().st_mtime
    except OSError:
        return None
    try:
        holder = json.loads(text)
    except ValueError:
        holder = {}
    return {**(holder if isinstance(holder, dict) else {}), "heartbeat_age": max(age, 0.0)}


def lock_is_held(out_dir: Path) -> bool | None:
    """True if a live process holds the directory's lock, False if nobody does, None if this cannot be told
    here (no flock)."""
    path = Path(out_dir) / LOCK_FILE
    if fcntl is None:
        return None
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        return False
    except BlockingIOError:
        return True
    finally:
        os.close(fd)


def _describe(holder: dict | None) -> str:
    if not holder:
        return "another process"
    return f"the run of pid {holder.get('pid', '?')} on {holder.get('host', '?')} (started {holder.get('started', '?')})"


class RunLock:
    def __init__(self, out_dir: Path, fd: int, created: list[Path]):
        self.out_dir = out_dir
        self.created = created   # directories made for this run, removed again if it wrote nothing
        self.path = out_dir / LOCK_FILE
        self._fd = fd
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, name="run lock heartbeat", daemon=True)
        self._thread.start()

    @classmethod
    def acquire(cls, out_dir, *, overwrite: bool = False, resume: bool = False) -> "RunLock":
        out_dir = Path(out_dir)
        existed = out_dir.is_dir()
        contents = [p.name for p in out_dir.iterdir()] if existed else []
        if existed and LOCK_FILE in contents and lock_is_held(out_dir):
            raise DirectoryInUse(f"--out {out_dir}: in use by {_describe(read_holder(out_dir))}; choose another "
                                 f"--out or wait for it to end")
        others = [name for name in contents if name != LOCK_FILE]
        if others and not (overwrite or resume):
            what = ("holds a run" + _status_of(out_dir)) if RUN_JSON in others else \
                f"is not empty ({len(others)} entries, e.g. {sorted(others)[0]})"
            raise DirectoryInUse(f"--out {out_dir}: {what}; use --overwrite to replace it, sphfsi resume to go "
                                 f"on with it, or another --out")
        created = [p for p in (out_dir, *out_dir.parents) if not p.exists()]
        out_dir.mkdir(parents=True, exist_ok=True)
        fd = os.open(out_dir / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            if fcntl is not None:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:   # taken between the check and here
                    raise DirectoryInUse(f"--out {out_dir}: in use by {_describe(read_holder(out_dir))}") from None
            record = json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "started": _now()}).encode()
            os.ftruncate(fd, 0)
            os.pwrite(fd, record, 0)
        except BaseException:
            os.close(fd)
            raise
        if overwrite and not resume and RUN_JSON in others:
            _clear_run(out_dir)
        return cls(out_dir, fd, created)

    def _beat(self) -> None:
        while not self._stop.wait(HEARTBEAT):
            try:
                os.utime(self.path)
            except OSError:
                pass

    def release(self) -> None:
        """Give the directory back; the lock file goes (a finished run's directory holds its results only)."""
        if self._fd is None:
            return
        self._stop.set()
        self._thread.join(1.0)
        try:
            self.path.unlink()
        except OSError:
            pass
        os.close(self._fd)   # releases the flock
        self._fd = None
        for directory in self.created:   # a run refused before it wrote anything leaves nothing behind
            try:
                directory.rmdir()
            except OSError:
                break

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()
        return False


def _clear_run(out_dir: Path) -> None:
    """Remove what an earlier run left in its directory (everything but the lock: a run directory holds only
    what its run wrote), so that nothing of it (a checkpoint, a steps file, a plot) mixes with the new run's."""
    import shutil
    for entry in out_dir.iterdir():
        if entry.name == LOCK_FILE:
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        else:
            entry.unlink()


def _status_of(out_dir: Path) -> str:
    try:
        info = json.loads((out_dir / RUN_JSON).read_text(encoding="utf-8"))
        return f" ({info.get('status', '?')}, started {info.get('started', '?')})"
    except (OSError, ValueError, AttributeError):
        return ""
