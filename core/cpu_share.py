"""How much of this run's cores processes outside the run use (Linux: /proc).

    watch = CpuShareWatch(run_root=None)   # a service passes its coupler's pid
    watch.sample()      # between two samples:
    watch.others()      # cores' worth of CPU used by processes that are no part of the run, None if unknown

The run is this process and, for a service, its coupler (`run_root`) and the coupler's other children (the other
services): a partner service computing while this one waits for it takes turns with it, it does not compete.
Only the cores this process may run on count (its affinity: a batch system's cgroup or taskset). Busy is user +
nice + system + irq + softirq time of /proc/stat; steal (a hypervisor's other guests) is left out, being no
process this machine's user can move. Each sample reads /proc/stat and one small file per process of the run
(some 0.1 ms each on a virtual machine), so a caller samples some times a second, not per call. Resolution: the
kernel's clock tick (10 ms), so samples some tenths of a second apart.
"""
import os
import time

_BUSY_FIELDS = (0, 1, 2, 5, 6)   # user, nice, system, (idle, iowait,) irq, softirq


def _tick() -> float:
    try:
        return float(os.sysconf("SC_CLK_TCK"))
    except (AttributeError, ValueError, OSError):
        return 100.0


def _affinity() -> set[int] | None:
    try:
        return set(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return None


def cores_busy_seconds(cpus: set[int] | None, path: str = "/proc/stat") -> float | None:
    """CPU seconds spent busy so far, summed over `cpus` (None: all), or None where /proc/stat is not there."""
    try:
        with open(path) as f:
            lines = f.readlines()
    except OSError:
        return None
    ticks = 0
    for line in lines:
        if not line.startswith("cpu") or line.startswith("cpu "):
            continue
        name, *fields = line.split()
        try:
            cpu = int(name[3:])
            if cpus is not None and cpu not in cpus:
                continue
            ticks += sum(int(fields[i]) for i in _BUSY_FIELDS)
        except (ValueError, IndexError):
            return None
    return ticks / _tick()


def process_cpu_seconds(pid: int) -> float | None:
    """User + system CPU seconds of process `pid` (all its threads) so far, None if it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            text = f.read()
        fields = text.rsplit(")", 1)[1].split()   # after the command name, which may hold spaces
        return (int(fields[11]) + int(fields[12])) / _tick()   # utime, stime: fields 14 and 15
    except (OSError, IndexError, ValueError):
        return None


def children(pid: int) -> list[int]:
    """The child processes of `pid`'s threads."""
    try:
        tasks = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return []
    found = []
    for task in tasks:
        try:
            with open(f"/proc/{pid}/task/{task}/children") as f:
                found += [int(c) for c in f.read().split()]
        except (OSError, ValueError):
            continue
    return found


_RUN_ROOT: int | None = None


def set_run_root(pid: int | None) -> None:
    """A service's coupler: it and its children (the other services) are part of the run, not competitors.
    Called by the service before its participant computes; watches made after it use it."""
    global _RUN_ROOT
    _RUN_ROOT = pid


class CpuShareWatch:
    """Other processes' CPU on this process's cores between two samples (module docstring). `run_root`:
    default the one set_run_root() set."""

    def __init__(self, run_root: int | None = None, stat_path: str = "/proc/stat"):
        self.stat_path = stat_path
        self.run_root = run_root if run_root is not None else _RUN_ROOT
        self.cpus = _affinity()
        self.available = (cores_busy_seconds(self.cpus, stat_path) is not None
                          and process_cpu_seconds(os.getpid()) is not None)
        self._last = None        # (monotonic time, busy seconds, {pid: cpu seconds}) of the last sample
        self._others = None

    def run_pids(self) -> set[int]:
        pids = {os.getpid()}
        if self.run_root is not None:
            pids.add(self.run_root)
            pids.update(children(self.run_root))
        return pids

    def sample(self) -> None:
        """Take a sample; others() then covers the time since the previous one."""
        if not self.available:
            return
        now = time.monotonic()
        busy = cores_busy_seconds(self.cpus, self.stat_path)
        cpu = {pid: c for pid in self.run_pids() if (c := process_cpu_seconds(pid)) is not None}
        if busy is None:
            return
        if self._last is not None:
            then, busy0, cpu0 = self._last
            # a process of the run first seen now started since the last sample: all its time is new
            run = sum(c - cpu0.get(pid, 0.0) for pid, c in cpu.items())
            wall = now - then
            if wall > 0:
                # the tick resolution can make the difference slightly negative over a short span
                self._others = max(0.0, (busy - busy0) - run) / wall
        self._last = (now, busy, cpu)

    def others(self) -> float | None:
        """Cores' worth of CPU other processes used between the last two samples (None before two)."""
        return self._others
