"""Bounded memory for long training runs: glibc's heap, not a leak.

A 40k-frame ``drive train`` grew to 19.6 GB RSS: every step allocates and frees batch-sized
numpy and torch buffers (a few hundred KiB), glibc serves them from its heap and, after
fragmentation, never returns the pages. ``MALLOC_MMAP_THRESHOLD_=65536`` kept the same run at
1.3 GB; ``bound_heap`` sets the same threshold from inside the process (``mallopt``), so no
user has to know the variable. Blocks above it are mmap'ed and go back to the OS on free.
"""

from __future__ import annotations

import ctypes
import ctypes.util

M_MMAP_THRESHOLD = -3  # glibc's mallopt parameter numbers (malloc.h)
MMAP_THRESHOLD_BYTES = 65536
_done = False


def bound_heap() -> bool:
    """Set glibc's mmap threshold once per process; False where there is no glibc."""
    global _done
    if _done:
        return True
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # musl, macOS, Windows: no glibc mallopt
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    _done = bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES))
    return _done


def peak_rss_mb() -> float | None:
    """This process's peak resident memory (VmHWM) in MB, where /proc says it."""
    try:
        with open("/proc/self/status", encoding="ascii") as handle:
            for line in handle:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None
