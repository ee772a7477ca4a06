"""``bench soak`` for half a minute: a 6-agent team under kills, freezes and router restarts, real
processes over Zenoh.  The faults applied are the seeded schedule, at its times; every fault is
either recovered or reported as not recovered (with what was left); every process kind was sampled
with plausible descriptors and threads; every restart is a new incarnation (the killed process
sampled up to its kill, its successor from its restart); nothing the soak started is left running."""

from __future__ import annotations

import json

import pytest

from swarmpose.tools.bench.chaos import ChaosPlan, chaos_episodes, schedule_events
from swarmpose.tools.bench.footprint import GROWTH, NO_GROWTH, NOT_FITTED
from swarmpose.tools.bench.soak import agent_neighbours
from swarmpose.tools.scenarios import generators
from tests.runtime_helpers import swarmpose, wait_until_gone

pytestmark = pytest.mark.processes


def test_a_short_soak_recovers_or_reports_every_fault_samples_every_process_and_leaves_nothing(tmp_path):
    out = tmp_path / "soak.json"
    proc = swarmpose("bench", "soak", "--minutes", "0.5", "--agents", "6", "--period", "4", "--warmup", "4",
                     "--sample", "0.5", "--router-every", "3", "--seed", "2", "--json", str(out), timeout=400.0)
    assert out.exists(), proc.stdout + proc.stderr
    doc = json.loads(out.read_text())
    assert proc.returncode == (0 if doc["ok"] else 1)
    assert doc["verdict"] == "converged" and doc["aborted"] is None, proc.stderr

    faults, episodes = doc["faults"], doc["episodes"]
    # the faults applied are the seeded schedule, each at its time after the team was first all alive
    seeded = chaos_episodes(agent_neighbours(generators.random_geometric(6, seed=2)),
                            ChaosPlan(duration_s=30, warmup_s=4, period_s=4, max_down=2, router_every=3, seed=2))
    assert [(e["kind"], tuple(e["agents"]), e["at"], e["undo_at"]) for e in episodes] == [
        (e.kind, e.agents, e.at, e.undo_at) for e in seeded]
    applied = doc["faults_applied"]
    assert [(e["at"], e["action"], e["agent"]) for e in applied] == [
        (e["at"], e["action"], e.get("agent")) for e in schedule_events(seeded)]
    for e in applied:
        assert e["at"] <= e["t"] - doc["first_all_alive_s"] < e["at"] + 2.0
    assert faults["episodes"] == len(episodes) == 6 and faults["not_applied"] == []  # (30 - 4) // 4
    assert {e["kind"] for e in episodes} == {"kill", "stop", "router"}
    for e in episodes:
        assert e["applied_s"] < e["undone_s"]
        if e["recovered"]:
            assert e["undone_s"] < e["alive_s"] <= e["reconverged_s"]
            assert e["undone_s"] < e["reconverged_s"] and e["recovery_s"] == e["reconverged_s"] - e["undone_s"]
            assert e["recovery_s"] < 4.0  # before the next fault
        else:  # flagged, with what it was left with
            assert e["reconverged_s"] is None and episodes.index(e) in faults["not_recovered"]
            assert e["distance_last"] is not None
    assert faults["all_recovered"] == (faults["recovered"] == 6)
    # every fault that can be seen was (an agent left, or the distance rose): a kill, a router restart, a
    # freeze longer than the lease. A shorter freeze (this schedule's (0, 3) for 0.93 s, lease 1 s) is
    # invisible when it is thawed in time: nobody misses a state, the converged team's distance stays.
    lease_s = doc["lease_ms_used"] / 1000.0
    visible = {k for k, e in enumerate(episodes) if e["kind"] != "stop" or e["undo_at"] - e["at"] > lease_s}
    assert visible and not visible & set(faults["not_seen"]), (faults["not_seen"], lease_s)
    kills = [e for e in episodes if e["kind"] == "kill"]
    routers = [e for e in episodes if e["kind"] == "router"]

    rows = doc["processes"]
    by_kind = {kind: [r for r in rows if r["kind"] == kind] for kind in ("router", "agent", "observer")}
    assert len(by_kind["observer"]) == 1
    assert len(by_kind["router"]) == 1 + len(routers)  # a restarted process is a new incarnation
    for a in range(6):  # one process per agent, and one more after each of its kills
        lives = [r for r in by_kind["agent"] if r["name"] == f"agent-{a}"]
        assert len(lives) == 1 + sum(a in e["agents"] for e in kills)
        assert len({r["pid"] for r in lives}) == len(lives)
    for e in kills:  # the killed process's last sample came before its kill, its successor's after the restart
        for a in e["agents"]:
            before = [r for r in by_kind["agent"] if r["name"] == f"agent-{a}" and r["first_s"] < e["applied_s"]]
            after = [r for r in by_kind["agent"] if r["name"] == f"agent-{a}" and r["first_s"] >= e["undone_s"]]
            assert before[-1]["last_s"] < e["applied_s"] + 0.5 and after
    assert doc["started_processes"] == len(by_kind["router"]) + len(by_kind["agent"])
    for r in rows:
        assert r["samples"] == len(r["series"]["t"]) >= 1
        assert 5_000 < r["rss_kib"]["max"] < 2_000_000 and 1_000 < r["anon_kib"]["max"] <= r["rss_kib"]["max"]
        assert 3 <= r["fds"]["first"] <= 500 and 1 <= r["threads"]["first"] <= 200
        assert r["rss_kib"]["first"] <= r["rss_kib"]["max"] and r["fds"]["last"] <= r["fds"]["max"]
    # the first processes lived the whole soak: sampled about every 0.5 s over 30 s, and fitted
    observer = by_kind["observer"][0]
    assert observer["fitted"] and observer["samples"] >= 30
    assert observer["last_s"] - observer["first_s"] >= 30
    for kind, summary in doc["footprint"].items():
        assert summary["verdict"] in (NO_GROWTH, GROWTH, NOT_FITTED)
        assert summary["processes"] == len(by_kind[kind])
    assert doc["no_growth"] == all(s["verdict"] == NO_GROWTH for s in doc["footprint"].values())
    assert doc["growth_rule"]["floors"] == {"rss_kib": 1024.0, "anon_kib": 1024.0, "fds": 1.0, "threads": 1.0}
    assert doc["growth_rule"]["judged"] == ["anon_kib", "fds", "threads"]
    assert doc["load_average"]["max"] > 0

    # one progress line per episode, as each reconvergence window closed
    streamed = [json.loads(line) for line in proc.stderr.splitlines() if line.startswith('{"episode"')]
    assert [(r["episode"], r["recovered"]) for r in streamed] == [(k, e["recovered"]) for k, e in enumerate(episodes)]

    assert doc["orphans"] == []
    assert wait_until_gone(f"--namespace {doc['namespace']}", 5.0) == []
