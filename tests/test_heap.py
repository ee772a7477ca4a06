"""The steady heap of long-running processes: the trimmer gives freed pages back, at most once a period;
with :func:`steady_heap` a block is resident when it is taken and every thread allocates from one arena."""

from __future__ import annotations

import os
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


# In a fresh interpreter: 64 blocks of 64 KiB taken (and not written) before and after steady_heap,
# the resident growth of each batch; then 4 threads allocate, and glibc's malloc_stats counts arenas.
STEADY_PROGRAM = textwrap.dedent("""
    import ctypes, os, sys, threading
    from swarmpose.runtime.heap import steady_heap
    libc = ctypes.CDLL(None)
    libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
    def rss():
        return int(next(l for l in open("/proc/self/status") if l.startswith("VmRSS")).split()[1])
    def taken_kib():
        before = rss()
        blocks = [libc.malloc(65536) for _ in range(64)]
        return rss() - before
    untouched = taken_kib()
    options = steady_heap() if sys.argv[1] == "steady" else []
    written = taken_kib()
    def work():
        for _ in range(200):
            libc.malloc(4096)
    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    print(untouched, written, ",".join(options) or "-")
    sys.stdout.flush()
    libc.malloc_stats()  # per arena, on standard error
""")


def _run_steady(mode: str, env: dict[str, str] | None = None) -> tuple[int, int, str, int]:
    full_env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_") and k != "GLIBC_TUNABLES"}
    out = subprocess.run([sys.executable, "-c", STEADY_PROGRAM, mode], capture_output=True, text=True, timeout=120,
                         check=True, env={**full_env, **(env or {})})
    untouched, written, options = out.stdout.split()
    return int(untouched), int(written), options, out.stderr.count("Arena ")


def test_a_steady_heap_has_its_blocks_resident_and_one_arena() -> None:
    """4 MiB taken: < 1 MiB of it resident before (malloc does not write), ≥ 90 % of it after; four threads
    that allocate make more arenas by default and none with the steady heap."""
    untouched, written, options, arenas = _run_steady("steady")
    assert options == "arena_max,perturb"
    assert untouched < 1024 and written >= 0.9 * 64 * 64
    assert arenas == 1
    _, written_default, _, arenas_default = _run_steady("default")
    assert written_default < 1024 and arenas_default > 1


def test_the_environment_keeps_its_own_allocator_options() -> None:
    _, written, options, arenas = _run_steady("steady", {"MALLOC_ARENA_MAX": "4", "MALLOC_PERTURB_": "0"})
    assert options == "-" and written < 1024 and arenas > 1
    _, _, options, _ = _run_steady("steady", {"GLIBC_TUNABLES": "glibc.malloc.perturb=0"})
    assert options == "arena_max"
