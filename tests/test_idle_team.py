"""A converged consensus team idles: once an agent's step moves nothing (a fixed point of the law in
floating point), it sends only the heartbeat — real processes over real Zenoh on loopback."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
import zenoh

from swarmpose.consensus.messages import State, decode_state
from swarmpose.runtime import zconfig
from swarmpose.runtime.agent import HEARTBEAT_S, republish_after
from swarmpose.tools.launch.processes import ProcessGroup, free_port
from swarmpose.tools.scenarios import generators
from tests.runtime_helpers import accepted, unique_namespace
from tests.team_helpers import started_consensus_team

WINDOW_S = 3.0


def test_a_step_at_a_fixed_point_reports_nothing_new():
    """Synchronous steps of the ring's agents reach a fixed point of the law in floating point (to
    rounding); from then on every step says it moved nothing."""
    agents = started_consensus_team(generators.paper_ring(5, seed=1))
    changed_log = []
    for k in range(400):
        states = {a.agent: accepted(decode_state(a.state_payload(1, k, 0.0), a.agent, 3)) for a in agents}
        changed_log.append([a.step({j: states[j] for j in a.neighbours}) for a in agents])
    moved_at = [k for k, row in enumerate(changed_log) if any(row)]
    assert all(changed_log[0]) and moved_at[-1] < 300  # the last 100 steps moved nothing beyond rounding


def test_a_settled_agent_republishes_at_the_heartbeat():
    assert republish_after(0.01, settled=True) == HEARTBEAT_S
    assert republish_after(0.01) == pytest.approx(0.02)


@pytest.mark.processes
def test_a_converged_team_sends_only_heartbeats(ring, tmp_path):
    """Once agent 0's estimate has settled, a 3 s window holds about one publication of it per heartbeat
    (before, every step was published, and every publication made the neighbours step: a converged team
    stepped at its full rate for ever, 281 publications in 3 s).  Load only spaces publications further
    apart, so the bound holds on a busy machine too."""
    ns = unique_namespace()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    arrivals: list[tuple[float, State]] = []
    lock = threading.Lock()

    def on_state(sample: zenoh.Sample) -> None:
        decoded = decode_state(sample.payload.to_bytes(), 0, 3)
        if isinstance(decoded, State):
            with lock:
                arrivals.append((time.monotonic(), decoded))

    with ProcessGroup(str(tmp_path / "logs")) as group:
        router = group.start("router", ["router", "--listen", endpoint])
        group.wait_for_line(router, "listening on", 15)
        with zconfig.open_session(zconfig.client_config([endpoint]), "test observer") as session:
            subscriber = session.declare_subscriber(f"{zconfig.namespace_prefix(ns)}/agent/0/state", on_state)
            group.start_many([(f"agent-{i}", ["agent", "--scenario", str(ring), "--id", str(i), "--connect", endpoint,
                                              "--namespace", ns]) for i in range(5)])
            quiet = _quiet_window(arrivals, lock, timeout_s=60.0)
            subscriber.undeclare()
        assert not group.crashed()
    assert quiet is not None, "agent 0 never published its settled estimate at the heartbeat's pace for 3 s"
    assert 2 <= len(quiet) <= WINDOW_S / HEARTBEAT_S + 3  # the window's two ends, a neighbour's last news


def _quiet_window(arrivals: list[tuple[float, State]], lock: threading.Lock, timeout_s: float) -> list[State] | None:
    """The publications of the first ``WINDOW_S`` seconds after the agent's first steps (k > 0: before
    them an agent publishes its initial estimate while it waits) that all carry one estimate (to 1e-12)
    and are at most one per heartbeat (+3), or None within ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        time.sleep(0.1)
        now = time.monotonic()
        with lock:
            stepped = [(t, s) for t, s in arrivals if s.k > 0]
            window = [s for t, s in stepped if t > now - WINDOW_S]
        if not stepped or stepped[0][0] > now - WINDOW_S or not 2 <= len(window) <= WINDOW_S / HEARTBEAT_S + 3:
            continue
        if all(np.allclose(s.t, window[0].t, rtol=0, atol=1e-12) and np.allclose(s.x, window[0].x, rtol=0, atol=1e-12)
               for s in window):
            return window
    return None
