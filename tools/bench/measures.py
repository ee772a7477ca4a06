"""What the team benchmarks read off a run: CPU, memory, open files and threads of its processes
(from /proc), and the delivery figures derived from the observer's report (README, "Observer report")."""

from __future__ import annotations

import os
from pathlib import Path

# ../shared/datasets beside the repository (the benchmark graphs of the shared workspace).
DEFAULT_DATASETS_DIR = Path(__file__).resolve().parents[2].parent / "shared" / "datasets"

CLOCK_TICKS = os.sysconf("SC_CLK_TCK")


def stat_fields(pid: int) -> list[str]:
    """The fields of ``/proc/PID/stat`` after the command name (``state`` first; OSError once it is
    gone); split after the last ``)``, since the name itself may hold spaces and parentheses."""
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds a live process has used so far (OSError once it is gone)."""
    fields = stat_fields(pid)
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def pss_mib(pid: int) -> float:
    """Proportional set size of a live process, MiB (shared pages split among their users)."""
    for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
        if line.startswith("Pss:"):
            return int(line.split()[1]) / 1024.0
    return 0.0


def status_fields(pid: int) -> tuple[int, int, int]:
    """(resident set size in KiB, its anonymous part in KiB, threads) of a live process, from
    ``/proc/PID/status`` (``VmRSS``, ``RssAnon``, ``Threads``; OSError once it is gone, KeyError for a
    zombie, which has no ``VmRSS``).  The rest of the resident set is file pages — mostly the code of
    the shared libraries, read in as it first runs — and shared memory."""
    fields = dict(line.split(":", 1) for line in Path(f"/proc/{pid}/status").read_text().splitlines() if ":" in line)
    return int(fields["VmRSS"].split()[0]), int(fields["RssAnon"].split()[0]), int(fields["Threads"])


def open_fds(pid: int) -> int:
    """How many file descriptors a live process holds open (the entries of ``/proc/PID/fd``)."""
    return len(os.listdir(f"/proc/{pid}/fd"))


def bytes_received(report: dict) -> int:
    """State-message bytes all agents received (the sum of their ``bytes`` counters)."""
    return sum(int(c.get("bytes", 0)) for c in report["faults"].values())


def messages_per_s(report: dict) -> float:
    """Delivered state messages per second, from the first join to the verdict (or the end)."""
    first_join = min((e["t"] for e in report["events"] if e["event"] == "join"), default=0.0)
    running_s = (report["verdict_s"] or report["wall_s"]) - first_join
    return report["messages"]["received"] / max(running_s, 1e-9)


def thread_cpu_seconds(pid: int) -> dict[str, float]:
    """CPU seconds of a live process by thread: ``main`` (the Python main thread), else the thread's
    name (Zenoh's ``rx-0``, ``tx-0``, …; ``python3`` for Python threads, e.g. Zenoh's callback threads),
    summed over threads of the same name."""
    out: dict[str, float] = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            stat = (task / "stat").read_text()
        except OSError:  # the thread ended meanwhile
            continue
        name = "main" if task.name == str(pid) else stat[stat.index("(") + 1 : stat.rindex(")")]
        fields = stat.rsplit(")", 1)[1].split()
        out[name] = out.get(name, 0.0) + (int(fields[11]) + int(fields[12])) / CLOCK_TICKS
    return out
