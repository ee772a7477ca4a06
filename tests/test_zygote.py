"""The pre-imported agent launcher (swarmpose.runtime.zygote, swarmpose.tools.launch.zygote): one thread and
no Zenoh runtime when it forks, children logged and stopped like exec'd ones, nothing left behind."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from swarmpose.tools.launch.processes import ProcessGroup

pytestmark = pytest.mark.processes


def _tasks(pid: int) -> int:
    return len(os.listdir(f"/proc/{pid}/task"))


def _gone(pid: int, within_s: float) -> bool:
    deadline = time.monotonic() + within_s
    while time.monotonic() < deadline:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            return True
        if state == "Z":
            return True
        time.sleep(0.05)
    return False


def test_the_zygote_forks_with_one_thread_and_the_agents_open_their_own_sessions(tmp_path: Path) -> None:
    """Before and after forking, the zygote is one thread (no Zenoh runtime, no BLAS pool); each forked
    agent has its parent's pid as --watch-parent, its own threads, its log where an exec'd agent's goes."""
    with ProcessGroup(str(tmp_path), zygote=True) as group:
        a = group.start("agent-0", ["agent", "--scenario", "missing.json", "--id", "0", "--connect",
                                    "tcp/127.0.0.1:9"])
        assert group.zygote is not None
        assert group.zygote.tasks == 1 and _tasks(group.zygote.pid) == 1
        assert a.popen.wait(timeout=20) == 1  # the agent's one-line error for a missing scenario
        assert "swarmpose agent: error:" in (tmp_path / "agent-0.log").read_text()
        assert group.crashed() == [a]
        # agents that exit at once, their exit reports racing the fork replies
        quick = [group.start(f"agent-{k}", ["agent", "--scenario", "missing.json"]) for k in range(1, 9)]
        assert [c.popen.wait(timeout=20) for c in quick] == [1] * 8
        assert _tasks(group.zygote.pid) == 1
        # exited children leave the launcher's table (a soak restarts agents thousands of times)
        assert group.zygote._children == {} and group.zygote._early_exits == {}
        zygote_pid = group.zygote.pid
    assert _gone(zygote_pid, 5.0)


def test_stop_all_ends_forked_agents_and_the_zygote(ring: Path, tmp_path: Path) -> None:
    """Running agents (connected to nothing yet: they retry) get SIGTERM, then SIGKILL, by pid; the
    zygote ends after them; a forked agent's parent is the zygote."""
    with ProcessGroup(str(tmp_path), zygote=True) as group:
        children = [group.start(f"agent-{i}", ["agent", "--scenario", str(ring), "--id", str(i), "--connect",
                                                "tcp/127.0.0.1:9"]) for i in range(3)]
        time.sleep(1.0)
        assert group.zygote is not None
        zygote_pid = group.zygote.pid
        for c in children:
            assert c.popen.poll() is None
            ppid = int(Path(f"/proc/{c.popen.pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
            assert ppid == zygote_pid
        pids = [c.popen.pid for c in children]
    assert all(_gone(p, 5.0) for p in [*pids, zygote_pid])
    assert all(c.popen.returncode is not None for c in children)


LAUNCHER = """
import sys, time
from swarmpose.tools.launch.processes import ProcessGroup
group = ProcessGroup(sys.argv[1], zygote=True)
child = group.start("agent-0", ["agent", "--scenario", sys.argv[2], "--id", "0", "--connect", "tcp/127.0.0.1:9"])
print(group.zygote.pid, child.popen.pid, flush=True)
time.sleep(60)
"""


def test_a_sigkilled_launcher_leaves_no_zygote_and_no_agent(ring: Path, tmp_path: Path) -> None:
    """The zygote ends at EOF of its stdin (the launcher is gone); its agents then see their parent
    change (--watch-parent) and exit."""
    proc = subprocess.Popen([sys.executable, "-c", LAUNCHER, str(tmp_path), str(ring)], stdout=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout is not None
        zygote_pid, agent_pid = (int(v) for v in proc.stdout.readline().split())
        time.sleep(0.5)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=5)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert _gone(zygote_pid, 5.0) and _gone(agent_pid, 8.0)
