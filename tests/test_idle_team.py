"""A converged consensus team idles: once an agent's step moves nothing (a fixed point of the law in
floating point), it sends only the heartbeat — real processes over real Zenoh on loopback."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
import zenoh

from swarmpose.consensus.estimator import ConsensusEstimator
from swarmpose.consensus.messages import State, decode_measurements, decode_state
from swarmpose.problem.local import local_problem
from swarmpose.runtime import zconfig
from swarmpose.runtime.agent import HEARTBEAT_S, republish_after
from swarmpose.tools.launch.processes import ProcessGroup, free_port
from swarmpose.tools.scenarios import generators
from tests.runtime_helpers import accepted, unique_namespace

WINDOW_S = 3.0


def test_a_step_at_a_fixed_point_reports_nothing_new():
    """Synchronous steps of the ring's agents reach a fixed point of the law in floating point (to
    rounding); from then on every step says it moved nothing."""
    scenario = generators.paper_ring(5, seed=1)
    agents = [ConsensusEstimator(local_problem(scenario, i)) for i in range(5)]
    meas = {a.agent: accepted(decode_measurements(a.meas_payload(), a.agent)) for a in agents}
    for a in agents:
        a.start({j: meas[j] for j in a.neighbours})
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
    """After agent 0's published estimate has stopped changing, it publishes about once a heartbeat
    (before, every step was published, and every publication made the neighbours step: a converged
    team stepped at its full rate for ever).  Load only spaces publications further apart."""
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
            settled_at = _wait_until_unchanged(arrivals, lock, repeats=3, timeout_s=60.0)
            assert settled_at is not None, "agent 0's estimate kept changing for 60 s"
            time.sleep(WINDOW_S)
            with lock:
                window = [(t, s) for t, s in arrivals if settled_at < t <= settled_at + WINDOW_S]
            subscriber.undeclare()
        assert not group.crashed()
    # every publication in the window carries the settled estimate, at most one per heartbeat (+1 at
    # either end of the window, +1 for a neighbour's rounding that woke it once)
    published = [(round(t - settled_at, 3), s.k) for t, s in window]
    assert len(window) <= WINDOW_S / HEARTBEAT_S + 3, published
    assert len(window) >= 2  # ... and the heartbeat goes on


def _wait_until_unchanged(arrivals: list[tuple[float, State]], lock: threading.Lock, repeats: int,
                          timeout_s: float) -> float | None:
    """The arrival time of the ``repeats``-th publication in a row of one estimate (to rounding) from
    successive steps (k increasing; k > 0: before its first step an agent publishes its initial
    estimate while it waits), or None."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        with lock:
            tail = arrivals[-repeats:]
        ks = [s.k for _, s in tail]
        if (len(tail) == repeats and tail[0][1].k > 0 and ks == sorted(set(ks))
                and all(np.allclose(s.t, tail[0][1].t, rtol=0, atol=1e-14) and
                        np.allclose(s.x, tail[0][1].x, rtol=0, atol=1e-14) for _, s in tail)):
            return tail[-1][0]
        time.sleep(0.05)
    return None
