"""Let the process reuse the memory numpy frees instead of faulting fresh pages in.

glibc's ``malloc`` serves a block above its mmap threshold (128 KiB at start, raised to the
largest block freed since) from a fresh ``mmap``, and hands freed memory at the top of the
heap back to the kernel once it exceeds the trim threshold. The temporaries of a SEDS fit
are 0.1-2.4 MB, allocated and freed thousands of times in mixed sizes, so many of them are
fresh zero pages that fault in one by one on first touch; on a virtual machine a fault
costs microseconds. In the SEDS Hessian of a LASA shape (M = 2000 samples, K = 5) that was
935 page faults and about a third of the time per call (4 with this setting).

:func:`keep_freed_memory` sets both thresholds (``mallopt``): blocks up to
:data:`MMAP_THRESHOLD` come from the heap, and up to :data:`TRIM_THRESHOLD` of free memory
at the heap's top stays with the process for reuse. Results are unchanged (the same
arithmetic on the same values). The cost: heap memory below a block that is still in use
cannot be returned, so after a peak of many blocks under the threshold the resident set
can stay near that peak until the process ends; blocks above the threshold are mapped and
returned as before. The CLI (a process per command) and the benchmarks' worker processes
call it; a long-running Python program decides for itself. A no-op (``False``) off
Linux/glibc.
"""

from __future__ import annotations

import ctypes
import sys
from functools import cache

#: glibc's ``mallopt`` parameter numbers (malloc.h).
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3

#: Blocks up to this size come from the heap: a fit's temporaries (a d = 3, K = 5 Hessian
#: on M = 5000 samples needs 5 MB blocks); larger ones (a run's arrays) are mapped.
MMAP_THRESHOLD = 8 * 1024 * 1024
#: Free memory at the top of the heap kept for reuse before it is returned to the kernel.
TRIM_THRESHOLD = 128 * 1024 * 1024


@cache
def keep_freed_memory() -> bool:
    """Set glibc's mmap and trim thresholds for this process (once; later calls return the
    first answer).

    Returns:
        Whether both settings took effect (``False`` off Linux/glibc).
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None)  # the C library the interpreter runs on
    except (OSError, TypeError):
        return False
    mallopt = getattr(libc, "mallopt", None)
    if mallopt is None or not hasattr(libc, "gnu_get_libc_version"):  # musl has no mallopt
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    mmap_ok = bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD))
    trim_ok = bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
    return mmap_ok and trim_ok
