"""The soak's recovery tracker on a scripted observer: a fault is recovered at the first poll after
its undoing where the team is converged with everyone alive (after a kill: with the new process's
estimate), not before; one still unconverged when the next fault comes is reported as not
recovered; the verdict is held until the soak's time is over."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any, cast

import pytest

from swarmpose.tools.bench.chaos import Episode
from swarmpose.tools.bench.recovery import RecoveryTracker
from swarmpose.tools.launch.spawn import FaultRunner
from swarmpose.tools.observe.observer import Observer


class ScriptedTeam:
    """An observer and fault runner whose state the test sets before each tick."""

    def __init__(self, agents: int) -> None:
        self.now = 0.0
        self.alive = set(range(agents))
        self.obs = SimpleNamespace(judge=SimpleNamespace(agents=list(range(agents))), distance=1e-9,
                                   first_all_alive_s=1.0, estimates={a: SimpleNamespace(inc=100 + a) for a in
                                                                     range(agents)},
                                   feed=SimpleNamespace(alive_now=lambda: set(self.alive)),
                                   elapsed=lambda: self.now)
        self.runner = SimpleNamespace(applied=[])

    @property
    def observer(self) -> Observer:
        return cast(Observer, self.obs)

    @property
    def fault_runner(self) -> FaultRunner:
        return cast(FaultRunner, self.runner)


def _tick(tracker: RecoveryTracker, team: ScriptedTeam, now: float, *applied: tuple[Any, ...],
          **state: Any) -> None:
    """One observer iteration at ``now``: its poll saw ``state``, then the fault runner applied
    ``applied`` (at, action[, agent]), then the tracker ticks."""
    team.now = now
    for key, value in state.items():
        setattr(team.obs, key, value)
    for at, action, *agent in applied:
        team.runner.applied.append({"at": at, "t": now, "action": action, "agent": agent[0] if agent else None})
    tracker.tick(team.observer)


def test_a_kill_recovers_once_the_new_process_reports_and_a_stuck_stop_is_reported():
    kill, stop = Episode("kill", 10.0, 12.0, (2,)), Episode("stop", 20.0, 22.0, (3,))
    rows: list[dict[str, Any]] = []
    tracker = RecoveryTracker([kill, stop, Episode("router", 30.0, 31.0)], duration_s=40.0, tol=1e-6,
                              progress=rows.append)
    team = ScriptedTeam(5)
    tracker.attach(team.fault_runner)
    _tick(tracker, team, 10.0)
    assert tracker.first_converged_s == 10.0
    _tick(tracker, team, 10.5, (10.0, "kill", 2))  # its poll came before the kill: converged
    team.alive.discard(2)
    _tick(tracker, team, 11.0)
    _tick(tracker, team, 12.1, (12.0, "restart", 2))
    team.alive.add(2)
    _tick(tracker, team, 12.5)  # alive and converged, but the estimate is still the dead process's
    team.obs.estimates[2] = SimpleNamespace(inc=999)
    _tick(tracker, team, 13.0)
    record = tracker.records[0]
    assert (record.applied_s, record.undone_s, record.reconverged_s) == (10.5, 12.1, 13.0)
    assert record.seen and record.recovery_s == pytest.approx(0.9)
    _tick(tracker, team, 20.1, (20.0, "stop", 3))
    assert rows == [{"episode": 0, "kind": "kill", "agents": [2], "seen": True, "recovered": True,
                     "recovery_s": pytest.approx(0.9)}]
    team.alive.discard(3)
    _tick(tracker, team, 21.0, distance=1e-3)
    _tick(tracker, team, 22.1, (22.0, "cont", 3))
    team.alive.add(3)
    _tick(tracker, team, 25.0)  # alive, but the distance is still 1e-3 when the next fault comes
    _tick(tracker, team, 30.1, (30.0, "kill-router"))
    assert tracker.holding()
    _tick(tracker, team, 31.1, (31.0, "restart-router"), distance=1e-8)
    _tick(tracker, team, 31.6)
    tracker.finish()
    team.now = 41.0
    assert not tracker.holding()  # first all alive at 1 s, + 40 s
    summary = tracker.summary()
    assert summary["applied"] == 3 and summary["recovered"] == 2 and not summary["all_recovered"]
    # the router's fault was never seen: every poll after it found the team converged, all alive
    assert summary["not_recovered"] == [1] and summary["not_seen"] == [2]
    assert summary["by_kind"]["stop"] == {"applied": 1, "recovered": 0, "recovery_s": {"median": None, "max": None}}
    assert summary["by_kind"]["router"]["recovery_s"]["max"] == pytest.approx(0.5)
    assert [r["episode"] for r in rows] == [0, 1, 2] and rows[1]["recovered"] is False


def test_an_episode_never_applied_is_listed_and_nothing_is_all_recovered():
    tracker = RecoveryTracker([Episode("stop", 5.0, 6.0, (0,))], duration_s=10.0, tol=1e-6)
    team = ScriptedTeam(3)
    tracker.attach(team.fault_runner)
    _tick(tracker, team, 2.0)
    tracker.finish()
    summary = tracker.summary()
    assert summary["not_applied"] == [0] and not summary["all_recovered"]
