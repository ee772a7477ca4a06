"""Give the heap memory a long-running process has freed back to the system, every half minute.

glibc's ``malloc`` keeps what is freed for reuse: the top of each arena is returned only past a
threshold, and free pages inside an arena never.  A Zenoh process allocates and frees transport
buffers on its own (Rust) threads, each with its own arena, for every session that comes and goes
and every burst of messages, so its resident memory climbs for minutes to a high-water mark of
memory it no longer uses, which a soak cannot tell from a leak (docs/runtime.md, "Reliability: soak
under chaos").  ``malloc_trim(0)`` hands the free pages of every arena back (``madvise``), keeping
the memory in use; router, agents and observer call it through :class:`HeapTrimmer` from the loops
they already run.  Where the C library has no ``malloc_trim`` (musl, macOS) it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import time
from collections.abc import Callable

TRIM_PERIOD_S = 30.0


def _malloc_trim() -> Callable[[int], int] | None:
    """glibc's ``malloc_trim``, or None where the C library has none."""
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name)
        trim = libc.malloc_trim
    except (OSError, AttributeError, TypeError):
        return None
    trim.argtypes, trim.restype = [ctypes.c_size_t], ctypes.c_int
    return trim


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
