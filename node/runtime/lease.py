"""``--lease-ms auto``: a Zenoh link lease that fits the processes sharing the host's processors.

Zenoh closes a link, and the router drops the liveliness token of the session behind it, when
nothing arrived on it for one lease (keep-alives go every lease/4).  A process that is alive but
not scheduled for a lease — or whose link the router does not read for that long — is taken for
gone exactly as a frozen one.  On a host where N runnable processes share C cores each waits, per
scheduling round, for the others' slices, and that wait grows with N/C; so does the lease needed:

    lease = max(DEFAULT_LEASE_MS, LEASE_PER_PROCESS_PER_CORE_MS · (own + load) / C)   (rounded up to 100 ms)

``own`` the processes of this launch (a team: its agents, router and observer; one agent: 1),
``load`` the host's 1-minute load average before they start (other work competing for the same
processors), C the cores this process may run on.  The constant is the measured point on a 2-core
machine with margin: 100 agents (50 per core) saw 766 spurious leave events with a 1 s lease and none
with 5 s (docs/runtime.md, "Leases that fit the host").  A frozen process is still reported gone after one lease
and within two (``tests/test_lease.py``); the cost of a longer lease is only that later detection.
An explicit ``--lease-ms MS`` is used as given.
"""

from __future__ import annotations

import argparse
import math
import os

from swarmpose.runtime.arguments import positive_int
from swarmpose.runtime.zconfig import DEFAULT_LEASE_MS

AUTO = "auto"
LEASE_PER_PROCESS_PER_CORE_MS = 100
ROUND_MS = 100


def usable_cores() -> int:
    """The cores this process may run on (its affinity mask), at least 1."""
    return max(1, len(os.sched_getaffinity(0)))


def host_load() -> float:
    """The host's 1-minute load average: runnable and uninterruptible tasks, averaged."""
    return os.getloadavg()[0]


def fitting_lease_ms(processes: int, cores: int | None = None, load: float | None = None) -> int:
    """The lease for ``processes`` new processes on this host (the module's rule), in ms."""
    cores = usable_cores() if cores is None else cores
    load = host_load() if load is None else load
    wanted = LEASE_PER_PROCESS_PER_CORE_MS * (processes + max(load, 0.0)) / cores
    return max(DEFAULT_LEASE_MS, ROUND_MS * math.ceil(wanted / ROUND_MS))


def resolve_lease_ms(lease: int | str, processes: int) -> int:
    """``lease`` in ms: as given, or the fitting lease for ``processes`` when it is ``auto``."""
    return fitting_lease_ms(processes) if lease == AUTO else int(lease)


def lease_flag(text: str) -> int | str:
    """The argparse type of ``--lease-ms``: ``auto`` (this module's rule) or a whole number of ms ≥ 1."""
    if text == AUTO:
        return AUTO
    try:
        return int(positive_int(text))
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected 'auto' or an integer in [1, ∞), got {text}") from None
