"""The liveliness lease as a bound: a frozen (SIGSTOP) agent is reported gone after about one lease
and within two, and nobody else leaves — for the agents' default lease and for a longer one (real
processes, the 5-agent paper ring)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from swarmpose.runtime import zconfig
from tests.runtime_helpers import distance_to_equilibrium_set, spawn_team

pytestmark = pytest.mark.processes

STOP_AT_S = 0.3


@pytest.mark.parametrize("lease_ms", [zconfig.DEFAULT_LEASE_MS, 3000])
def test_a_frozen_agent_is_gone_within_two_leases_and_nobody_else_leaves(ring: Path, tmp_path: Path,
                                                                         lease_ms: int) -> None:
    lease = lease_ms / 1000.0
    schedule = tmp_path / "faults.json"
    schedule.write_text(json.dumps([{"at": STOP_AT_S, "action": "stop", "agent": 1},
                                    {"at": STOP_AT_S + 2.5 * lease, "action": "cont", "agent": 1}]))
    proc, report = spawn_team(ring, tmp_path, "--faults", str(schedule), "--lease-ms", str(lease_ms), timeout=90.0,
                              gone_within=8.0)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    stop_t = report["faults_applied"][0]["t"]
    leaves = [(e["t"], e["agent"]) for e in report["events"] if e["event"] == "leave"]
    assert [a for _, a in leaves] == [1], leaves  # the frozen agent, once; no spurious leave
    gone_after = leaves[0][0] - stop_t
    # Zenoh expires a silent link one lease after its last keep-alive (sent every lease/4)
    assert 0.5 * lease <= gone_after <= 2.0 * lease, gone_after
    assert any(e["event"] == "join" and e["agent"] == 1 and e["t"] > leaves[0][0] for e in report["events"])
    assert distance_to_equilibrium_set(ring, report) < 1e-6
