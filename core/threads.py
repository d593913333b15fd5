"""How many threads a numba kernel runs on: parallel loops pay only above some particle count, and only while
the cores are this run's.

Each `parallel=True` loop is one parallel region; starting one costs microseconds, and after it the worker
threads spin a while before sleeping. For a few hundred particles that costs more than the loop saves, and when
two services share the cores (ZeroMQ transport) the spinning workers of one slow down the other. A solver picks
its thread count once from its size (`threads_for`) and runs its kernels inside `kernel_threads(k)`, which sets
numba's count for the calling thread only and restores it afterwards (so an in-process fluid on the same thread
keeps its own).

Beside other processes that compute (a second run, a study, a build), two threads on two cores lose against one:
a parallel region waits for its slowest thread, and a thread whose core is taken waits for a time slice
(benchmarks/results/threads.md: up to 1.3 times one thread's time). So unless the user fixed the count
(--threads, SPHFSI_THREADS or NUMBA_NUM_THREADS), every participant computes inside `thread_governor()
.computing()`, which watches how much of this process's cores processes outside the run use (core/cpu_share.py:
the run is this process and, for a service, its coupler and the other services) and, at the end of a
computation DECIDE_AFTER seconds or more after its last look, takes as many threads as cores are left free
(rounded, at least one, at most numba's pool). The results do not depend on the count (every parallel loop
writes per particle; tested bitwise), so a run whose count changes on the way computes the same numbers.
"""
import math
import os
import threading
import time
from contextlib import contextmanager

import numba

from . import thread_count
from .cpu_share import CpuShareWatch

DECIDE_AFTER = 0.5   # [s] between two looks: some tens of clock ticks, and a look's cost (0.5 ms) is 0.1 %


def _now() -> float:
    return time.monotonic()


def threads_for(n_items: int, items_per_thread: int) -> int:
    """Threads worth using for a loop over n_items: one per items_per_thread, at least 1, at most the calling
    thread's count (numba's pool, or fewer: --threads, core/thread_count.py)."""
    return max(1, min(numba.get_num_threads(), n_items // max(1, items_per_thread)))


@contextmanager
def kernel_threads(k: int):
    """Run the block's kernels on k threads, or fewer if the calling thread's count is lower (the governor
    may have lowered it beside competing processes)."""
    previous = numba.get_num_threads()
    k = min(k, previous)
    if k == previous:
        yield
        return
    numba.set_num_threads(k)
    try:
        yield
    finally:
        numba.set_num_threads(previous)


def user_fixed_count() -> bool:
    """True when the user chose the thread count (the command line's --threads sets SPHFSI_THREADS)."""
    return any(os.environ.get(name, "").strip() for name in (thread_count.ENV, "NUMBA_NUM_THREADS"))


class ThreadGovernor:
    """The calling thread's numba count while participants compute (module docstring). `adaptive` False: the
    count is left as it is, only the time per count is kept."""

    def __init__(self, ceiling: int, adaptive: bool, watch: CpuShareWatch | None = None, cores: int | None = None):
        self.ceiling = max(1, int(ceiling))
        self.watch = watch if watch is not None else CpuShareWatch()
        self.adaptive = bool(adaptive) and self.ceiling > 1 and self.watch.available
        self.cores = cores if cores is not None else thread_count.cores()
        self.current = self.ceiling
        self.changes = 0
        self.seconds: dict[int, float] = {}   # threads -> seconds computed on them
        self._depth = 0
        self._sampled = None                  # monotonic time of the watch's last sample

    @contextmanager
    def computing(self):
        if self._depth:            # a participant's computation inside another's: counted once, outside
            yield
            return
        self._depth += 1
        threads = self.current if self.adaptive else numba.get_num_threads()
        if self.adaptive:
            if numba.get_num_threads() != threads:
                numba.set_num_threads(threads)
            if self._sampled is None:
                self.watch.sample()
                self._sampled = _now()
        start = _now()
        try:
            yield
        finally:
            self._depth -= 1
            now = _now()
            self.seconds[threads] = self.seconds.get(threads, 0.0) + now - start
            if self.adaptive and now - self._sampled >= DECIDE_AFTER:
                self.watch.sample()
                self._sampled = now
                self._decide()

    def _decide(self) -> None:
        others = self.watch.others()
        if others is None:
            return
        free = self.cores - others
        want = max(1, min(self.ceiling, int(math.floor(free + 0.5))))
        if want != self.current:
            self.current = want
            self.changes += 1

    def summary(self) -> dict:
        """What the participants of this process computed on: policy, threads -> seconds, changes."""
        return {"policy": "adaptive" if self.adaptive else "fixed", "ceiling": self.ceiling,
                "seconds": {str(k): round(v, 3) for k, v in sorted(self.seconds.items())}, "changes": self.changes}


_GOVERNORS: dict[int, ThreadGovernor] = {}
_LOCK = threading.Lock()


def thread_governor() -> ThreadGovernor:
    """The governor of the calling thread (numba's count is per thread), made at its first use from numba's
    count then and whether the user fixed it."""
    key = threading.get_ident()
    with _LOCK:
        governor = _GOVERNORS.get(key)
        if governor is None:
            governor = _GOVERNORS[key] = ThreadGovernor(numba.get_num_threads(), not user_fixed_count())
        return governor
