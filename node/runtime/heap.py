"""Keep a long-running process's resident heap at what it holds: freed memory back every half minute,
one allocator arena, blocks written when taken.

glibc's ``malloc`` keeps what is freed for reuse: the top of each arena is returned only past a
threshold, and free pages inside an arena never.  A Zenoh process allocates and frees transport
buffers on its own (Rust) threads, each with its own arena, for every session that comes and goes
and every burst of messages, so its resident memory climbs for minutes to a high-water mark of
memory it no longer uses, which a soak cannot tell from a leak (docs/runtime.md, "Reliability: soak
under chaos").  ``malloc_trim(0)`` hands the free pages of every arena back (``madvise``), keeping
the memory in use; router, agents and observer call it through :class:`HeapTrimmer` from the loops
they already run.  Where the C library has no ``malloc_trim`` (musl, macOS) it does nothing.

Trimming alone leaves two slower climbs, measured inside a router under chaos (docs/runtime.md,
"Reliability: soak under chaos"): the free bytes of the per-thread arenas grow by fragmentation
(1.0 → 3.65 MiB in three minutes, memory in use flat), and blocks taken but not yet written — a
64 KiB transmission batch holding a few hundred bytes — become resident only as later bursts write
deeper into them.  :func:`steady_heap`, called before a process's Zenoh session starts its threads,
removes both: one arena for every thread (glibc's ``M_ARENA_MAX`` = 1) and every block written
when it is taken and when it is freed (``M_PERTURB``), so the resident set is what the allocator
holds from the start instead of creeping towards it, and a leak shows at once.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import time
from collections.abc import Callable

TRIM_PERIOD_S = 30.0
# mallopt(3) parameters (glibc's malloc.h) and the environment variables that set them at start-up.
M_PERTURB, M_ARENA_MAX = -6, -8
STEADY_OPTIONS = {"arena_max": (M_ARENA_MAX, 1, "MALLOC_ARENA_MAX"),
                  "perturb": (M_PERTURB, 0xA5, "MALLOC_PERTURB_")}


def _libc() -> ctypes.CDLL | None:
    try:
        return ctypes.CDLL(ctypes.util.find_library("c"))
    except (OSError, TypeError):
        return None


def _malloc_trim() -> Callable[[int], int] | None:
    """glibc's ``malloc_trim``, or None where the C library has none."""
    trim = getattr(_libc(), "malloc_trim", None)
    if trim is None:
        return None
    trim.argtypes, trim.restype = [ctypes.c_size_t], ctypes.c_int
    return trim


def _user_set(variable: str, tunable: str) -> bool:
    """Whether the environment chose this allocator option itself (its variable or a glibc tunable)."""
    return variable in os.environ or f"glibc.malloc.{tunable}=" in os.environ.get("GLIBC_TUNABLES", "")


def steady_heap() -> list[str]:
    """One malloc arena and written blocks for this process (see the module's docstring); call it before
    the threads that allocate most start.  An option the environment sets itself (``MALLOC_ARENA_MAX``,
    ``MALLOC_PERTURB_`` or ``GLIBC_TUNABLES``) is left as the environment says.  Returns the options
    set; none where the C library has no ``mallopt`` (musl, macOS)."""
    mallopt = getattr(_libc(), "mallopt", None)
    if mallopt is None:
        return []
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return [name for name, (param, value, variable) in STEADY_OPTIONS.items()
            if not _user_set(variable, name) and mallopt(param, value) == 1]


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
