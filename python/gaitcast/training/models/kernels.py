"""The C++ training kernels (gaitcast._core.train) and the allocator setting they need.

Why the allocator: a batch-512 training step allocates ~0.6 GB of fresh tensors (several of 20-63 MB).
glibc serves blocks that large with mmap and unmaps them on free, so every step page-faults the same
amount of memory in again: ~0.85 M minor faults and ~0.3 s of kernel time over a 6-step bench run.
Keeping freed memory in the heap lets the next step reuse the same pages.
"""
from __future__ import annotations

import ctypes

from gaitcast._core import train as K  # noqa: F401  (re-exported for layers.py)

_M_TRIM_THRESHOLD, _M_MMAP_MAX = -1, -4  # glibc mallopt parameters (malloc.h)
_kept = False


def keep_freed_memory() -> None:
    """Process-wide, once: glibc keeps freed memory for reuse (no mmap for large blocks, no trimming
    of the heap top). Called on the first training-mode use of the fast layers; the process then
    holds its peak training memory until it exits. No-op where libc has no mallopt."""
    global _kept
    if _kept:
        return
    _kept = True
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    mallopt(_M_MMAP_MAX, 0)
    mallopt(_M_TRIM_THRESHOLD, 2 ** 31 - 1)
