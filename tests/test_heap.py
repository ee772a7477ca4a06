"""The heap of long-running processes: the trimmer gives freed pages back, at most once a period, and
:func:`one_arena` makes every thread allocate from one arena."""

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


# In a fresh interpreter: 4 threads allocate at once (each holds its blocks until all are done), with or
# without one_arena() first; glibc's malloc_stats prints one "Arena N:" paragraph per arena.
ARENA_PROGRAM = textwrap.dedent("""
    import ctypes, sys, threading
    from swarmpose.runtime.heap import one_arena
    libc = ctypes.CDLL(None)
    libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
    set_here = one_arena() if sys.argv[1] == "one" else False
    barrier = threading.Barrier(4)
    def work():
        barrier.wait()
        blocks = [libc.malloc(4096) for _ in range(500)]
        barrier.wait()
    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    print(set_here)
    sys.stdout.flush()
    libc.malloc_stats()
""")


def _arenas(mode: str, env: dict[str, str] | None = None) -> tuple[bool, int]:
    """(whether one_arena set the limit, how many arenas malloc_stats counted)."""
    clean = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_") and k != "GLIBC_TUNABLES"}
    out = subprocess.run([sys.executable, "-c", ARENA_PROGRAM, mode], capture_output=True, text=True, timeout=120,
                         check=True, env={**clean, **(env or {})})
    return out.stdout.split() == ["True"], out.stderr.count("Arena ")


def test_one_arena_serves_every_thread() -> None:
    """Four threads allocating together make glibc open arenas of their own; after one_arena() they share one."""
    set_by_default, arenas_by_default = _arenas("default")
    assert not set_by_default and arenas_by_default > 1
    assert _arenas("one") == (True, 1)


@pytest.mark.parametrize("env", [{"MALLOC_ARENA_MAX": "4"}, {"GLIBC_TUNABLES": "glibc.malloc.arena_max=4"}])
def test_the_environment_keeps_its_own_arena_limit(env: dict[str, str]) -> None:
    set_here, arenas = _arenas("one", env)
    assert not set_here and 1 < arenas <= 4


def test_finding_the_c_library_starts_no_process():
    """An agent builds its trimmer after its Zenoh session is open, and a fork then is what the
    runtime must never do (``ctypes.util.find_library`` ran ``ldconfig -p``, and the vfork'd child,
    with the agent's command line, was counted as a sixth agent of a five-agent team)."""
    program = textwrap.dedent("""
        import subprocess
        def refuse(*args, **kwargs):
            raise AssertionError(f"a process was started: {args}")
        subprocess.Popen = refuse
        from swarmpose.runtime.heap import HeapTrimmer, one_arena
        one_arena()
        assert HeapTrimmer().available
    """)
    proc = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
