"""Keep a long-running process's heap at what it holds: freed memory back every half minute, one arena.

glibc's ``malloc`` keeps what is freed for reuse: the top of each arena is returned only past a
threshold, and free pages inside an arena never.  A Zenoh process allocates and frees transport
buffers on its own (Rust) threads, each with its own arena, for every session that comes and goes
and every burst of messages, so its resident memory climbs for minutes to a high-water mark of
memory it no longer uses, which a soak cannot tell from a leak (docs/runtime.md, "Reliability: soak
under chaos").  ``malloc_trim(0)`` hands the free pages of every arena back (``madvise``), keeping
the memory in use; router, agents and observer call it through :class:`HeapTrimmer` from the loops
they already run.  Where the C library has no ``malloc_trim`` (musl, macOS) it does nothing.

Trimming cannot give back free bytes scattered between blocks in use, and glibc gives each thread
that contends for the allocator an arena of its own (up to 8 per core), each fragmenting apart.
:func:`one_arena`, called before a process's Zenoh session starts its threads, makes every thread
allocate from one arena (``M_ARENA_MAX`` = 1), so free bytes one thread left are reused by the next
(measured in a router under chaos: docs/runtime.md, "Reliability: soak under chaos").
"""

from __future__ import annotations

import ctypes
import functools
import os
import time
from collections.abc import Callable

TRIM_PERIOD_S = 30.0
# mallopt(3)'s parameter number for the arena limit (glibc's malloc.h), and how the environment sets it.
M_ARENA_MAX = -8
ARENA_MAX_VARIABLE, ARENA_MAX_TUNABLE = "MALLOC_ARENA_MAX", "glibc.malloc.arena_max="


@functools.cache
def _libc() -> ctypes.CDLL | None:
    """The C library this process runs on: the symbols already loaded (``dlopen(NULL)``).

    Not ``ctypes.util.find_library("c")``: on Linux that runs ``ldconfig -p`` in a child process, a
    fork (vfork + exec) of a process whose Zenoh session may be open, and a copy of the process's
    command line that a cleanup by name counts as one more agent."""
    try:
        return ctypes.CDLL(None)
    except OSError:
        return None


def _malloc_trim() -> Callable[[int], int] | None:
    """glibc's ``malloc_trim``, or None where the C library has none."""
    trim = getattr(_libc(), "malloc_trim", None)
    if trim is None:
        return None
    trim.argtypes, trim.restype = [ctypes.c_size_t], ctypes.c_int
    return trim


def one_arena() -> bool:
    """Make every thread of this process allocate from one malloc arena (see the module's docstring);
    call it before the threads that allocate most start.  Left as the environment says when it sets
    the limit itself (``MALLOC_ARENA_MAX``, or ``glibc.malloc.arena_max`` in ``GLIBC_TUNABLES``).
    True when it set the limit; False there, and where the C library has no ``mallopt`` (musl, macOS)."""
    if ARENA_MAX_VARIABLE in os.environ or ARENA_MAX_TUNABLE in os.environ.get("GLIBC_TUNABLES", ""):
        return False
    mallopt = getattr(_libc(), "mallopt", None)
    if mallopt is None:
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(M_ARENA_MAX, 1) == 1)


class HeapTrimmer:
    """Calls ``malloc_trim(0)`` at most once every ``period_s`` of the monotonic clock, the first time
    ``period_s`` after ``now`` (default: the clock's reading at construction)."""

    def __init__(self, period_s: float = TRIM_PERIOD_S, now: float | None = None) -> None:
        self.period_s = period_s
        self.trims = 0
        self._trim = _malloc_trim()
        self._next = (time.monotonic() if now is None else now) + period_s

    @property
    def available(self) -> bool:
        return self._trim is not None

    def maybe_trim(self, now: float) -> bool:
        """Trim if ``period_s`` has passed since the last time (``now``: ``time.monotonic()``)."""
        if self._trim is None or now < self._next:
            return False
        self._trim(0)
        self.trims += 1
        self._next = now + self.period_s
        return True
