"""Keep the memory a step frees for the next step (glibc's malloc on Linux; elsewhere nothing changes).

A fluid step allocates the same large arrays every step: neighbour lists, the pairs' kernel gradients, the PPE
matrix, each tens of MB at 160 000 particles. glibc serves a block above its mmap threshold (at most 32 MB by its
own adjustment) with a fresh mmap and unmaps it when freed, so every step touches those pages anew, and the
kernel zeroes each one on its first touch: at 160 000 particles that was more than half of the pairs' gradient
passes and of the neighbour search (docs/benchmarks.md, the fluid step). At a few thousand particles the blocks
are below the threshold already and nothing changes.

The price: memory freed by the solver stays with the process (its resident size stays at its peak, which the
next step reaches again anyway). `keep_freed_memory()` is called by the fluid's scene builder, that is by the
processes that run a fluid solver; a process embedding only the solid (the FMU in a host tool) is left alone.
"""
import ctypes
import ctypes.util
import sys

M_TRIM_THRESHOLD = -1   # mallopt parameters (malloc.h)
M_MMAP_THRESHOLD = -3
KEEP_BELOW = 1 << 30    # blocks up to 1 GiB come from the heap and go back to it

_done = None


def keep_freed_memory() -> bool:
    """Raise glibc's mmap and trim thresholds for this process, once; True if they were set."""
    global _done
    if _done is not None:
        return _done
    _done = False
    if not sys.platform.startswith("linux"):
        return _done
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):   # not glibc (musl has no tunable thresholds)
        return _done
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    _done = bool(mallopt(M_MMAP_THRESHOLD, KEEP_BELOW)) and bool(mallopt(M_TRIM_THRESHOLD, KEEP_BELOW))
    return _done
