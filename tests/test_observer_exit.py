"""The streaming observer (tests/netns_observer.py) started and stopped (SIGTERM) 50 times against a
router and a running team on loopback: every run exits, within a bound.

It once hung at "exit": py-spy showed its main thread in ``Event.set`` called by the SIGTERM handler
from inside ``Event.wait`` — the handler ran while the main thread held the event's own lock
(see :func:`swarmpose.runtime.lifecycle.stop_on_signals`).  The agent and the router stop the same way.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest

from swarmpose.tools.launch.processes import ProcessGroup, free_port
from tests.runtime_helpers import REPO, unique_namespace, wait_until_gone

pytestmark = pytest.mark.processes

RUNS = 50
EXIT_BOUND_S = 10.0  # a clean exit takes well under a second; a hang never ends


def test_streaming_observer_always_exits_after_sigterm(ring, tmp_path):
    ns = unique_namespace()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    config = tmp_path / "observer.json5"
    config.write_text(json.dumps({"mode": "client", "connect": {"endpoints": [endpoint]},
                                  "scouting": {"multicast": {"enabled": False}}}))
    exits: list[float] = []
    with ProcessGroup(str(tmp_path / "logs")) as group:
        router = group.start("router", ["router", "--listen", endpoint])
        group.wait_for_line(router, "listening on", 15)
        for a in range(5):
            group.start(f"agent-{a}", ["agent", "--scenario", str(ring), "--id", str(a), "--connect", endpoint,
                                       "--namespace", ns, "--rate", "20"])
        for run in range(RUNS):
            # a short period keeps the main thread in Event.wait nearly all the time (where the
            # signal used to deadlock it)
            observer = subprocess.Popen([sys.executable, "-m", "tests.netns_observer", "--config", str(config),
                                         "--namespace", ns, "--expect", "5", "--period", "0.002",
                                         "--timeout", "60"],
                                        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
            try:
                assert observer.stdout is not None and observer.stdout.readline().startswith("{")
                time.sleep(0.05 * (run % 5))
                sent = time.monotonic()
                observer.send_signal(signal.SIGTERM)
                observer.wait(EXIT_BOUND_S)
                exits.append(time.monotonic() - sent)
            except subprocess.TimeoutExpired:
                pytest.fail(f"run {run}: the observer did not exit within {EXIT_BOUND_S} s of SIGTERM "
                            f"(exits so far: {[round(e, 2) for e in exits]})")
            finally:
                if observer.poll() is None:
                    observer.kill()
                    observer.wait()
            assert observer.returncode == 0, f"run {run}: exit code {observer.returncode}"
        assert not group.crashed(), [c.tail(5) for c in group.crashed()]
    exits.sort()
    print(f"\n{RUNS} SIGTERMs: exit after median {exits[RUNS // 2]:.2f} s, max {exits[-1]:.2f} s")
    assert wait_until_gone(ns, 8.0) == []
