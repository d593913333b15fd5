"""How many threads a numba kernel family runs on: parallel loops pay only above some particle count.

Each `parallel=True` loop is one OpenMP region; starting one costs microseconds, and after it the worker threads
spin a while before sleeping. For a few hundred particles that costs more than the loop saves, and when two
services share the cores (ZeroMQ transport) the spinning workers of one slow down the other. A solver picks its
thread count once from its size (`threads_for`) and runs its kernels inside `kernel_threads(k)`, which sets
numba's count for the calling thread only and restores it afterwards (so an in-process fluid on the same thread
keeps its own).
"""
from contextlib import contextmanager

import numba


def threads_for(n_items: int, items_per_thread: int) -> int:
    """Threads worth using for a loop over n_items: one per items_per_thread, at least 1, at most the calling
    thread's count (numba's pool, or fewer: --threads, core/thread_count.py)."""
    return max(1, min(numba.get_num_threads(), n_items // max(1, items_per_thread)))


@contextmanager
def kernel_threads(k: int):
    previous = numba.get_num_threads()
    if k == previous:
        yield
        return
    numba.set_num_threads(k)
    try:
        yield
    finally:
        numba.set_num_threads(previous)
