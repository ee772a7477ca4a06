"""``--state-dir``: the whole team and its router killed at once (SIGKILL) mid-convergence and
started again take up their estimates from their state files — real processes on loopback."""

from __future__ import annotations

import base64
import json
import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swarmpose.consensus.messages import State, decode_state
from swarmpose.consensus.problem import build_problem, evaluate
from swarmpose.problem.scenario import load_scenario
from swarmpose.tools.launch.processes import ProcessGroup, free_port
from tests.runtime_helpers import accepted, read_report, swarmpose, unique_namespace, wait_until_gone

pytestmark = pytest.mark.processes

AGENTS = range(5)
RATE_HZ = 5  # about 100 iterations to converge: the kill lands mid-convergence


def _file_states(state_dir: Path) -> dict[int, tuple[int, State]]:
    """(incarnation, state) of every agent's state file that can be read now."""
    out = {}
    for a in AGENTS:
        try:
            doc = json.loads((state_dir / f"agent-{a}.json").read_text())
        except (OSError, ValueError):
            continue
        out[a] = (doc["inc"], accepted(decode_state(base64.b64decode(doc["state"]), a, 3)))
    return out


def _distance(scenario: Path, states: dict[int, State]) -> float:
    """Relative distance of the team's estimates to the Theorem 3 set computed from the scenario."""
    problem = build_problem(load_scenario(scenario), mode="pose")
    return evaluate(problem, np.array([states[a].t for a in AGENTS]), np.array([states[a].x for a in AGENTS]),
                    False).distance


def _wait_for(predicate: Callable[[], Any], timeout: float, what: str) -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.01)
    raise AssertionError(f"timed out waiting for {what}")


def test_team_and_router_killed_at_once_resume_from_their_state_files(ring, tmp_path):
    ns = unique_namespace()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    state_dir = tmp_path / "state"
    with ProcessGroup(str(tmp_path / "logs")) as group:
        router = group.start("router", ["router", "--listen", endpoint])
        group.wait_for_line(router, "listening on", 15)
        for a in AGENTS:
            group.start(f"agent-{a}", ["agent", "--scenario", str(ring), "--id", str(a), "--connect", endpoint,
                                       "--namespace", ns, "--rate", str(RATE_HZ), "--state-dir", str(state_dir)])
        # mid-convergence: every agent has taken at least 15 steps
        _wait_for(lambda: len(s := _file_states(state_dir)) == 5 and min(st.k for _, st in s.values()) >= 15,
                  60, "15 iterations of every agent")
        for name in ["router", *(f"agent-{a}" for a in AGENTS)]:
            group.signal(name, signal.SIGKILL)
        for child in group.children.values():
            child.popen.wait(10)
        at_kill = _file_states(state_dir)
        killed_k = {a: st.k for a, (_, st) in at_kill.items()}
        d_kill = _distance(ring, {a: st for a, (_, st) in at_kill.items()})
        scenario = load_scenario(ring)
        d_start = _distance(ring, {a: State(a, 0, 0, scenario.initial_t[a], scenario.initial_x[a], 0.0)
                                   for a in AGENTS})

        group.restart("router")
        group.wait_for_line(group.children["router"], "listening on", 15)
        for a in AGENTS:
            group.restart(f"agent-{a}")
        # right after the restart: each agent's first state file of its new incarnation
        first: dict[int, State] = {}

        def every_agent_rewrote() -> bool:
            for a, (inc, st) in _file_states(state_dir).items():
                if a not in first and inc != at_kill[a][0]:
                    first[a] = st
            return len(first) == 5

        _wait_for(every_agent_rewrote, 60, "every restarted agent's first iteration")
        d_restart = _distance(ring, first)
        steps = {a: first[a].k - killed_k[a] for a in AGENTS}
        print(f"\ndistance: at the start {d_start:.3e}, at the kill {d_kill:.3e}, right after the restart "
              f"{d_restart:.3e} (steps since the kill {steps})")
        # it carried on from the files: one step (at most two, if the machine stalled the polling)
        # past the state at the kill, not back at the start
        assert all(1 <= s <= 2 for s in steps.values()), steps
        assert d_kill > 1e-4 and d_start > 10 * d_kill
        assert 0.2 * d_kill <= d_restart <= 1.01 * d_kill

        report_path = tmp_path / "report.json"
        proc = swarmpose("observe", "--connect", endpoint, "--namespace", ns, "--expect", "5", "--timeout", "120",
                         "--scenario", str(ring), "--json", str(report_path), timeout=180)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        report = read_report(report_path)
        assert report["converged"] and report["agents"] == 5
        for a in AGENTS:
            resume = report["faults"][str(a)]["resume"]
            assert resume["source"] == "state file" and resume["outcome"] == "none held", resume
            assert report["faults"][str(a)]["resumed_from"] == killed_k[a]
        assert not group.crashed(), [c.tail(5) for c in group.crashed()]
    assert wait_until_gone(ns, 8.0) == []
