"""Keep large message buffers on the heap: glibc ``mallopt`` for processes that move images.

glibc serves allocations above its mmap threshold (128 KiB at start, raised dynamically) with fresh
``mmap`` pages and returns them with ``munmap`` on free; the heap top above the trim threshold goes back
to the kernel too. A 640×480 mono8 image (300 KiB) taken by rclpy, copied into a ``bytes`` or published
then lands on new pages every frame, and touching them costs about 75 page faults: 0.8–0.9 ms per
image on this project's machines (measured in ``docs/latency.md``). Fixing both thresholds high keeps such
buffers in the heap, reused from frame to frame, at the price of resident memory the process already
needed at its peak.
"""

from __future__ import annotations

import ctypes
import ctypes.util

__all__ = ['MMAP_THRESHOLD_BYTES', 'TRIM_THRESHOLD_BYTES', 'keep_large_buffers']

#: glibc's mallopt parameter numbers (malloc.h).
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3

#: Allocations up to this size come from the heap (32 MiB: glibc's largest dynamic threshold on 64 bit).
MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024
#: Free heap top kept before it is returned to the kernel, bytes.
TRIM_THRESHOLD_BYTES = 256 * 1024 * 1024


def keep_large_buffers(mmap_threshold: int = MMAP_THRESHOLD_BYTES,
                       trim_threshold: int = TRIM_THRESHOLD_BYTES) -> bool:
    """Set glibc's mmap and trim thresholds (bytes); False where the C library is not glibc.

    The same as starting the process with ``MALLOC_MMAP_THRESHOLD_`` and ``MALLOC_TRIM_THRESHOLD_`` set;
    a value given in those variables wins (it is left alone).
    """
    import os

    name = ctypes.util.find_library('c')
    try:
        libc = ctypes.CDLL(name or 'libc.so.6')
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    ok = True
    if 'MALLOC_MMAP_THRESHOLD_' not in os.environ:
        ok = mallopt(_M_MMAP_THRESHOLD, int(mmap_threshold)) == 1 and ok
    if 'MALLOC_TRIM_THRESHOLD_' not in os.environ:
        ok = mallopt(_M_TRIM_THRESHOLD, int(trim_threshold)) == 1 and ok
    return ok
