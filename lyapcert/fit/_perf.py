"""Process-level performance settings used during training.

PyTorch's CPU allocator hands every tensor to ``malloc``. With glibc's defaults, blocks of a
few MB (a 1400 x 200 float64 activation is 2.2 MB) are ``mmap``-ed and returned to the
kernel on ``free``, so every epoch spends kernel time faulting fresh zeroed pages in again.
:func:`keep_freed_memory` asks glibc to serve such blocks from the heap and to keep freed
memory for reuse (``mallopt(M_MMAP_THRESHOLD)``, ``mallopt(M_TRIM_THRESHOLD)``). It changes
no result, only where memory comes from; it is a no-op off glibc.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import functools
import gc

import torch

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3


@functools.lru_cache(maxsize=1)
def keep_freed_memory(mmap_threshold: int = 32 * 1024 * 1024, trim_threshold: int = 512 * 1024 * 1024) -> bool:
    """Tune glibc malloc once per process; returns whether it took effect."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    ok_mmap = mallopt(_M_MMAP_THRESHOLD, int(mmap_threshold)) == 1
    ok_trim = mallopt(_M_TRIM_THRESHOLD, int(trim_threshold)) == 1
    return ok_mmap and ok_trim


@contextlib.contextmanager
def training_loop():
    """Settings for a tight training loop, restored afterwards.

    * :func:`keep_freed_memory` (process-wide, once);
    * denormals flushed to zero (``torch.set_flush_denormal``): saturated ``tanh`` layers
      produce subnormal gradients, whose arithmetic is far slower on x86;
    * Python's cyclic garbage collector paused: tensors and autograd graphs are freed by
      reference counting, so the collector's periodic passes over the many short-lived
      objects of each epoch only cost time. It is re-enabled (if it was enabled) when the
      loop ends, and a collection is run then.
    """
    keep_freed_memory()
    flushed = torch.set_flush_denormal(True)
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()
            gc.collect()
        if flushed:
            torch.set_flush_denormal(False)
