"""The allocator setting the CLI makes (vilcli.fast.alloc)."""

from __future__ import annotations

import os
import platform
import subprocess
import sys

import pytest

GLIBC = platform.system() == "Linux" and platform.libc_ver()[0] == "glibc"

# numpy temporaries of mixed sizes (0.8-2.4 MB), as in a SEDS Hessian; prints the page
# faults of 50 rounds after a first one. Transparent huge pages are switched off for the
# process (prctl PR_SET_THP_DISABLE): with them a host faults far fewer, larger pages.
_PATTERN = """
import ctypes, resource, sys
ctypes.CDLL(None).prctl(41, 1, 0, 0, 0)
import numpy as np
from vilcli.fast.alloc import keep_freed_memory
if sys.argv[1] == "on":
    assert keep_freed_memory() is True and keep_freed_memory() is True
def flt():
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt
def work():
    a = np.ones(200_000); b = np.ones(100_000); c = a[:100_000] * b; del a
    return c.sum() + np.ones(300_000).sum()
work()
f0 = flt()
for _ in range(50):
    work()
print(flt() - f0)
"""


def _faults(mode: str) -> int:
    # glibc's defaults, whatever the environment asks of malloc
    env = {
        k: v for k, v in os.environ.items() if k != "GLIBC_TUNABLES" and not k.startswith("MALLOC_")
    }
    out = subprocess.run(
        [sys.executable, "-c", _PATTERN, mode], check=True, capture_output=True, text=True, env=env
    )
    return int(out.stdout)


@pytest.mark.skipif(not GLIBC, reason="mallopt is glibc's")
def test_keep_freed_memory_reuses_freed_temporaries() -> None:
    # glibc's default returns the freed top of the heap and maps large blocks afresh: the
    # pattern faults ~65000 pages in; with the setting (taken once, idempotent) it reuses
    # what it freed and faults (almost) none
    off, on = _faults("off"), _faults("on")
    assert on < 100
    assert on * 100 < off
