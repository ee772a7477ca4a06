"""The liveliness lease as a bound: a frozen (SIGSTOP) agent is reported gone after about one lease
and within two, and nobody else leaves — for spawn's default (``auto``, fitted to the team and the
host) and for a longer fixed lease (real processes, the 5-agent paper ring)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from swarmpose.runtime.lease import AUTO, fitting_lease_ms
from tests.runtime_helpers import distance_to_equilibrium_set, spawn_team

pytestmark = pytest.mark.processes

STOP_AT_S = 0.3
RING_PROCESSES = 5 + 2  # agents, router, observer


@pytest.mark.parametrize("lease", [AUTO, "3000"])
def test_a_frozen_agent_is_gone_within_two_leases_and_nobody_else_leaves(ring: Path, tmp_path: Path,
                                                                         lease: str) -> None:
    load_before = os.getloadavg()[0]
    expected = (fitting_lease_ms(RING_PROCESSES, load=load_before) if lease == AUTO else int(lease)) / 1000.0
    schedule = tmp_path / "faults.json"
    # thawed well after two leases, even if the load (and with it an auto lease) grows meanwhile
    schedule.write_text(json.dumps([{"at": STOP_AT_S, "action": "stop", "agent": 1},
                                    {"at": STOP_AT_S + 4.0 * expected, "action": "cont", "agent": 1}]))
    proc, report = spawn_team(ring, tmp_path, "--faults", str(schedule), "--lease-ms", lease, timeout=90.0,
                              gone_within=8.0)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    used = report["lease_ms"]
    if lease == AUTO:  # the rule's value for a load between the one before spawn and the one after
        loads = (load_before, os.getloadavg()[0])
        assert fitting_lease_ms(RING_PROCESSES, load=min(loads)) <= used <= fitting_lease_ms(RING_PROCESSES,
                                                                                             load=max(loads))
    else:
        assert used == int(lease)
    stop_t = report["faults_applied"][0]["t"]
    leaves = [(e["t"], e["agent"]) for e in report["events"] if e["event"] == "leave"]
    assert [a for _, a in leaves] == [1], leaves  # the frozen agent, once; no spurious leave
    gone_after = leaves[0][0] - stop_t
    # Zenoh expires a silent link one lease after its last keep-alive (sent every lease/4)
    assert 0.5 * used / 1000.0 <= gone_after <= 2.0 * used / 1000.0, (gone_after, used)
    assert any(e["event"] == "join" and e["agent"] == 1 and e["t"] > leaves[0][0] for e in report["events"])
    assert distance_to_equilibrium_set(ring, report) < 1e-6
