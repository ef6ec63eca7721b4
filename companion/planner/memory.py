"""Keep freed numpy temporaries in the process heap instead of returning them to the OS.

A planner step allocates and frees many MB of short-lived arrays (MPPI K=1000: a dozen arrays
of 1-4 MB). With glibc's default malloc settings, blocks that large are mmap'ed and unmapped,
or trimmed off the heap, every step, so every step page-faults its working memory afresh:
measured ~4500 minor faults and ~10 ms of kernel time per MPPI K=1000 step on the 2-core VM,
as much as the arithmetic itself. Raising glibc's mmap and trim thresholds (``mallopt``) keeps
freed blocks for reuse. The cost is that up to ``TRIM_THRESHOLD_BYTES`` of freed memory stays
with the process. Process-wide and idempotent; where libc has no ``mallopt`` (musl, macOS,
Windows) it does nothing.
"""

from __future__ import annotations

import ctypes
import functools
import logging

logger = logging.getLogger(__name__)

M_TRIM_THRESHOLD = -1  # glibc malloc.h
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024  # glibc's largest allowed value on 64-bit
TRIM_THRESHOLD_BYTES = 64 * 1024 * 1024


@functools.cache
def keep_freed_memory() -> bool:
    """Ask glibc to serve blocks up to 32 MiB from the heap and keep 64 MiB of free heap.

    Returns True if both settings were accepted, False where they are not supported.
    """
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError, TypeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    accepted = bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and bool(
        mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES)
    )
    if not accepted:
        logger.warning("mallopt rejected the planner's heap settings; steps may page-fault")
    return accepted
