"""Let the process keep the memory numpy frees, instead of handing it back to the kernel.

glibc's ``malloc`` serves every block above its mmap threshold (128 KiB at start, raised
to the largest block freed since) from a fresh ``mmap``, and returns freed memory at the
top of the heap once it exceeds the trim threshold. numpy's temporaries of a fit are
0.1-2 MB, allocated and freed thousands of times; each fresh mapping is zero pages that
fault in one by one on first touch. On a virtual machine a page fault costs microseconds:
in the SEDS Hessian of a LASA shape (M = 2000 samples, K = 5) that was a third of the
time (15.4 -> 12.0 ms per Hessian, measured in a fit).

:func:`keep_freed_memory` raises both thresholds (``mallopt``): blocks up to 32 MiB come
from the heap and up to 128 MiB of freed heap stays with the process for reuse. Results
are unchanged (the same arithmetic on the same values); the cost is a resident set that
does not shrink after a peak, by at most 128 MiB. The CLI and the benchmarks' worker
processes call it; a Python program that fits many models may call it too. A no-op
(``False``) where the C library is not glibc.
"""

from __future__ import annotations

import ctypes

#: glibc's ``mallopt`` parameter numbers (malloc.h).
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3

#: Blocks up to this size come from the heap (glibc's largest allowed value on 64-bit).
MMAP_THRESHOLD = 32 * 1024 * 1024
#: Freed heap kept for reuse before it is returned to the kernel.
TRIM_THRESHOLD = 128 * 1024 * 1024

_done: list[bool] = []


def keep_freed_memory() -> bool:
    """Raise glibc's mmap and trim thresholds for this process (idempotent).

    Returns:
        Whether both settings took effect (``False`` off glibc).
    """
    if _done:
        return _done[0]
    ok = False
    try:
        libc = ctypes.CDLL(None)  # the C library the interpreter runs on
        mallopt = getattr(libc, "mallopt", None)
        if mallopt is not None and hasattr(libc, "gnu_get_libc_version"):
            mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
            mallopt.restype = ctypes.c_int
            ok = bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(
                mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD)
            )
    except OSError:
        ok = False
    _done.append(ok)
    return ok
