"""How many threads the participants' numba kernels may use: `--threads N` on the command line, else the
environment's SPHFSI_THREADS, else numba's own default (every core).

Chosen before numba is imported where possible (the command line parses its arguments first): numba sizes its
thread pool from NUMBA_NUM_THREADS when it starts its threads, and a pool no larger than asked for leaves no idle
workers beside another process. Launched services inherit the environment set here, so every participant of a
run, in this process or in a service, uses the same count. No numba import in this module for that reason.
"""
import os
import sys

ENV = "SPHFSI_THREADS"


def cores() -> int:
    """The cores this process may run on (its CPU affinity, e.g. under taskset or a batch system's cgroup)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def requested(option: int | None) -> tuple[int | None, str]:
    """(threads, where it came from): the option, else the environment, else (None, "numba's default").
    Raises ValueError naming the source and the allowed range."""
    if option is not None:
        return _checked(option, f"--threads {option}"), "--threads"
    text = os.environ.get(ENV)
    if text is None or not text.strip():
        return None, "numba's default"
    try:
        value = int(text)
    except ValueError:
        raise ValueError(f"{ENV}={text!r}: expected a whole number of threads, 1 to {cores()}") from None
    return _checked(value, f"{ENV}={text}"), ENV


def _checked(value: int, what: str) -> int:
    if not 1 <= value <= cores():
        raise ValueError(f"{what}: threads must be 1 to {cores()} (the cores this process may use)")
    return value


def apply(threads: int | None) -> None:
    """Make `threads` this process's count and its children's (None: leave numba's default). numba started
    already (an embedding program, the tests): its calling thread's count is set too."""
    if threads is None:
        return
    os.environ[ENV] = str(threads)
    numba = sys.modules.get("numba")
    if numba is None:
        os.environ["NUMBA_NUM_THREADS"] = str(threads)
        return
    # numba read its configuration when it was imported, and reads it again before every compilation: a pool
    # started at the old size with NUMBA_NUM_THREADS changed since then makes the next compilation fail ("Cannot
    # set NUMBA_NUM_THREADS ... once the threads have been launched"; only a compilation after cached kernels ran
    # meets it). So the environment changes only while the pool has not started, and the configuration with it.
    from numba.np.ufunc import parallel
    if not getattr(parallel, "_is_initialized", True):
        os.environ["NUMBA_NUM_THREADS"] = str(threads)
        numba.config.reload_config()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
