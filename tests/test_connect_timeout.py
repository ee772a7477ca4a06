"""``agent --connect-timeout``: an agent started while its router is down waits for it that long —
and joins once it listens — or gives up with one line; spawn's agents wait its whole budget (real
processes over real Zenoh on loopback)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from swarmpose.runtime import zconfig
from swarmpose.tools.launch.processes import ProcessGroup, free_port
from swarmpose.tools.observe.feed import TeamFeed
from tests.runtime_helpers import swarmpose, unique_namespace

pytestmark = pytest.mark.processes

ROUTER_LATE_S = 12.0  # later than the agent's default connect timeout (10 s)


def test_an_agent_started_before_its_router_joins_when_the_router_comes(ring: Path, tmp_path: Path) -> None:
    ns = unique_namespace()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with ProcessGroup(str(tmp_path / "logs")) as group:
        agent = group.start("agent-0", ["agent", "--scenario", str(ring), "--id", "0", "--connect", endpoint,
                                        "--namespace", ns, "--connect-timeout", "60"])
        time.sleep(ROUTER_LATE_S)
        assert agent.popen.poll() is None, agent.tail(5)  # still waiting, past the default timeout
        router = group.start("router", ["router", "--listen", endpoint])
        group.wait_for_line(router, "listening on", 15)
        with zconfig.open_session(zconfig.client_config([endpoint]), "test observer") as session:
            feed = TeamFeed(session, ns)
            deadline = time.monotonic() + 30
            while 0 not in feed.alive_now() and time.monotonic() < deadline:
                time.sleep(0.05)
            assert 0 in feed.alive_now(), agent.tail(5)


def test_without_a_router_an_agent_gives_up_after_its_timeout_with_one_line(ring: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    started = time.monotonic()
    proc = swarmpose("agent", "--scenario", str(ring), "--id", "0", "--connect", endpoint, "--connect-timeout", "1",
                     timeout=60)
    took = time.monotonic() - started
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and f"connect to {endpoint}" in lines[0], proc.stderr
    # sooner than the default timeout alone would allow: the flag, not the default, ended the wait
    assert took < zconfig.DEFAULT_CONNECT_TIMEOUT_MS / 1000.0, took
