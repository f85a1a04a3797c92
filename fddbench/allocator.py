"""The C allocator's thresholds in a campaign's processes (glibc's ``mallopt``).

A work unit's arrays are a few hundred kB each: a lockstep batch's series of 8 runs x 2000
samples (128 kB), the plant's outputs, a batch's replies. glibc gives every allocation above
its mmap threshold (128 kB at start) pages of its own, and hands the heap's free top back to
the system past its trim threshold, so each such temporary cost a map, its pages' faults
(zero-filled) and an unmap. Raised thresholds keep them in the heap, whose pages are reused
hot. The cost is memory a process keeps after it freed it: at most
:data:`TRIM_THRESHOLD_BYTES` at the heap's top. The measured effect is in docs/benchmarks.md.
"""

from __future__ import annotations

import ctypes
import os
import sys

#: Allocations up to this size come from the heap, not from a mapping of their own [bytes].
MMAP_THRESHOLD_BYTES = 16 << 20
#: Free memory kept at the heap's top before it is given back to the system [bytes].
TRIM_THRESHOLD_BYTES = 64 << 20
#: glibc's ``mallopt`` parameters (malloc.h).
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
#: What a user's environment sets itself (glibc reads them at start): then left as they are.
_ENVIRONMENT = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_")


def tune_allocator() -> bool:
    """Raise this process's allocator thresholds (inherited by the processes it forks).

    Returns
    -------
    bool
        Whether they were set: False off glibc (another system or C library), or when the
        environment sets them.
    """
    if not sys.platform.startswith("linux") or any(name in os.environ for name in _ENVIRONMENT):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # not glibc (musl has no mallopt)
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return bool(
        mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES) and mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES)
    )
