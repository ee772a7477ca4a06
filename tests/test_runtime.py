"""The distributed runtime: real agent processes over a real Zenoh router on loopback.

Every test uses its own namespace (and ``spawn`` its own router on a free port) and
checks that no process of it survives.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from swarmpose.problem.scenario import save_scenario
from swarmpose.runtime import zconfig
from swarmpose.tools.launch.processes import ProcessGroup, free_port
from swarmpose.tools.observe.feed import TeamFeed
from swarmpose.tools.scenarios import generators
from tests.runtime_helpers import (
    REPO,
    distance_to_equilibrium_set,
    processes_matching,
    spawn_team,
    swarmpose,
    unique_namespace,
    wait_until_gone,
)

pytestmark = pytest.mark.processes


def _spawn(scenario: Path, tmp_path: Path, *extra: str,
           timeout: float = 60.0) -> tuple[subprocess.CompletedProcess, dict]:
    return spawn_team(scenario, tmp_path, *extra, timeout=timeout, gone_within=5.0)


@pytest.mark.parametrize("mode", ["translation", "pose"])
def test_paper_ring_converges_to_the_simulators_equilibrium(ring, tmp_path, mode):
    proc, report = _spawn(ring, tmp_path, "--mode", mode)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert report["converged"] and report["distance_to_equilibrium"] < 1e-6
    assert report["agents"] == 5 and report["alive"] == 5
    # Independent check: the simulator's own Theorem 3 set, from the scenario file (not the network).
    assert distance_to_equilibrium_set(ring, report, mode) < 1e-6
    assert report["messages"]["received"] > 0 and report["messages"]["dropped"] == 0
    assert report["error_to_truth"]["rotation_deg"]["rms"] >= 0.0


def test_random_geometric_team_of_20_converges(tmp_path):
    path = tmp_path / "rg20.json"
    save_scenario(generators.random_geometric(20, seed=3), path)
    # 50 Hz keeps the 20 processes' ~6000 deliveries/s well inside what 2 cores carry
    proc, report = _spawn(path, tmp_path, "--rate", "50", timeout=150.0)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert report["converged"] and report["agents"] == 20


def test_broken_edge_is_diagnosed_inconsistent_not_timeout(ring, tmp_path):
    proc, report = _spawn(ring, tmp_path, "--consistency", "broken-edge", timeout=60.0)
    assert proc.returncode == 4, proc.stdout + proc.stderr  # inconsistent / diverging
    assert report["verdict"] == "inconsistent"
    assert report["consistency"]["minimal_violation_x"] > 1e-6
    assert report["drift"]["x"] is not None and report["wall_s"] < 50


def test_observer_reports_a_killed_agent_within_one_second(ring, tmp_path):
    ns = unique_namespace()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with ProcessGroup(str(tmp_path / "logs")) as group:
        router = group.start("router", ["router", "--listen", endpoint])
        group.wait_for_line(router, "listening on", 15)
        for a in range(5):
            group.start(f"agent-{a}", ["agent", "--scenario", str(ring), "--id", str(a), "--connect", endpoint,
                                       "--namespace", ns])
        conf = zconfig.client_config([endpoint])
        with zconfig.open_session(conf, "test observer") as session:
            feed = TeamFeed(session, ns)
            deadline = time.monotonic() + 60
            while feed.alive_now() != set(range(5)) and time.monotonic() < deadline:
                time.sleep(0.05)
            assert feed.alive_now() == set(range(5))
            killed_at = time.monotonic() - feed.t0
            group.signal("agent-2", signal.SIGKILL)
            while 2 in feed.alive_now() and time.monotonic() - feed.t0 < killed_at + 5:
                time.sleep(0.005)
            leaves = [t for t, kind, a in feed.event_log() if kind == "leave" and a == 2]
            feed.close()
        assert leaves and leaves[0] - killed_at < 1.0
    assert wait_until_gone(ns, 5.0) == []


# Started from a shell script's background job (a CI runner, `cmd &`, nohup), the test process
# ignores SIGINT, and so would spawn: a program keeps an inherited SIG_IGN, as a backgrounded one must
# to stay out of the terminal's Ctrl-C. A user's Ctrl-C reaches a spawn started in the foreground:
# so start it with SIGINT at its default, by an exec wrapper (no preexec_fn in a threaded process).
_SIGINT_DEFAULT = ("import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); "
                   "os.execv(sys.argv[1], sys.argv[1:])")


def _start_spawn(scenario: Path, ns: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", _SIGINT_DEFAULT, sys.executable, "-m", "swarmpose.tools.cli",
                             "spawn", str(scenario), "--namespace", ns, "--timeout", "120", "--tol", "1e-300"],
                            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _agents_running(ns: str) -> int:
    return len([p for p in processes_matching(ns) if "swarmpose.runtime.main" in p])


def _wait_for_agents(ns: str, count: int, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while _agents_running(ns) < count and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _agents_running(ns) == count


@pytest.mark.parametrize("how", [signal.SIGINT, signal.SIGTERM])
def test_spawn_stops_every_child_on_interrupt(ring, how):
    ns = unique_namespace()
    proc = _start_spawn(ring, ns)
    try:
        _wait_for_agents(ns, 5)
        proc.send_signal(how)
        proc.wait(timeout=15)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert wait_until_gone(ns, 5.0) == []


def test_children_exit_when_spawn_itself_is_killed(ring):
    """A test that dies mid-run (here: spawn gets SIGKILL and cannot clean up) leaves no orphan."""
    ns = unique_namespace()
    proc = _start_spawn(ring, ns)
    try:
        _wait_for_agents(ns, 5)
        proc.kill()
        proc.wait(timeout=5)
    finally:
        if proc.poll() is None:
            proc.kill()
    # Children poll their parent every 0.2 s and exit hard 2 s after it is gone at the latest.
    assert wait_until_gone(ns, 8.0) == []


def test_bench_runtime_measures_a_converged_team(tmp_path):
    """``bench runtime`` on the smallest size: converged real processes at ``--rate auto``, state
    messages within the 100-byte budget, the simulator's iterations as the baseline of the ratio, no
    leave event, and per-agent CPU/PSS sampled from /proc."""
    out = tmp_path / "bench.json"
    proc = swarmpose("bench", "runtime", "--agents", "5", "--timeout", "60", "--json", str(out), timeout=150.0)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    doc = json.loads(out.read_text())
    (row,) = doc["results"]
    assert doc["rate_hz"] == "auto" and row["rate_hz"] == "auto"
    assert row["iterations_per_s"] == row["iterations_median"] / row["all_alive_to_converged_s"]
    assert row["converged"] and row["distance"] < 1e-6 and row["leave_events"] == 0
    assert 80 <= row["bytes_per_state_message"] <= 100
    assert row["sim_sync_iterations"] > 0
    assert row["iteration_ratio"] == row["iterations_median"] / row["sim_sync_iterations"]
    assert row["cpu_s_per_agent"] > 0 and 5 < row["pss_mib_per_agent"] < 500
    assert 0 < row["launch_to_all_alive_s"] < row["wall_s"]  # from spawn's start (the other times: the observer's)
    assert not wait_until_gone("bench5", 5.0)


def test_demo_the_readme_main_command_converges_and_reports(tmp_path):
    """``swarmpose demo`` as README gives it (defaults: the 5-agent ring of seed 1, full pose), without
    the dashboard: converged on the simulator's own Theorem 3 set for that scenario, with the summary
    and the error-to-truth line printed; nothing left running.  (Not any ring: with uniformly random
    orientations the rotation equilibrium can lie outside the region where the paper proves
    convergence, and the 6-agent ring of seed 3 diverges in about one run of ten — README.)"""
    out = tmp_path / "demo.json"
    proc = swarmpose("demo", "--no-dashboard", "--json", str(out), timeout=120.0)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    report = json.loads(out.read_text())
    assert report["converged"] and report["agents"] == 5 and report["alive"] == 5
    scenario = tmp_path / "ring5.json"
    save_scenario(generators.paper_ring(5, seed=1), scenario)
    assert distance_to_equilibrium_set(scenario, report, "pose") < 1e-6
    assert "converged" in proc.stdout and "error to truth" in proc.stdout
    assert not wait_until_gone("--namespace demo", 5.0)
