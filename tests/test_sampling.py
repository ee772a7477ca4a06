"""The soak's process checks on real processes: :func:`leftovers` finds a deliberately leaked process
(by the pid it was started with, by a marker on its command line, as an unreaped zombie) and nothing
once it is gone or when its pid now runs another command; :func:`sample_process` reads what ``/proc``
holds for this process."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator

import pytest

from swarmpose.tools.bench.sampling import Started, leftovers, read_cmdline, sample_process
from tests.runtime_helpers import unique_namespace


@pytest.fixture
def leaked() -> Iterator[tuple[subprocess.Popen, str]]:
    """A process that outlives its 'team': a sleeper carrying ``--namespace NS`` on its command line."""
    namespace = unique_namespace("leak")
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)", "--namespace", namespace])
    yield proc, namespace
    if proc.poll() is None:
        proc.kill()
    proc.wait()


def _until_cmdline(pid: int) -> list[str]:
    """The command line of a just-started child, once ``exec`` has replaced the forked copy's."""
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        cmdline = read_cmdline(pid)
        if cmdline is not None and "--namespace" in cmdline:
            return cmdline
        time.sleep(0.01)
    raise AssertionError(f"pid {pid} never showed its command line")


def _until_zombie(started: list[Started]) -> list[dict]:
    """What :func:`leftovers` finds once the killed (and not yet reaped) child is a zombie."""
    deadline = time.monotonic() + 10.0
    found = leftovers(started, [])
    while not (found and found[0]["state"] == "Z"):
        assert time.monotonic() < deadline, f"the killed child never became a zombie: {found}"
        time.sleep(0.01)
        found = leftovers(started, [])
    return found


def test_a_leaked_process_is_found_by_its_pid_and_by_its_marker(leaked):
    proc, namespace = leaked
    started = [Started("agent-3", proc.pid, _until_cmdline(proc.pid), 0.0)]
    by_pid = leftovers(started, [])
    # alive: running, sleeping, or in disk sleep (a just-started interpreter still reading its imports)
    assert [(r["pid"], r["name"]) for r in by_pid] == [(proc.pid, "agent-3")] and by_pid[0]["state"] in "RSD"
    assert namespace in by_pid[0]["cmdline"]
    by_marker = leftovers([], [["--namespace", namespace]])
    assert [(r["pid"], r["name"]) for r in by_marker] == [(proc.pid, None)]
    assert leftovers([], [["--namespace", namespace + "x"]]) == []  # another team's marker
    assert leftovers([], [[namespace, "--namespace"]]) == []  # the marker's arguments in the wrong order


def test_a_reused_pid_is_not_an_orphan_but_an_unreaped_zombie_is(leaked):
    proc, namespace = leaked
    _until_cmdline(proc.pid)
    reused = [Started("agent-3", proc.pid, ["python3", "-m", "swarmpose.tools.cli", "agent", "--id", "3"], 0.0)]
    assert leftovers(reused, []) == []  # that pid runs another command line now: not ours
    started = [Started("agent-3", proc.pid, read_cmdline(proc.pid), 0.0)]
    proc.kill()
    zombie = _until_zombie(started)
    assert [(r["pid"], r["state"]) for r in zombie] == [(proc.pid, "Z")]
    assert leftovers([], [["--namespace", namespace]]) == []  # a zombie has no command line left
    proc.wait()
    assert leftovers(started, []) == [] and leftovers([], [["--namespace", namespace]]) == []


def _sample_self() -> tuple[int, int, int, int]:
    sample = sample_process(os.getpid())
    assert sample is not None
    return sample


def test_sampling_this_process_reads_its_threads_descriptors_and_memory():
    rss, anon, fds, threads = _sample_self()
    assert rss > 5_000 and 0 < anon < rss
    assert fds == len(os.listdir("/proc/self/fd"))  # both count the descriptor listing the folder
    block = bytearray(64 * 2**20)  # 64 MiB of zeroed, anonymous memory, resident once written
    block[:: 4096] = b"\1" * len(block[:: 4096])
    grown = _sample_self()
    assert grown[1] - anon >= 60 * 1024 and grown[0] - rss >= 60 * 1024
    del block
    stop = threading.Event()
    extra = [threading.Thread(target=stop.wait) for _ in range(3)]
    for t in extra:
        t.start()
    try:
        assert _sample_self()[3] == threads + 3
        read, write = os.pipe()
        assert _sample_self()[2] == fds + 2
        os.close(read)
        os.close(write)
    finally:
        stop.set()
        for t in extra:
            t.join()
    assert sample_process(2**22 + 12345) is None  # no such process
