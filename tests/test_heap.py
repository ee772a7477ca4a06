"""The heap trimmer of long-running processes: it gives freed pages back, at most once a period."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from swarmpose.runtime.heap import HeapTrimmer

pytestmark = pytest.mark.skipif(not HeapTrimmer().available, reason="this C library has no malloc_trim")

# In a fresh interpreter: 3200 blocks of 64 KiB from malloc (below its mmap threshold: from the heap),
# written; every block but each 16th freed, so the heap's top stays in use and glibc keeps the rest.
PROGRAM = textwrap.dedent("""
    import ctypes, time
    from swarmpose.runtime.heap import HeapTrimmer
    libc = ctypes.CDLL(None)
    libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]
    def rss():
        return int(next(l for l in open("/proc/self/status") if l.startswith("VmRSS")).split()[1])
    blocks = [libc.malloc(65536) for _ in range(3200)]
    for b in blocks:
        ctypes.memset(b, 1, 65536)
    for k, b in enumerate(blocks):
        if k % 16:
            libc.free(b)
    before = rss()
    trimmer = HeapTrimmer(period_s=0.0)
    trimmer.maybe_trim(time.monotonic())
    print(before, rss(), trimmer.trims)
""")


def test_freed_heap_pages_go_back_to_the_system() -> None:
    """200 MiB written and 187.5 MiB of it freed: the freed part stays resident until the trim, which
    returns at least 90 % of it."""
    out = subprocess.run([sys.executable, "-c", PROGRAM], capture_output=True, text=True, timeout=120, check=True)
    before, after, trims = map(int, out.stdout.split())
    freed_kib = 3000 * 64
    assert trims == 1
    assert before - after >= 0.9 * freed_kib


def test_it_trims_at_most_once_a_period() -> None:
    trimmer = HeapTrimmer(period_s=30.0, now=100.0)
    assert not trimmer.maybe_trim(129.9)
    assert trimmer.maybe_trim(130.0)
    assert not trimmer.maybe_trim(159.9)
    assert trimmer.maybe_trim(160.0)
    assert trimmer.trims == 2
