"""How much of this process's cores other processes use while it computes (Linux: /proc/stat).

    watch = CpuShareWatch()
    watch.start(); ...compute...; watch.stop()
    watch.others()      # cores' worth of CPU other processes used over the watched spans, None if unknown

Only the cores this process may run on count (its affinity: a batch system's cgroup or taskset), and only the
spans between start() and stop(): a partner process that computes while this one waits for it (a coupled run's
other service, taking turns) is not a competitor. Busy is user + nice + system + irq + softirq time; steal (a
hypervisor's other guests) is left out, being no process this machine's user can move. Resolution: the kernel's
clock tick (10 ms), so a verdict needs spans adding up to some tenths of a second.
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


class CpuShareWatch:
    """Other processes' CPU on this process's cores over the spans between start() and stop()."""

    def __init__(self, stat_path: str = "/proc/stat"):
        self.stat_path = stat_path
        self.cpus = _affinity()
        self.available = cores_busy_seconds(self.cpus, stat_path) is not None
        self.reset()

    def reset(self) -> None:
        self.wall = 0.0         # [s] watched
        self.other_cpu = 0.0    # [CPU s] used by other processes in those spans
        self._mark = None

    def start(self) -> None:
        if self.available:
            self._mark = (time.monotonic(), time.process_time(), cores_busy_seconds(self.cpus, self.stat_path))

    def stop(self) -> None:
        if self._mark is None:
            return
        wall0, own0, busy0 = self._mark
        self._mark = None
        busy1 = cores_busy_seconds(self.cpus, self.stat_path)
        if busy0 is None or busy1 is None:
            return
        self.wall += time.monotonic() - wall0
        # this process's own threads are in the busy count too; the tick resolution can make the difference
        # slightly negative over a short span
        self.other_cpu += max(0.0, (busy1 - busy0) - (time.process_time() - own0))

    def others(self) -> float | None:
        """Cores' worth of CPU other processes used in the watched spans (None before any was watched)."""
        return self.other_cpu / self.wall if self.wall > 0.0 else None
