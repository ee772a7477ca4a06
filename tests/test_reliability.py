"""Faults: message loss, delay, crashes and restarts, router restarts, frozen agents, SIGTERM,
and a garbage publisher — real processes over real Zenoh on loopback, bounded in time."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from swarmpose.runtime import zconfig
from swarmpose.tools.launch.processes import ProcessGroup, free_port
from swarmpose.tools.observe.feed import TeamFeed
from tests.runtime_helpers import (
    REPO,
    distance_to_equilibrium_set,
    read_report,
    spawn_team,
    unique_namespace,
    wait_until_gone,
)
from tests.test_wire_fuzz import corpus

pytestmark = pytest.mark.processes


def _spawn(scenario: Path, tmp_path: Path, *extra: str,
           timeout: float = 60.0) -> tuple[subprocess.CompletedProcess, dict]:
    return spawn_team(scenario, tmp_path, *extra, timeout=timeout, gone_within=8.0)


def _schedule(tmp_path: Path, events: list[dict[str, Any]]) -> str:
    path = tmp_path / "faults.json"
    path.write_text(json.dumps(events))
    return str(path)


def test_half_of_all_messages_lost_still_converges(ring, tmp_path):
    proc, report = _spawn(ring, tmp_path, "--loss", "0.5", "--seed", "7", timeout=150.0)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert report["distance_to_equilibrium"] < 1e-6 and distance_to_equilibrium_set(ring, report) < 1e-6
    injected = [c["injected_loss"] for c in report["faults"].values()]
    received = [c["received"] for c in report["faults"].values()]
    # about half of what reached each agent was dropped on purpose
    assert all(0.3 < i / (i + r) < 0.7 for i, r in zip(injected, received, strict=True))


def test_killed_and_restarted_agent_rejoins_and_the_team_reconverges(ring, tmp_path):
    faults = _schedule(tmp_path, [{"at": 0.5, "action": "kill", "agent": 2},
                                  {"at": 2.0, "action": "restart", "agent": 2}])
    proc, report = _spawn(ring, tmp_path, "--faults", faults)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    events = [(e["event"], e["agent"]) for e in report["events"]]
    assert events.count(("leave", 2)) == 1 and events.count(("join", 2)) == 2
    kill_t = report["faults_applied"][0]["t"]
    leave_t = next(e["t"] for e in report["events"] if e["event"] == "leave")
    assert leave_t - kill_t < 1.0
    # the restarted agent took up the state its neighbours held for it
    assert report["faults"]["2"]["resumed_from"] is not None and report["faults"]["2"]["resumed_from"] > 0
    assert distance_to_equilibrium_set(ring, report) < 1e-6


def test_router_killed_and_restarted_on_the_same_endpoint(ring, tmp_path):
    faults = _schedule(tmp_path, [{"at": 0.5, "action": "kill-router"}, {"at": 1.5, "action": "restart-router"}])
    proc, report = _spawn(ring, tmp_path, "--faults", faults)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    leaves = {e["agent"] for e in report["events"] if e["event"] == "leave"}
    assert leaves == set(range(5))  # the observer lost everyone with the router ...
    assert report["alive"] == 5 and distance_to_equilibrium_set(ring, report) < 1e-6  # ... and they all came back


def test_frozen_agent_is_detected_by_lease_expiry_and_recovers(ring, tmp_path):
    faults = _schedule(tmp_path, [{"at": 0.3, "action": "stop", "agent": 1},
                                  {"at": 3.5, "action": "cont", "agent": 1}])
    proc, report = _spawn(ring, tmp_path, "--faults", faults, "--lease-ms", "1000")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    stop_t = report["faults_applied"][0]["t"]
    leave = [e["t"] for e in report["events"] if e["event"] == "leave" and e["agent"] == 1]
    assert leave and leave[0] - stop_t < 2.0
    assert any(e["event"] == "join" and e["agent"] == 1 and e["t"] > leave[0] for e in report["events"])
    assert distance_to_equilibrium_set(ring, report) < 1e-6


def test_delayed_messages_still_converge(ring, tmp_path):
    proc, report = _spawn(ring, tmp_path, "--delay", "50:10", "--seed", "1", timeout=90.0)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert distance_to_equilibrium_set(ring, report) < 1e-6


def test_sigterm_undeclares_the_token_and_exits_within_a_second(ring, tmp_path):
    ns = unique_namespace()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with ProcessGroup(str(tmp_path / "logs")) as group:
        router = group.start("router", ["router", "--listen", endpoint])
        group.wait_for_line(router, "listening on", 15)
        agent = group.start("agent-0", ["agent", "--scenario", str(ring), "--id", "0", "--connect", endpoint,
                                        "--namespace", ns])
        with zconfig.open_session(zconfig.client_config([endpoint]), "test observer") as session:
            feed = TeamFeed(session, ns)
            deadline = time.monotonic() + 30
            while 0 not in feed.alive_now() and time.monotonic() < deadline:
                time.sleep(0.02)
            assert 0 in feed.alive_now()
            sent = time.monotonic()
            agent.popen.send_signal(signal.SIGTERM)
            agent.popen.wait(timeout=5)
            exited = time.monotonic() - sent
            while 0 in feed.alive_now() and time.monotonic() - sent < 3:
                time.sleep(0.005)
            gone = time.monotonic() - sent
            feed.close()
        assert agent.popen.returncode == 0 and exited < 1.0 and gone < 1.0


def test_garbage_publisher_is_rejected_and_counted_and_the_run_converges(ring, tmp_path):
    ns = unique_namespace()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    report_path = tmp_path / "report.json"
    garbage = corpus(seed=5)[:20000]
    sent = [0]
    with ProcessGroup(str(tmp_path / "logs")) as group:
        router = group.start("router", ["router", "--listen", endpoint])
        group.wait_for_line(router, "listening on", 15)
        with zconfig.open_session(zconfig.client_config([endpoint]), "rogue") as rogue:
            stop = threading.Event()

            def blast() -> None:
                pub = rogue.declare_publisher(f"swarmpose/{ns}/agent/1/state")
                while not stop.is_set():
                    pub.put(garbage[sent[0] % len(garbage)])
                    sent[0] += 1
                    if sent[0] % 50 == 0:
                        time.sleep(0.005)
                pub.undeclare()

            thread = threading.Thread(target=blast, daemon=True)
            thread.start()
            try:
                proc = subprocess.run([sys.executable, "-m", "swarmpose.tools.cli", "spawn", str(ring),
                                       "--connect", endpoint, "--namespace", ns, "--json", str(report_path),
                                       "--timeout", "60"],
                                      cwd=REPO, capture_output=True, text=True, timeout=120)
            finally:
                stop.set()
                thread.join(5)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    report = read_report(report_path)
    assert distance_to_equilibrium_set(ring, report) < 1e-6
    neighbours_of_1 = [report["faults"][a]["dropped"] for a in ("0", "2")]
    print(f"\ngarbage publisher: {sent[0]} payloads sent; drops at agents 0 and 2: {neighbours_of_1}")
    for dropped in neighbours_of_1:
        assert sum(dropped.values()) > 100 and {"msgpack", "schema"} <= dropped.keys()
    assert wait_until_gone(ns, 8.0) == []


def test_restarted_agent_resumes_when_its_neighbours_answer_only_later(ring, tmp_path):
    """The race made certain: agent 2's neighbours 1 and 3 are frozen (SIGSTOP, past the lease, so
    their queryables are gone from the router) while it restarts, and come back seconds later; it
    keeps asking through its start-up round and takes up the state they held for it."""
    faults = _schedule(tmp_path, [{"at": 0.5, "action": "kill", "agent": 2},
                                  {"at": 0.6, "action": "stop", "agent": 1},
                                  {"at": 0.6, "action": "stop", "agent": 3},
                                  {"at": 1.0, "action": "restart", "agent": 2},
                                  {"at": 6.0, "action": "cont", "agent": 1},
                                  {"at": 6.0, "action": "cont", "agent": 3}])
    proc, report = _spawn(ring, tmp_path, "--rate", "20", "--faults", faults, "--lease-ms", "1000", timeout=90.0)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    restarted = report["faults"]["2"]
    resume = restarted["resume"]
    print(f"\nagent 2 resumed from iteration {restarted['resumed_from']}: {resume}")
    # it asked while nobody could answer (more than one round), then 1 and 3 answered with its state
    assert resume["outcome"] == "resumed" and resume["rounds"] >= 2 and resume["asked"] == [1, 3]
    assert set(resume["held_by"]) <= {1, 3} and resume["held_by"]
    assert restarted["resumed_from"] is not None and restarted["resumed_from"] > 0
    # the others started with a fresh team: every neighbour answered, none held anything
    for a in ("0", "1", "3", "4"):
        other = report["faults"][a]["resume"]
        assert other["outcome"] == "none held" and other["answered"] == other["asked"] and other["held_by"] == []
    assert distance_to_equilibrium_set(ring, report) < 1e-6
