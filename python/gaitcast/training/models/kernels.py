"""The C++ training kernels (gaitcast.training._kernels, built from cpp/train_kernels/), the path they
run on, and the allocator setting they need.

Paths: the kernels for the Table I shapes are compiled for AVX-512, AVX2+FMA and a portable baseline
(SSE2 on x86-64, NEON on aarch64); the CPU's best runs unless GAITCAST_TRAIN_KERNELS=avx512|avx2|
portable|auto forces one. Forcing a path this CPU cannot run raises on the first kernel call, naming
the missing CPU features and the paths it can run. `use_path` overrides the path within a block
(the tests run every path the machine can run).

Why the allocator: a batch-512 training step allocates ~0.6 GB of fresh tensors (several of 20-63 MB).
glibc serves blocks that large with mmap and unmaps them on free, so every step page-faults the same
amount of memory in again: ~0.85 M minor faults and ~0.3 s of kernel time over a 6-step bench run.
Keeping freed memory in the heap lets the next step reuse the same pages.
"""
from __future__ import annotations

import contextlib
import ctypes
import time

from gaitcast.training import _kernels as K  # noqa: F401  (re-exported for layers.py)

_M_TRIM_THRESHOLD, _M_MMAP_MAX = -1, -4  # glibc mallopt parameters (malloc.h)
_kept = False
_forced: str | None = None  # use_path's override; None = the process's path


def active_path() -> str:
    """The path the kernels run on now: use_path's override, else GAITCAST_TRAIN_KERNELS, else the
    CPU's best. Raises RuntimeError when the forced path cannot run on this CPU."""
    return _forced if _forced is not None else K.active_path()


def supported_paths() -> list[str]:
    """The vectorised paths this CPU can run, fastest first ('portable' always last)."""
    return list(K.supported_paths())


def cpu_model() -> str:
    return K.cpu_model()


def path_arg() -> str | None:
    """What layers.py passes as the kernels' `path` (None = the process's path)."""
    return _forced


@contextlib.contextmanager
def use_path(name: str):
    """Run the fast layers on kernel path `name` (avx512, avx2, portable, or generic: the reference
    loops) inside the block. A path this CPU cannot run raises ValueError here, before any kernel."""
    global _forced
    allowed = supported_paths() + ["generic"]
    if name not in allowed:
        raise ValueError(f"kernel path {name!r} cannot run on this CPU ({cpu_model()}); it can run "
                         f"{', '.join(allowed)}")
    old, _forced = _forced, name
    try:
        yield
    finally:
        _forced = old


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


@contextlib.contextmanager
def timed_kernels():
    """Inside the block, the fast layers' kernel calls are timed in thread CPU seconds (not wall
    time, so load from other processes inflates it less). Yields {kernel name: seconds}, summed."""
    from gaitcast.training.models import layers  # deferred: layers imports this module

    totals: dict[str, float] = {}

    class _Timed:
        def __getattr__(self, name):
            f = getattr(K, name)

            def call(*a, **kw):
                t = time.thread_time()
                try:
                    return f(*a, **kw)
                finally:
                    totals[name] = totals.get(name, 0.0) + time.thread_time() - t
            return call

    old, layers._kernels = layers._kernels, _Timed()
    try:
        yield totals
    finally:
        layers._kernels = old
