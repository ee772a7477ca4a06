"""Samples of every process a team bench started: resident memory, open file descriptors, threads.

:class:`ProcessSampler` runs as an observer tick: each tick it notes every child the
:class:`~swarmpose.tools.launch.processes.ProcessGroup` has started (a restarted child is a new
process: a new *incarnation* of its name), and every ``period_s`` it reads ``/proc`` of each live
one and of this process (the observer).  Its buffers are allocated and written in full before the
first sample, so the observer's own resident memory does not grow with them.  :func:`leftovers`
finds, once the team is stopped, any process of it that is still there.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarmpose.tools.bench.measures import open_fds, stat_fields, status_fields
from swarmpose.tools.launch.processes import ProcessGroup
from swarmpose.tools.observe.observer import Observer

OBSERVER = "observer"
QUANTITIES = ("rss_kib", "anon_kib", "fds", "threads")
# Columns of a sample row: observer time (s), pid, then the quantities.
_T, _PID = 0, 1


def kind_of(name: str) -> str:
    """The kind of a child named by ``spawn``: router, agent or observer."""
    return "agent" if name.startswith("agent-") else name


def read_cmdline(pid: int) -> list[str] | None:
    """The command line of a process, or None when it is gone (or a zombie: empty)."""
    try:
        raw = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return None
    return raw.decode(errors="replace").split("\0")[:-1] or None


def sample_process(pid: int) -> tuple[int, int, int, int] | None:
    """(RSS KiB, anonymous RSS KiB, open fds, threads) of a live process; None if it is gone or a zombie."""
    try:
        rss, anon, threads = status_fields(pid)
        return rss, anon, open_fds(pid), threads
    except (OSError, KeyError):
        return None


@dataclass(frozen=True)
class Started:
    """A process the bench started (or this one): its child name, pid, command line, when first seen."""

    name: str
    pid: int
    cmdline: list[str] | None
    seen_s: float


@dataclass(frozen=True)
class Incarnation:
    """The samples of one process: times (s on the observer's clock) and each quantity."""

    name: str
    pid: int
    t: np.ndarray
    values: dict[str, np.ndarray]

    @property
    def kind(self) -> str:
        return kind_of(self.name)


class ProcessSampler:
    """Collects :class:`Started` processes and their samples over a run (observer ticks)."""

    def __init__(self, period_s: float, run_s: float) -> None:
        self.period_s = period_s
        self.capacity = int(math.ceil(run_s / period_s)) + 2
        self.group: ProcessGroup | None = None
        self.started: list[Started] = []
        self.load = np.full(self.capacity, np.nan)
        self._buffers: dict[str, np.ndarray] = {}
        self._rows: dict[str, int] = {}
        self._rounds = 0
        self._last = -math.inf
        self._now = 0.0
        self._known: set[tuple[str, int]] = set()

    def attach(self, group: ProcessGroup) -> None:
        """Sample the children of ``group`` (and this process) from now on; allocates the buffers."""
        self.group = group
        for name in [*group.children, OBSERVER]:
            self._buffers[name] = np.full((self.capacity, 2 + len(QUANTITIES)), np.nan)
            self._rows[name] = 0

    def _live(self) -> list[tuple[str, int]]:
        """(name, pid) of this process and every live child; notes newly started ones."""
        assert self.group is not None
        live = [(OBSERVER, os.getpid())]
        for name, child in self.group.children.items():
            pid = child.popen.pid
            if (name, pid) not in self._known:
                self._known.add((name, pid))
                self.started.append(Started(name, pid, read_cmdline(pid), self._now))
            if child.popen.poll() is None:
                live.append((name, pid))
        return live

    def tick(self, observer: Observer) -> None:
        """Note new children; every ``period_s``, one sample of every live process."""
        if self.group is None:
            return
        self._now = observer.elapsed()
        live = self._live()
        if self._now - self._last < self.period_s or self._rounds >= self.capacity:
            return
        self._last = self._now
        self.load[self._rounds] = os.getloadavg()[0]
        self._rounds += 1
        for name, pid in live:
            sample = sample_process(pid)
            row = self._rows.get(name)
            if sample is None or row is None or row >= self.capacity:
                continue
            self._buffers[name][row] = (self._now, pid, *sample)
            self._rows[name] = row + 1

    @property
    def truncated(self) -> bool:
        """Whether the run outlasted the buffers (later samples were not taken)."""
        return self._rounds >= self.capacity

    def load_average(self) -> dict[str, float | None]:
        """The 1-minute load average over the sampling rounds: min, median, max."""
        load = self.load[: self._rounds]
        if not len(load):
            return {"min": None, "median": None, "max": None}
        return {"min": float(load.min()), "median": float(np.median(load)), "max": float(load.max())}

    def incarnations(self) -> list[Incarnation]:
        """Every sampled process, its samples split by pid (in order of first sample)."""
        out = []
        for name, buffer in self._buffers.items():
            rows = buffer[: self._rows[name]]
            for pid in dict.fromkeys(rows[:, _PID].astype(int).tolist()):
                mine = rows[rows[:, _PID] == pid]
                values = {q: mine[:, 2 + k] for k, q in enumerate(QUANTITIES)}
                out.append(Incarnation(name, pid, mine[:, _T], values))
        return sorted(out, key=lambda inc: (inc.t[0], inc.name))


def _state(pid: int) -> tuple[str | None, int | None]:
    """(state letter, parent pid) of a process, from ``/proc/PID/stat``; Nones once it is gone."""
    try:
        fields = stat_fields(pid)
        return fields[0], int(fields[1])
    except (OSError, IndexError, ValueError):
        return None, None


def leftovers(started: list[Started], markers: list[list[str]]) -> list[dict[str, Any]]:
    """Processes of a stopped team still on this machine: any pid it started that still runs the
    command line it started with (or is an unreaped zombie), and any process whose command line holds
    one of ``markers`` (consecutive arguments, e.g. ``["--namespace", ns]``)."""
    mine = {s.pid: s for s in started}
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        pid = int(entry.name)
        cmdline = read_cmdline(pid)
        state, parent = _state(pid)
        zombie = state == "Z" and parent == os.getpid()
        ours = pid in mine and ((cmdline is not None and cmdline == mine[pid].cmdline) or zombie)
        marked = cmdline is not None and any(_holds(cmdline, m) for m in markers)
        if ours or marked:
            found.append({"pid": pid, "name": mine[pid].name if pid in mine else None, "state": state,
                          "cmdline": " ".join(cmdline or [])})
    return found


def _holds(cmdline: list[str], marker: list[str]) -> bool:
    n = len(marker)
    return any(cmdline[i:i + n] == marker for i in range(len(cmdline) - n + 1))
